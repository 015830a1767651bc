//! Compute budgets of training runs: a run may stop once it has spent a
//! given amount of CPU time, counted over all of its sessions.
//!
//! Learning is compared per CPU-hour (the learning-recipe study,
//! `docs/learning_per_cpu_hour.md`): a budget in CPU time, not wall-clock
//! time, is fair between settings that use a different number of threads,
//! and between runs on a machine that other work shares. The process's CPU
//! time (user + system, all threads, `getrusage(RUSAGE_SELF)`) is what is
//! counted, from the start of the training loop; set-up (compiling the
//! robots, reading a checkpoint) is left out.
//!
//! Every checkpoint keeps what the run had spent until then in
//! [`SPENT_FILE`] (sealed JSON), so a killed run resumed from its newest
//! checkpoint counts the time before the kill as spent (up to that
//! checkpoint: the work after it is redone and counted again, as it is
//! spent again).

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

/// The file in a checkpoint folder that records what the run had spent.
pub const SPENT_FILE: &str = "spent.json";

/// Compute a run has spent, over all of its sessions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spent {
    /// Process CPU seconds (user + system, every thread) in training loops.
    pub cpu_seconds: f64,
    /// Wall-clock seconds in training loops.
    pub wall_seconds: f64,
}

impl Spent {
    /// Reads a checkpoint's record; a checkpoint from before budgets were
    /// kept has none, and counts as nothing spent.
    pub fn load(checkpoint: &Path) -> Result<Spent> {
        let path = checkpoint.join(SPENT_FILE);
        if !path.exists() {
            return Ok(Spent::default());
        }
        let spent: Spent = robocraft_fsutil::read_json_sealed(&path)?;
        let fine = |x: f64| x.is_finite() && x >= 0.0;
        if !(fine(spent.cpu_seconds) && fine(spent.wall_seconds)) {
            return Err(AgentError::Config {
                path,
                message: format!(
                    "cpu_seconds {} and wall_seconds {} must be finite and not negative",
                    spent.cpu_seconds, spent.wall_seconds
                ),
            });
        }
        Ok(spent)
    }

    /// Writes the record into a checkpoint folder (atomically, sealed).
    pub fn save(&self, checkpoint: &Path) -> Result<()> {
        Ok(robocraft_fsutil::write_json_sealed(
            checkpoint.join(SPENT_FILE),
            self,
        )?)
    }

    /// CPU hours (the study's unit).
    pub fn cpu_hours(&self) -> f64 {
        self.cpu_seconds / 3600.0
    }
}

/// The CPU time of this process so far (user + system, all threads).
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0.0;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// A training session's meter: what earlier sessions spent plus this one's
/// CPU and wall time, against an optional limit in CPU seconds.
#[derive(Debug)]
pub struct CpuMeter {
    before: Spent,
    limit_seconds: Option<f64>,
    cpu_at_start: f64,
    wall_at_start: Instant,
}

impl CpuMeter {
    /// Starts metering now, on top of `before`, stopping at
    /// `limit_minutes` of CPU time in all (none: no limit).
    pub fn start(before: Spent, limit_minutes: Option<f64>) -> CpuMeter {
        CpuMeter {
            before,
            limit_seconds: limit_minutes.map(|m| m * 60.0),
            cpu_at_start: process_cpu_seconds(),
            wall_at_start: Instant::now(),
        }
    }

    /// Starts metering a session that resumes from `checkpoint` (counting
    /// what it recorded as spent) or starts a run afresh (`None`).
    pub fn resuming(checkpoint: Option<&Path>, limit_minutes: Option<f64>) -> Result<CpuMeter> {
        let before = checkpoint.map(Spent::load).transpose()?.unwrap_or_default();
        Ok(CpuMeter::start(before, limit_minutes))
    }

    /// Says on stderr that the budget stopped the run at `env_steps` of `total_steps`.
    pub(crate) fn note_stop(&self, env_steps: u64, total_steps: u64) {
        eprintln!(
            "stopped at env step {env_steps} of {total_steps}: the run has spent its CPU budget \
             ({:.1} of {} CPU minutes); raise cpu_budget_minutes (--cpu-budget) to carry on from here",
            self.spent().cpu_seconds / 60.0,
            self.limit_seconds.map_or(f64::INFINITY, |s| s / 60.0)
        );
    }

    /// Spent so far, this session included.
    pub fn spent(&self) -> Spent {
        Spent {
            cpu_seconds: self.before.cpu_seconds + (process_cpu_seconds() - self.cpu_at_start),
            wall_seconds: self.before.wall_seconds + self.wall_at_start.elapsed().as_secs_f64(),
        }
    }

    /// Whether the limit is reached.
    pub fn exhausted(&self) -> bool {
        self.limit_seconds
            .is_some_and(|limit| self.spent().cpu_seconds >= limit)
    }
}

/// Checks a budget setting: positive and finite, at most a year of CPU.
pub(crate) fn validate_minutes(field: &str, minutes: Option<f64>) -> Result<()> {
    match minutes {
        Some(m) if !(m.is_finite() && m > 0.0 && m <= 525_600.0) => Err(AgentError::setting(
            field,
            m,
            "must be a number of CPU minutes in (0, 525600]",
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_meter_counts_cpu_spent_in_this_process() {
        let meter = CpuMeter::start(
            Spent {
                cpu_seconds: 10.0,
                wall_seconds: 20.0,
            },
            Some(10.0 / 60.0 + 0.05 / 60.0),
        );
        assert!(!meter.exhausted(), "10 s spent of a 10.05 s budget");
        // Spin until the process has used 0.1 s more CPU.
        let t0 = process_cpu_seconds();
        let mut x = 0u64;
        while process_cpu_seconds() - t0 < 0.1 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        let spent = meter.spent();
        assert!(spent.cpu_seconds >= 10.1, "{spent:?}");
        assert!(spent.wall_seconds >= 20.0, "{spent:?}");
        assert!(meter.exhausted());
        assert!(!CpuMeter::start(spent, None).exhausted());
    }

    #[test]
    fn budgets_out_of_range_are_refused() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e9] {
            let err = validate_minutes("cpu_budget_minutes", Some(bad)).unwrap_err();
            assert!(err.to_string().contains("cpu_budget_minutes"), "{err}");
        }
        validate_minutes("cpu_budget_minutes", Some(15.0)).unwrap();
        validate_minutes("cpu_budget_minutes", None).unwrap();
    }

    #[test]
    fn a_spent_record_round_trips_and_a_bad_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(Spent::load(dir.path()).unwrap(), Spent::default());
        let s = Spent {
            cpu_seconds: 12.5,
            wall_seconds: 7.25,
        };
        s.save(dir.path()).unwrap();
        assert_eq!(Spent::load(dir.path()).unwrap(), s);
        Spent {
            cpu_seconds: -1.0,
            wall_seconds: 0.0,
        }
        .save(dir.path())
        .unwrap();
        let err = Spent::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains("spent.json") && err.contains("-1"), "{err}");
    }
}
