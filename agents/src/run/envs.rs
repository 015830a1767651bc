//! Compiling robots by name and building the vector envs that training,
//! distillation and evaluation run on.

use std::sync::Arc;

use robocraft_env::fall_recovery::{FallCache, FallRecoveryConfig, FallRecoveryEnv};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, robots};

use crate::error::Result;
use crate::nn::linalg::resolve_threads;

/// Compiles robots by name.
pub fn compile_robots(names: &[String]) -> Result<Vec<Arc<CompiledRobot>>> {
    names
        .iter()
        .map(|n| Ok(CompiledRobot::from_profile(Arc::new(robots::resolve(n)?))?))
        .collect()
}

/// A vector env of `n` fall-recovery envs over `pool`, sharing one fall cache.
pub fn make_envs(
    pool: &[Arc<CompiledRobot>],
    config: &FallRecoveryConfig,
    n: usize,
    threads: usize,
) -> Result<VectorEnv<FallRecoveryEnv>> {
    let cache = FallCache::new();
    let envs = (0..n)
        .map(|_| {
            Ok(FallRecoveryEnv::new(pool.to_vec(), config.clone())?.with_fall_cache(cache.clone()))
        })
        .collect::<Result<Vec<_>>>()?;
    let threads = if threads == 0 {
        resolve_threads(0).min(n)
    } else {
        threads
    };
    Ok(VectorEnv::new(envs, threads)?)
}
