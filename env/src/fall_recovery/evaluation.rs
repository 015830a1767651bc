//! Evaluation J(π, ψ): the mean episode return of a deterministic policy
//! over a fixed, seeded set of falls, with the get-up success rate and the
//! mean of each reward term.

use std::sync::Arc;

use super::{FallId, FallRecoveryEnv, FallResetOptions, RewardTerms};
use crate::core::Env;
use crate::error::Result;
use crate::robot::CompiledRobot;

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
    /// Ended in unstable physics.
    pub unstable: bool,
    /// Sum over the episode of each reward term.
    pub term_sums: [f64; 5],
}

impl EpisodeRecord {
    /// Adds one step's info.
    pub fn add(&mut self, step: &crate::core::Step) {
        self.ret += step.reward;
        self.length += 1;
        for (s, k) in self.term_sums.iter_mut().zip(RewardTerms::KEYS) {
            *s += step.info.get(k).unwrap_or(0.0);
        }
        if step.done() {
            self.success = step.info.get("success") == Some(1.0);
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
        };
        let (mut obs, _) = env.reset(Some(reset_seed), Some(&options))?;
        let mut rec = EpisodeRecord::default();
        loop {
            let action = policy(&obs);
            let step = env.step(&action)?;
            rec.add(&step);
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        records.push(rec);
    }
    Ok(EvalSummary::from_episodes(
        &records,
        env.config().episode_seconds,
    ))
}
