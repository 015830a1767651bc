//! Evaluating policies: episode returns on any [`Env`], and the paper's
//! J(π, ψ) on the fall-recovery task over a seeded set of falls.
//!
//! The fall-recovery evaluation runs the episodes in parallel on a vector
//! env with one batched policy call per step
//! (`robocraft_env::fall_recovery::evaluate_batched`); it
//! uses the same falls as the env crate's sequential `evaluate`, and since a
//! row's action does not depend on the batch, the same results.

use std::path::Path;
use std::sync::Arc;

use robocraft_env::fall_recovery::{
    EpisodeRecord, EvalSummary, FallRecoveryConfig, FallRecoveryEnv, episodes_batched,
};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Env, Policy};

use crate::algorithm::policy::PolicyHandle;
use crate::error::Result;
use crate::run::policy_checkpoint;

/// Returns of `episodes` episodes of `policy` (for an agent's actor,
/// [`PolicyHandle`]: its mode, or samples when made
/// [`PolicyHandle::stochastic`]), episode `i` reset with seed `seed + i`.
pub fn episode_returns<E: Env>(
    env: &mut E,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(episodes);
    for i in 0..episodes as u64 {
        let (mut obs, _) = env.reset(Some(seed.wrapping_add(i)), None)?;
        let mut ret = 0.0;
        loop {
            let action = policy.act(&obs, 1)?;
            let step = env.step(&action)?;
            ret += step.reward;
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        out.push(ret);
    }
    Ok(out)
}

/// Returns of `episodes` episodes of uniformly random actions (the baseline
/// a learner must beat), episode `i` reset with seed `seed + i`.
pub fn random_returns<E: Env>(env: &mut E, episodes: usize, seed: u64) -> Result<Vec<f64>> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6e64);
    let space = env.action_space().clone();
    let mut out = Vec::with_capacity(episodes);
    for i in 0..episodes as u64 {
        env.reset(Some(seed.wrapping_add(i)), None)?;
        let mut ret = 0.0;
        loop {
            let step = env.step(&space.sample(&mut rng))?;
            ret += step.reward;
            if step.done() {
                break;
            }
        }
        out.push(ret);
    }
    Ok(out)
}

/// Mean of a slice (0 for an empty one).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// J(π, ψ) of a deterministic policy on `robot` over `episodes` seeded
/// falls, run on the envs of `envs` (their settings apply; auto-reset is
/// switched off). `env_config` is the config the envs were made with
/// ([`VectorEnv::fall_recovery`]); the summary records its episode length.
pub fn evaluate_on_robot(
    policy: &PolicyHandle,
    robot: Arc<CompiledRobot>,
    episodes: usize,
    seed: u64,
    envs: &mut VectorEnv<FallRecoveryEnv>,
    env_config: &FallRecoveryConfig,
) -> Result<EvalSummary> {
    let records = episodes_on_robot(policy, robot, episodes, seed, envs)?;
    Ok(EvalSummary::from_episodes(
        &records,
        env_config.episode_seconds,
    ))
}

/// The episodes behind [`evaluate_on_robot`], one record per fall in fall
/// order (return, success, the side the robot lay on, ...).
pub fn episodes_on_robot(
    policy: &PolicyHandle,
    robot: Arc<CompiledRobot>,
    episodes: usize,
    seed: u64,
    envs: &mut VectorEnv<FallRecoveryEnv>,
) -> Result<Vec<EpisodeRecord>> {
    let mut p = policy.clone();
    Ok(episodes_batched(envs, &mut p, robot, episodes, seed)?)
}

/// Evaluates the policy of the checkpoint in `checkpoint_dir` on the robot
/// `robot` (a bundled name, `uhg:<name>` or a profile path) over
/// `episodes` seeded falls, with `num_envs` envs in parallel, under the
/// checkpoint's observation convention unless `env_config` sets one
/// (a different one is an error: see [`crate::run::resolve_observation`]).
pub fn evaluate_checkpoint(
    checkpoint_dir: &Path,
    robot: &str,
    episodes: usize,
    seed: u64,
    env_config: &FallRecoveryConfig,
    num_envs: usize,
) -> Result<EvalSummary> {
    let policy = policy_checkpoint::load_policy(checkpoint_dir)?;
    let mut env_config = env_config.clone();
    // Also checks that the policy's widths are the task's.
    crate::run::task_check::resolve_observation(&mut env_config, checkpoint_dir, false)?;
    let compiled = robocraft_env::robots::compile_pool(&[robot])?;
    let n = num_envs.clamp(1, episodes.max(1));
    let mut envs = VectorEnv::fall_recovery(&compiled, &env_config, n, 0)?;
    evaluate_on_robot(
        &policy,
        compiled[0].clone(),
        episodes,
        seed,
        &mut envs,
        &env_config,
    )
}
