//! The largest counts a user may give (in a config or on the command line)
//! and the check of a buffer's memory against the machine's. A slip (1e12
//! for 1e6) is an error naming the field, its value and the allowed range
//! before anything is allocated or started, rather than an abort on a
//! failed allocation or hours of work nobody asked for.

use crate::error::{AgentError, Result};

/// The most parallel envs of a run or an evaluation.
pub const MAX_ENVS: u64 = 1024;
/// The most episodes of one evaluation.
pub const MAX_EPISODES: u64 = 100_000;
/// The most transitions of a replay buffer or a distillation's dataset
/// (and the most critic warm-up steps, which fill one): 100 million, 24 GB
/// at the fall-recovery task's widths.
pub const MAX_TRANSITIONS: u64 = 100_000_000;

/// Checks each `(name, value, max)`: `value` must be in `1..=max`.
pub fn require_in_range(counts: &[(&str, u64, u64)]) -> Result<()> {
    for &(name, value, max) in counts {
        if value == 0 || value > max {
            return Err(AgentError::setting(
                name,
                value,
                format!("must be in 1..={max}"),
            ));
        }
    }
    Ok(())
}

/// The memory the machine has available for a new allocation, in bytes
/// (`MemAvailable` of `/proc/meminfo`; `None` where it cannot be read).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// The bytes of a replay buffer of `capacity` transitions of these widths
/// (observation and next observation, action, reward, done flag; f32).
pub fn buffer_bytes(capacity: u64, obs_dim: usize, act_dim: usize) -> Option<u64> {
    let per = (2 * obs_dim as u64)
        .checked_add(act_dim as u64)?
        .checked_add(2)?
        .checked_mul(4)?;
    capacity.checked_mul(per)
}

/// Refuses a buffer (setting `name`, `capacity` transitions) that needs
/// more memory than the machine has available, before it is allocated.
pub fn check_buffer_memory(
    name: &str,
    capacity: u64,
    obs_dim: usize,
    act_dim: usize,
) -> Result<()> {
    let gib = |b: u64| b as f64 / f64::from(1u32 << 30);
    let Some(needed) = buffer_bytes(capacity, obs_dim, act_dim) else {
        return Err(AgentError::setting(
            name,
            capacity,
            "is too large to count in bytes",
        ));
    };
    if let Some(available) = available_memory()
        && needed > available
    {
        return Err(AgentError::setting(
            name,
            capacity,
            format!(
                "needs {:.1} GiB for its buffer ({} observation, {} action floats a transition), \
                 more than the {:.1} GiB this machine has available: lower it",
                gib(needed),
                obs_dim,
                act_dim,
                gib(available)
            ),
        ));
    }
    Ok(())
}
