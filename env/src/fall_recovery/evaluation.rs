//! Evaluation J(π, ψ): the mean episode return of a deterministic policy
//! over a fixed, seeded set of falls, with the get-up success rate and the
//! mean of each reward term.

use std::sync::Arc;

use super::{FallId, FallRecoveryEnv, FallResetOptions, RewardTerms};
use crate::core::{Env, Policy};
use crate::error::{EnvError, Result};
use crate::robot::CompiledRobot;
use crate::vector::VectorEnv;

/// The result of an evaluation.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalSummary {
    /// Number of episodes.
    pub episodes: usize,
    /// Mean episode return: J(π, ψ).
    pub mean_return: f64,
    /// Standard deviation of the episode returns.
    pub std_return: f64,
    /// Fraction of episodes ending with the head within the success tolerance of the standing height.
    pub success_rate: f64,
    /// Mean over episodes of the final head height over the robot's
    /// standing head height (1: standing; a kneeling robot ends lower).
    #[serde(default)]
    pub mean_final_head_ratio: f64,
    /// Fraction of episodes ended by the termination rule (trunk pitched
    /// past the limit, or the pitch rate over its limit) before the time limit.
    #[serde(default)]
    pub terminated_rate: f64,
    /// Mean episode length (control steps).
    pub mean_length: f64,
    /// Per-step mean of each reward term, in [`RewardTerms::KEYS`] order.
    pub term_means: [f64; 5],
    /// Episodes that ended in unstable physics.
    pub unstable: usize,
    /// The episode length setting used (s).
    pub episode_seconds: f64,
}

impl EvalSummary {
    /// Folds finished episodes (return, length, success, unstable, per-term sums) into a summary.
    pub fn from_episodes(episodes: &[EpisodeRecord], episode_seconds: f64) -> Self {
        let n = episodes.len().max(1) as f64;
        let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n;
        let var = episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n;
        let steps: usize = episodes.iter().map(|e| e.length).sum();
        let mut term_means = [0.0; 5];
        for e in episodes {
            for (m, t) in term_means.iter_mut().zip(e.term_sums) {
                *m += t;
            }
        }
        for m in &mut term_means {
            *m /= steps.max(1) as f64;
        }
        Self {
            episodes: episodes.len(),
            mean_return: mean,
            std_return: var.sqrt(),
            success_rate: episodes.iter().filter(|e| e.success).count() as f64 / n,
            mean_final_head_ratio: episodes.iter().map(|e| e.final_head_ratio).sum::<f64>() / n,
            terminated_rate: episodes.iter().filter(|e| e.terminated).count() as f64 / n,
            mean_length: steps as f64 / n,
            term_means,
            unstable: episodes.iter().filter(|e| e.unstable).count(),
            episode_seconds,
        }
    }
}

/// One finished episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeRecord {
    /// Return.
    pub ret: f64,
    /// Length in control steps.
    pub length: usize,
    /// Get-up success at the end.
    pub success: bool,
    /// Final head height over the standing head height.
    pub final_head_ratio: f64,
    /// Ended by the termination rule.
    pub terminated: bool,
    /// Ended in unstable physics.
    pub unstable: bool,
    /// Sum over the episode of each reward term.
    pub term_sums: [f64; 5],
    /// Trunk pitch in the episode's first observation (rad): the side the
    /// fall left the robot on (face down or on its back), by which get-ups
    /// can be told apart.
    pub start_pitch: f64,
}

impl EpisodeRecord {
    /// A record for an episode whose first observation is `obs`.
    pub fn starting_at(obs: &[f32]) -> Self {
        Self {
            start_pitch: f64::from(obs[super::observation::RPY.start + 1]),
            ..Self::default()
        }
    }

    /// Adds one step's info.
    pub fn add(&mut self, step: &crate::core::Step) {
        self.ret += step.reward;
        self.length += 1;
        for (s, k) in self.term_sums.iter_mut().zip(RewardTerms::KEYS) {
            *s += step.info.get(k).unwrap_or(0.0);
        }
        if step.done() {
            self.success = step.info.get("success") == Some(1.0);
            self.final_head_ratio = step.info.get("head_ratio").unwrap_or(0.0);
            self.terminated = step.terminated;
            self.unstable = step.info.unstable;
        }
    }
}

/// The reset seed and fall of evaluation episode `i` of a set seeded `seed`.
pub fn evaluation_episode(seed: u64, i: u64) -> (u64, FallId) {
    (
        seed.wrapping_mul(1_000_003).wrapping_add(i),
        FallId {
            seed: seed ^ 0xE7A1_5EED,
            index: i,
        },
    )
}

/// Evaluates `policy` (observation → action) on `robot` (or the env's pool)
/// over `episodes` seeded falls, one after another in this thread.
pub fn evaluate<P: FnMut(&[f32]) -> Vec<f32>>(
    env: &mut FallRecoveryEnv,
    robot: Option<Arc<CompiledRobot>>,
    episodes: usize,
    seed: u64,
    mut policy: P,
) -> Result<EvalSummary> {
    let mut records = Vec::with_capacity(episodes);
    for i in 0..episodes as u64 {
        let (reset_seed, fall) = evaluation_episode(seed, i);
        let options = FallResetOptions {
            robot: robot.clone(),
            fall: Some(fall),
            ..Default::default()
        };
        records.push(run_episode(env, reset_seed, &options, &mut policy)?);
    }
    Ok(EvalSummary::from_episodes(
        &records,
        env.config().episode_seconds,
    ))
}

/// Runs one episode of `policy` from `env.reset(Some(seed), Some(options))`
/// to its end, and records it.
pub fn run_episode<P: FnMut(&[f32]) -> Vec<f32>>(
    env: &mut FallRecoveryEnv,
    seed: u64,
    options: &FallResetOptions,
    policy: &mut P,
) -> Result<EpisodeRecord> {
    let (mut obs, _) = env.reset(Some(seed), Some(options))?;
    let mut rec = EpisodeRecord::starting_at(&obs);
    loop {
        let action = policy(&obs);
        let step = env.step(&action)?;
        rec.add(&step);
        if step.done() {
            return Ok(rec);
        }
        obs = step.obs;
    }
}

/// Evaluates a batched policy on `robot` over `episodes` seeded falls (the
/// same falls as [`evaluate`]), running the episodes in parallel on the
/// vector env's workers with one policy call per step for all running ones.
/// The vector env's auto-reset is switched off for the duration.
pub fn evaluate_batched(
    venv: &mut VectorEnv<FallRecoveryEnv>,
    policy: &mut dyn Policy,
    robot: Arc<CompiledRobot>,
    episodes: usize,
    seed: u64,
    episode_seconds: f64,
) -> Result<EvalSummary> {
    let records = episodes_batched(venv, policy, robot, episodes, seed)?;
    Ok(EvalSummary::from_episodes(&records, episode_seconds))
}

/// The episodes behind [`evaluate_batched`], one record per fall in fall
/// order (for per-episode reports).
pub fn episodes_batched(
    venv: &mut VectorEnv<FallRecoveryEnv>,
    policy: &mut dyn Policy,
    robot: Arc<CompiledRobot>,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EpisodeRecord>> {
    venv.set_auto_reset(false);
    let n_envs = venv.num_envs();
    let obs_dim = venv.observation_space().dim();
    let act_dim = venv.action_space().dim();
    let mut records = Vec::with_capacity(episodes);
    let mut next = 0usize;
    while next < episodes {
        let batch = (episodes - next).min(n_envs);
        let requests = (0..batch)
            .map(|k| {
                let (reset_seed, fall) = evaluation_episode(seed, (next + k) as u64);
                (
                    k,
                    Some(reset_seed),
                    Some(FallResetOptions {
                        robot: Some(robot.clone()),
                        fall: Some(fall),
                        ..Default::default()
                    }),
                )
            })
            .collect();
        let mut obs = vec![0f32; n_envs * obs_dim];
        let mut recs = vec![EpisodeRecord::default(); batch];
        for (k, o, _) in venv.reset_envs(requests)? {
            obs[k * obs_dim..(k + 1) * obs_dim].copy_from_slice(&o);
            recs[k] = EpisodeRecord::starting_at(&o);
        }
        let mut running: Vec<bool> = (0..n_envs).map(|k| k < batch).collect();
        while running.iter().any(|&r| r) {
            // One policy call for the envs still running, in env order.
            let live: Vec<usize> = (0..n_envs).filter(|&k| running[k]).collect();
            let live_obs: Vec<f32> = live
                .iter()
                .flat_map(|&k| obs[k * obs_dim..(k + 1) * obs_dim].iter().copied())
                .collect();
            let live_act = policy.act(&live_obs, live.len())?;
            // A policy that returns another number of actions would shift
            // every env's action onto its neighbour's (or run out).
            if live_act.len() != live.len() * act_dim {
                return Err(EnvError::Other(format!(
                    "the policy returned {} action values for {} observations; it must return {} \
                     ({act_dim} per observation)",
                    live_act.len(),
                    live.len(),
                    live.len() * act_dim
                )));
            }
            let mut actions = vec![0f32; n_envs * act_dim];
            for (j, &k) in live.iter().enumerate() {
                actions[k * act_dim..(k + 1) * act_dim]
                    .copy_from_slice(&live_act[j * act_dim..(j + 1) * act_dim]);
            }
            let out = venv.step(&actions)?;
            for &k in &live {
                let step = crate::core::Step {
                    obs: out.obs[k * obs_dim..(k + 1) * obs_dim].to_vec(),
                    reward: out.rewards[k],
                    terminated: out.terminated[k],
                    truncated: out.truncated[k],
                    info: out.infos[k].clone(),
                };
                recs[k].add(&step);
                if step.done() {
                    running[k] = false;
                }
                obs[k * obs_dim..(k + 1) * obs_dim].copy_from_slice(&step.obs);
            }
        }
        records.extend(recs);
        next += batch;
    }
    Ok(records)
}
