//! What a policy depends on in the task it was trained on, recorded in its
//! checkpoint: the observation convention (a policy trained on one
//! convention sees nonsense under the other) and the episode settings.
//!
//! Checking a checkpoint's record against the task it is run on is the run
//! tooling's job (`crate::run::resolve_observation`).

use serde::{Deserialize, Serialize};

use robocraft_env::fall_recovery::{FallRecoveryConfig, ObservationConvention};

/// The task settings a checkpoint's agent was trained under.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskRecord {
    /// The observation convention.
    pub observation: ObservationConvention,
    /// Episode length of the training episodes (s).
    pub episode_seconds: f64,
    /// Control period (s).
    pub control_dt: f64,
}

impl TaskRecord {
    /// The record of training on the fall-recovery task with `env`.
    pub fn of(env: &FallRecoveryConfig) -> Self {
        Self {
            observation: env.observation_convention(),
            episode_seconds: env.episode_seconds,
            control_dt: env.control_dt,
        }
    }
}
