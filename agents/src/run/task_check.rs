//! Checking a checkpoint against the task it is run on.
//!
//! Commands that load a checkpoint (`eval`, `rollout`, `select`,
//! `codesign`, training's `init_from`) call [`resolve_observation`]: an
//! env config that leaves `observation` unset takes the checkpoint's; one
//! that sets another is refused, naming both, unless the user overrides it.
//! Checkpoints written before conventions existed carry no record; they
//! were all trained with [`ObservationConvention::Delayed`].

use std::path::Path;

use robocraft_env::fall_recovery::{FallRecoveryConfig, ObservationConvention};

use crate::error::{AgentError, Result};
use crate::run::policy_checkpoint::{TrainedOn, trained_on};

/// The convention the checkpoint in `dir` (SAC, CrossQ or PPO) was trained
/// with (`Delayed` for checkpoints from before the record existed).
pub fn checkpoint_observation(dir: &Path) -> Result<ObservationConvention> {
    Ok(trained_convention(&trained_on(dir)?))
}

fn trained_convention(trained: &TrainedOn) -> ObservationConvention {
    trained
        .task
        .as_ref()
        .map_or(ObservationConvention::Delayed, |t| t.observation)
}

/// The convention of the checkpoint in `dir`, after checking that it acts
/// on the fall-recovery task: a checkpoint of another observation or
/// action width (another task's) is an error naming both.
pub fn fall_recovery_observation(dir: &Path) -> Result<ObservationConvention> {
    let meta = trained_on(dir)?;
    let (obs, act) = (robocraft_env::fall_recovery::observation::OBS_DIM, 5);
    if meta.obs_dim != obs || meta.act_dim != act {
        return Err(AgentError::checkpoint(
            dir,
            format!(
                "the policy takes {}-d observations and gives {}-d actions, but the fall-recovery \
                 task has {obs}-d observations and {act}-d actions: it was trained on another task",
                meta.obs_dim, meta.act_dim
            ),
        ));
    }
    Ok(trained_convention(&meta))
}

/// Sets `env.observation` for running the checkpoint in `dir` on the
/// fall-recovery task: its own convention where `env` leaves it unset; an
/// error naming both where `env` asks for another, unless `allow_mismatch`.
/// A checkpoint of another observation or action width (another task's) is
/// an error too. Returns the convention used.
pub fn resolve_observation(
    env: &mut FallRecoveryConfig,
    dir: &Path,
    allow_mismatch: bool,
) -> Result<ObservationConvention> {
    let trained = fall_recovery_observation(dir)?;
    match env.observation {
        None => env.observation = Some(trained),
        Some(asked) if asked != trained && !allow_mismatch => {
            return Err(AgentError::checkpoint(
                dir,
                format!(
                    "it was trained with observation = \"{trained}\", but this run asks for \
                     observation = \"{asked}\": the policy would see observations of another \
                     convention. Leave the setting out to use the checkpoint's, or pass \
                     --allow-observation-mismatch to run it anyway"
                ),
            ));
        }
        Some(_) => {}
    }
    Ok(env.observation_convention())
}
