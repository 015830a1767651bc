//! `robocraft bench train`: env steps and updates per second of a short
//! seeded CrossQ training, sequential and overlapped, against the learner
//! alone on the same run's buffer, in alternating rounds.

use std::fmt;
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::{Agent, AgentConfig, AgentError, Result, Trainer, TrainerConfig};
use robocraft_env::vector::VectorEnv;
use serde::{Deserialize, Serialize};

use super::figures::{Target, median, median_and_range, time_updates, write_targets};

/// What `robocraft bench train` measures: a short seeded training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainBenchOptions {
    /// Robot to train on (a bundled name, `uhg:<name>` or a profile path).
    pub robot: String,
    /// Envs of the vector env.
    pub envs: usize,
    /// Env steps after learning starts, per mode.
    pub steps: u64,
    /// Env steps of random actions before learning starts.
    pub learning_starts: u64,
    /// Hidden layers of actor and critics.
    pub hidden: Vec<usize>,
    /// Learner threads (0: every core).
    pub threads: usize,
    /// Gradient updates per env step (the trainer's `updates_per_step`;
    /// the stated target is for 1).
    pub updates_per_step: f64,
}

impl Default for TrainBenchOptions {
    /// The paper's networks, one env and one update per env step (the
    /// issue's end-to-end measurement), bez1.
    fn default() -> Self {
        Self {
            robot: "bez1".into(),
            envs: 1,
            steps: 400,
            learning_starts: 256,
            hidden: vec![512, 512, 256],
            threads: 0,
            updates_per_step: 1.0,
        }
    }
}

/// The figures of `robocraft bench train`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainBench {
    /// The options measured.
    pub options: TrainBenchOptions,
    /// Updates per second of the learner alone on the run's own buffer
    /// (this and the rates below: the median of the rounds).
    pub learner_updates_per_s: f64,
    /// End-to-end env steps per second, learning after each step.
    pub sequential_steps_per_s: f64,
    /// Updates per second in the same window.
    pub sequential_updates_per_s: f64,
    /// End-to-end env steps per second with learning overlapped (`overlap`).
    pub overlapped_steps_per_s: f64,
    /// Updates per second in the same window.
    pub overlapped_updates_per_s: f64,
    /// Each round's overlapped updates/s over the learner alone's in the
    /// same round.
    pub overlapped_shares: Vec<f64>,
    /// The same for the sequential mode.
    pub sequential_shares: Vec<f64>,
}

/// End-to-end training must reach this share of the learner-only rate.
pub const END_TO_END_TARGET: f64 = 0.9;

impl TrainBench {
    /// The stated targets and the figures measured for them: the issue
    /// states the end-to-end share at 1 update per env step, where the
    /// learner dominates a training step; with fewer updates per step the
    /// simulation takes a growing share and the learner-only rate is no
    /// longer the bound, so no target is stated there.
    pub fn targets(&self) -> Vec<Target> {
        if self.options.updates_per_step < 1.0 {
            return Vec::new();
        }
        vec![Target::at_least(
            "overlapped training / learner-only updates (median round)",
            median(self.overlapped_shares.clone()),
            END_TO_END_TARGET,
        )]
    }
}

impl fmt::Display for TrainBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        writeln!(
            f,
            "training benchmark: CrossQ {:?} on {}, {} env(s), {} update(s) per env step, {} steps per mode after {} random ones",
            o.hidden, o.robot, o.envs, o.updates_per_step, o.steps, o.learning_starts
        )?;
        writeln!(
            f,
            "  learner alone:           {:7.1} updates/s",
            self.learner_updates_per_s
        )?;
        for (what, steps, updates, shares) in [
            (
                "sequential",
                self.sequential_steps_per_s,
                self.sequential_updates_per_s,
                &self.sequential_shares,
            ),
            (
                "overlapped",
                self.overlapped_steps_per_s,
                self.overlapped_updates_per_s,
                &self.overlapped_shares,
            ),
        ] {
            let (mid, lo, hi) = median_and_range(shares);
            writeln!(
                f,
                "  {what}, end to end:  {steps:7.1} env steps/s, {updates:7.1} updates/s ({:.0} % of the learner alone in the same round: median of {}, {:.0}-{:.0} %)",
                100.0 * mid,
                shares.len(),
                100.0 * lo,
                100.0 * hi
            )?;
        }
        let targets = self.targets();
        if targets.is_empty() {
            return writeln!(
                f,
                "  no target below 1 update per env step (the end-to-end target is stated for 1)"
            );
        }
        write_targets(f, &targets)
    }
}

/// Measures `robocraft bench train`: the same seeded training twice, with
/// learning after each env step and overlapped with it, and the learner
/// alone on the first run's buffer, timed after learning starts in
/// five alternating rounds; each round's ratios count.
pub fn train_bench(opts: &TrainBenchOptions) -> Result<TrainBench> {
    AgentError::require_counts(&[
        ("bench.envs", opts.envs as u64),
        ("bench.steps", opts.steps),
    ])?;
    let utd = opts.updates_per_step;
    if !(utd.is_finite() && utd > 0.0) {
        return Err(AgentError::setting(
            "bench.updates_per_step",
            utd,
            "must be a positive finite number",
        ));
    }
    let pool = robocraft_env::robots::compile_pool(std::slice::from_ref(&opts.robot))?;
    let env_config = robocraft_env::fall_recovery::FallRecoveryConfig::default();
    let start = |overlap: bool| -> Result<Trainer<_>> {
        let mut cfg = AgentConfig::crossq();
        cfg.actor_hidden = opts.hidden.clone();
        cfg.critic_hidden = opts.hidden.clone();
        cfg.threads = opts.threads;
        let envs = VectorEnv::fall_recovery(&pool, &env_config, opts.envs, 0)?;
        let (low, high) = (
            envs.action_space().low.clone(),
            envs.action_space().high.clone(),
        );
        let agent = Agent::new(cfg, envs.observation_space().dim(), low, high)?;
        let tc = TrainerConfig {
            learning_starts: opts.learning_starts,
            buffer_size: 100_000,
            overlap,
            updates_per_step: utd,
            ..TrainerConfig::default()
        };
        let mut trainer = Trainer::new(agent, envs, tc)?;
        trainer.run_steps(opts.learning_starts, &mut |_| {})?;
        Ok(trainer)
    };
    // (env steps/s, updates/s, seconds) of `steps` more env steps.
    let timed = |trainer: &mut Trainer<_>, steps: u64| -> Result<(f64, f64, f64)> {
        let (steps0, updates0) = (trainer.env_steps(), trainer.agent().n_updates());
        let t = Instant::now();
        trainer.run_steps(steps, &mut |_| {})?;
        let secs = t.elapsed().as_secs_f64();
        Ok((
            (trainer.env_steps() - steps0) as f64 / secs,
            (trainer.agent().n_updates() - updates0) as f64 / secs,
            secs,
        ))
    };
    let mut sequential = start(false)?;
    let mut overlapped = start(true)?;
    let round_steps = opts.steps.div_ceil(TRAIN_ROUNDS as u64);
    let mut rounds = Vec::with_capacity(TRAIN_ROUNDS);
    // The learner alone runs for as long as the last sequential round took
    // (the first round times the sequential mode first).
    let mut last_seconds = 0.0;
    for r in 0..TRAIN_ROUNDS {
        // A round of each mode and of the learner alone, in an order that
        // turns round every round (ABC, CBA), so that a drifting load
        // weighs on all three alike.
        let mut round = TrainRound::default();
        let mut order = [0, 1, 2];
        if r % 2 == 1 {
            order.reverse();
        }
        for what in order {
            match what {
                0 => {
                    let (steps, updates, secs) = timed(&mut sequential, round_steps)?;
                    round.sequential = (steps, updates);
                    last_seconds = secs;
                }
                1 => {
                    round.overlapped =
                        timed(&mut overlapped, round_steps).map(|(s, u, _)| (s, u))?
                }
                _ => {
                    // The learner alone on the sequential run's buffer.
                    let (agent, buffer) = sequential.agent_and_buffer();
                    let batch_size = agent.config().batch_size;
                    round.learner = time_updates(
                        &mut |b| agent.update(b).map(|_| ()),
                        buffer,
                        batch_size,
                        last_seconds,
                        &mut ChaCha8Rng::seed_from_u64(5 + r as u64),
                    )?
                    .mean;
                }
            }
        }
        rounds.push(round);
    }
    let med = |f: &dyn Fn(&TrainRound) -> f64| median(rounds.iter().map(f).collect());
    Ok(TrainBench {
        options: opts.clone(),
        learner_updates_per_s: med(&|r| r.learner),
        sequential_steps_per_s: med(&|r| r.sequential.0),
        sequential_updates_per_s: med(&|r| r.sequential.1),
        overlapped_steps_per_s: med(&|r| r.overlapped.0),
        overlapped_updates_per_s: med(&|r| r.overlapped.1),
        overlapped_shares: rounds.iter().map(|r| r.overlapped.1 / r.learner).collect(),
        sequential_shares: rounds.iter().map(|r| r.sequential.1 / r.learner).collect(),
    })
}

/// Alternating rounds of each mode in `bench train`.
const TRAIN_ROUNDS: usize = 5;

/// One round of `bench train`: (env steps/s, updates/s) of each mode and
/// the learner alone's updates/s.
#[derive(Clone, Copy, Default)]
struct TrainRound {
    sequential: (f64, f64),
    overlapped: (f64, f64),
    learner: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_options_are_refused_by_name() {
        let Err(err) = train_bench(&TrainBenchOptions {
            steps: 0,
            ..Default::default()
        }) else {
            panic!("zero steps were accepted")
        };
        let err = err.to_string();
        assert!(
            err.contains("bench.steps") && err.contains("at least 1"),
            "{err}"
        );
        for utd in [0.0, -1.0, f64::NAN] {
            let Err(err) = train_bench(&TrainBenchOptions {
                updates_per_step: utd,
                ..Default::default()
            }) else {
                panic!("{utd} updates per env step were accepted")
            };
            let err = err.to_string();
            assert!(err.contains("bench.updates_per_step"), "{utd}: {err}");
        }
    }

    #[test]
    fn the_end_to_end_target_is_judged_at_one_update_per_env_step_only() {
        let at = |updates_per_step: f64| TrainBench {
            options: TrainBenchOptions {
                updates_per_step,
                ..TrainBenchOptions::default()
            },
            learner_updates_per_s: 40.0,
            sequential_steps_per_s: 36.0,
            sequential_updates_per_s: 36.0,
            overlapped_steps_per_s: 37.0,
            overlapped_updates_per_s: 37.0,
            overlapped_shares: vec![0.95, 0.80, 0.91, 0.85, 0.93],
            sequential_shares: vec![0.9; 5],
        };
        let targets = at(1.0).targets();
        assert_eq!(targets.len(), 1);
        // The median of the rounds' shares, not their mean (0.888).
        assert_eq!(targets[0].value, 0.91);
        assert!(targets[0].met());
        assert!(at(2.0).targets()[0].met());
        let below = at(0.5);
        assert!(below.targets().is_empty());
        let text = below.to_string();
        assert!(text.contains("0.5 update(s) per env step"), "{text}");
        assert!(
            text.contains("no target below 1 update per env step"),
            "{text}"
        );
    }
}
