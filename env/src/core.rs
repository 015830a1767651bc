//! The `Env` trait: Gymnasium's environment interface in idiomatic Rust.
//!
//! `reset(seed, options)` starts an episode and returns the first observation
//! with an [`Info`]; `step(action)` advances it and returns a [`Step`] with
//! the observation, reward, `terminated` (the task ended: success or failure),
//! `truncated` (a time limit or an external stop) and info. After either flag
//! the caller resets. Observations and actions are `f32` vectors bounded by
//! [`BoxSpace`]s; rewards are `f64`. The same seed and the same actions give
//! the same trajectory, bit for bit, on one machine.

use std::collections::BTreeMap;

use crate::error::Result;
use crate::space::BoxSpace;

/// Diagnostics returned with each observation (Gymnasium's `info` dict).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Info {
    /// Named scalars, e.g. the reward terms (`reward/up`, ...) and `head_height`.
    pub scalars: BTreeMap<&'static str, f64>,
    /// The physics went unstable (NaN, divergence or a MuJoCo warning) and the
    /// episode was ended; the next reset starts clean.
    pub unstable: bool,
    /// Set by [`crate::vector::VectorEnv`] when it auto-reset this env: the
    /// last observation of the finished episode (the returned observation is
    /// already the first of the next one).
    pub final_observation: Option<Vec<f32>>,
    /// Set by the vector env with `final_observation`: the finished episode's info.
    pub final_info: Option<Box<Info>>,
}

impl Info {
    /// The scalar `key`, if present.
    pub fn get(&self, key: &str) -> Option<f64> {
        self.scalars.get(key).copied()
    }
}

/// What `step` returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the action.
    pub obs: Vec<f32>,
    /// The reward for the transition.
    pub reward: f64,
    /// The episode reached a terminal state (the MDP ended).
    pub terminated: bool,
    /// The episode was cut short (time limit, instability): bootstrap from `obs`.
    pub truncated: bool,
    /// Diagnostics.
    pub info: Info,
}

impl Step {
    /// `terminated || truncated`.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A Gymnasium-style environment.
///
/// `Options` is the type of the extra reset arguments (Gymnasium's `options`
/// dict); environments without any use `()`.
pub trait Env: Send {
    /// Extra arguments to `reset` (e.g. the morphology to run the episode on).
    type Options: Clone + Default + Send;

    /// Bounds of the observation vector.
    fn observation_space(&self) -> &BoxSpace;

    /// Bounds of the action vector.
    fn action_space(&self) -> &BoxSpace;

    /// Starts an episode. With `Some(seed)` the env's random generator is
    /// re-seeded first, so the episode (and the ones after it) are reproducible.
    fn reset(
        &mut self,
        seed: Option<u64>,
        options: Option<&Self::Options>,
    ) -> Result<(Vec<f32>, Info)>;

    /// Applies `action` for one control period.
    fn step(&mut self, action: &[f32]) -> Result<Step>;
}

/// A policy over batches: `n` observations in, `n` actions out, both flat
/// row-major. The one policy trait of the workspace: the agents' actor
/// snapshots (`robocraft_agents::PolicyHandle`), the co-design's
/// controllers and hand-written controllers implement it, and
/// [`crate::fall_recovery::evaluate_batched`] runs one over a
/// [`crate::vector::VectorEnv`] with one call per step.
///
/// A closure `FnMut(&[f32], usize) -> Vec<f32>` is a policy that cannot fail.
pub trait Policy {
    /// Actions for `n` observations (`obs.len() == n × obs_dim`); an error
    /// ([`crate::EnvError::Policy`]) when the policy cannot act on them,
    /// e.g. observations of another width than it was trained on.
    fn act(&mut self, obs: &[f32], n: usize) -> Result<Vec<f32>>;
}

impl<F: FnMut(&[f32], usize) -> Vec<f32>> Policy for F {
    fn act(&mut self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        Ok(self(obs, n))
    }
}
