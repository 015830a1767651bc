//! The observation-convention flags shared by the commands that run a
//! checkpoint (`eval`, `select`, `codesign`) or train (`train`): by default a checkpoint runs
//! under the convention it was trained with (see `robocraft_agents::run::resolve_observation`).

use std::path::Path;

use robocraft_agents::run::resolve_observation;
use robocraft_env::fall_recovery::{FallRecoveryConfig, ObservationConvention};

/// `--observation` and `--allow-observation-mismatch`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ObservationArgs {
    /// Observation convention of the env: `reference` (what the public
    /// reference env computes) or `delayed` (every sensor 50 ms old).
    /// Default: the one the checkpoint was trained with.
    #[arg(long)]
    pub observation: Option<ObservationConvention>,
    /// Run a checkpoint even under a convention it was not trained with.
    #[arg(long)]
    pub allow_observation_mismatch: bool,
}

impl ObservationArgs {
    /// Sets `env.observation` for running the checkpoint in `dir`: the
    /// flag's convention if given (or one already set), else the
    /// checkpoint's; a mismatch is an error unless allowed.
    pub fn apply(&self, env: &mut FallRecoveryConfig, dir: &Path) -> anyhow::Result<()> {
        if self.observation.is_some() {
            env.observation = self.observation;
        }
        resolve_observation(env, dir, self.allow_observation_mismatch)?;
        Ok(())
    }

    /// Sets a training run's convention and its permission to start from a
    /// checkpoint of another one; a flag not given leaves the config's.
    pub fn apply_to_run(&self, env: &mut FallRecoveryConfig, allow_mismatch: &mut bool) {
        if self.observation.is_some() {
            env.observation = self.observation;
        }
        if self.allow_observation_mismatch {
            *allow_mismatch = true;
        }
    }
}
