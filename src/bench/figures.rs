//! What every benchmark shares: stated targets with PASS/FAIL ([`Target`]),
//! the statistics of repeated rounds (median, range, fastest fifth) and the
//! timing of an agent's updates in whole policy-delay cycles
//! ([`time_updates`]).

use std::fmt;
use std::time::Instant;

use rand_chacha::ChaCha8Rng;
use robocraft_agents::{Batch, ReplayBuffer, Result};
use serde::{Deserialize, Serialize};

/// A stated target of a benchmark and whether a measured figure met it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What is measured, e.g. "CrossQ updates / matmul limit".
    pub what: String,
    /// The measured figure.
    pub value: f64,
    /// The bound the figure must reach.
    pub bound: f64,
    /// Whether the figure must be at least (`true`) or at most the bound.
    pub at_least: bool,
}

impl Target {
    /// `value ≥ bound` is the target.
    pub fn at_least(what: impl Into<String>, value: f64, bound: f64) -> Self {
        Self {
            what: what.into(),
            value,
            bound,
            at_least: true,
        }
    }

    /// `value ≤ bound` is the target.
    pub fn at_most(what: impl Into<String>, value: f64, bound: f64) -> Self {
        Self {
            what: what.into(),
            value,
            bound,
            at_least: false,
        }
    }

    /// Whether the figure met the target.
    pub fn met(&self) -> bool {
        if self.at_least {
            self.value >= self.bound
        } else {
            self.value <= self.bound
        }
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "  {} {:<40} {:>9.3}  (target {} {})",
            if self.met() { "PASS" } else { "FAIL" },
            self.what,
            self.value,
            if self.at_least { "≥" } else { "≤" },
            self.bound
        )
    }
}

/// The targets' lines and a summary line ("targets: 2 of 3 met").
pub fn write_targets(f: &mut impl fmt::Write, targets: &[Target]) -> fmt::Result {
    for t in targets {
        writeln!(f, "{t}")?;
    }
    writeln!(
        f,
        "  targets: {} of {} met",
        targets.iter().filter(|t| t.met()).count(),
        targets.len()
    )
}

/// The middle value (the upper one of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The median, lowest and highest of `v` (NaN for none).
pub fn median_and_range(v: &[f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    (
        sorted[sorted.len() / 2],
        sorted[0],
        sorted[sorted.len() - 1],
    )
}

/// The mean of the fastest fifth of `times` (at least one of them; NaN for
/// none): the time of a repeated piece of work with the moments other
/// tenants slowed it left out.
pub fn fastest_fifth_mean(mut times: Vec<f64>) -> f64 {
    times.sort_by(f64::total_cmp);
    let fastest = &times[..times.len().div_ceil(5)];
    fastest.iter().sum::<f64>() / fastest.len() as f64
}

/// Updates per second of one round of [`time_updates`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct UpdateRate {
    /// Over the whole round.
    pub mean: f64,
    /// Over its fastest fifth of policy-delay cycles: the round's rate with
    /// the moments other tenants slowed it left out, as the matmul probe
    /// keeps its fastest fifth of rounds (`learner::product_rate`).
    pub fast: f64,
}

/// Runs updates for about `seconds` in whole policy-delay cycles (3
/// updates, so that every round has the same mix of critic and actor
/// steps), each cycle timed.
pub(crate) fn time_updates(
    update: &mut dyn FnMut(&Batch) -> Result<()>,
    buf: &ReplayBuffer,
    batch: usize,
    seconds: f64,
    rng: &mut ChaCha8Rng,
) -> Result<UpdateRate> {
    const CYCLE: usize = 3;
    let mut b = Batch::default();
    let t = Instant::now();
    let mut cycles = Vec::new();
    while cycles.len() < 2 || t.elapsed().as_secs_f64() < seconds {
        let c = Instant::now();
        for _ in 0..CYCLE {
            buf.sample(batch, rng, &mut b);
            update(&b)?;
        }
        cycles.push(c.elapsed().as_secs_f64());
    }
    let mean = (CYCLE * cycles.len()) as f64 / t.elapsed().as_secs_f64();
    let fast = CYCLE as f64 / fastest_fifth_mean(cycles);
    Ok(UpdateRate { mean, fast })
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn the_fast_rate_leaves_out_the_slowed_cycles() {
        // Every other policy-delay cycle is slowed tenfold, as by another
        // tenant: the whole-round rate halves and more, the fastest fifth
        // keeps the quick cycles' rate.
        let buf = ReplayBuffer::uniform_noise(100, (2, 1), 0.01, 0).unwrap();
        let mut calls = 0u64;
        let mut update = |_: &Batch| -> Result<()> {
            let slow = (calls / 3) % 2 == 1;
            calls += 1;
            std::thread::sleep(std::time::Duration::from_millis(if slow { 20 } else { 2 }));
            Ok(())
        };
        let rate =
            time_updates(&mut update, &buf, 4, 0.3, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
        assert!(rate.mean < 100.0, "whole round: {} updates/s", rate.mean);
        assert!(
            rate.fast > 3.0 * rate.mean && rate.fast < 510.0,
            "fastest fifth: {} updates/s (whole round {})",
            rate.fast,
            rate.mean
        );
    }

    #[test]
    fn the_fastest_fifth_is_the_mean_of_the_shortest_times() {
        // Ten rounds, in no order: the two shortest (1.0 and 2.0) count.
        let times = vec![9.0, 2.0, 7.0, 30.0, 1.0, 5.0, 8.0, 6.0, 4.0, 3.0];
        assert_eq!(fastest_fifth_mean(times), 1.5);
        // Fewer than five rounds: the shortest alone.
        assert_eq!(fastest_fifth_mean(vec![3.0, 2.5, 4.0]), 2.5);
        // Eleven rounds: a fifth rounds up, to three.
        let times = (1..=11).rev().map(f64::from).collect();
        assert_eq!(fastest_fifth_mean(times), 2.0);
    }

    #[test]
    fn median_and_range_of_unsorted_figures() {
        assert_eq!(median_and_range(&[0.9, 0.7, 1.2, 0.8]), (0.9, 0.7, 1.2));
        assert_eq!(median_and_range(&[2.0]), (2.0, 2.0, 2.0));
        assert!(median_and_range(&[]).0.is_nan());
    }

    #[test]
    fn targets_say_pass_or_fail_by_their_direction() {
        assert!(Target::at_least("share", 0.9, 0.85).met());
        assert!(!Target::at_least("share", 0.8, 0.85).met());
        assert!(Target::at_most("ratio", 1.0, 1.05).met());
        assert!(!Target::at_most("ratio", 1.1, 1.05).met());
        let mut text = String::new();
        write_targets(
            &mut text,
            &[
                Target::at_least("share", 0.8, 0.85),
                Target::at_most("ratio", 1.0, 1.05),
            ],
        )
        .unwrap();
        assert!(text.contains("FAIL share"), "{text}");
        assert!(text.contains("PASS ratio"), "{text}");
        assert!(text.contains("targets: 1 of 2 met"), "{text}");
    }
}
