//! A checkpoint of any algorithm as a policy: which kind a folder holds
//! (SAC/CrossQ's `agent.json` or PPO's `ppo.json`), its policy, and the
//! widths and task it was trained on. This is what `eval`, `select`,
//! `video`, a training run's final evaluation, distillation's teachers and
//! the Python package load, so a PPO checkpoint runs wherever a SAC or
//! CrossQ one does.

use std::path::Path;

use crate::algorithm::device::DeviceKind;
use crate::algorithm::policy::PolicyHandle;
use crate::algorithm::task::TaskRecord;
use crate::error::Result;
use crate::run::checkpoint::{load_agent_weights, read_agent_meta};
use crate::run::ppo_checkpoint::{is_ppo_checkpoint, load_ppo_agent, read_ppo_meta};

/// The deterministic policy of the checkpoint in `dir` (SAC, CrossQ or
/// PPO), on the CPU whatever device trained it.
pub fn load_policy(dir: &Path) -> Result<PolicyHandle> {
    if is_ppo_checkpoint(dir) {
        let agent = load_ppo_agent(dir, Some(DeviceKind::Cpu))?;
        return Ok(PolicyHandle::from_ppo(agent));
    }
    Ok(PolicyHandle::from_agent(&load_agent_weights(dir)?, 0))
}

/// What a checkpoint's policy was trained on.
pub(crate) struct TrainedOn {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// The task record (none in checkpoints from before records existed).
    pub task: Option<TaskRecord>,
}

/// The widths and task of the checkpoint in `dir`, read from its JSON
/// description (sealed) without loading its networks.
pub(crate) fn trained_on(dir: &Path) -> Result<TrainedOn> {
    if is_ppo_checkpoint(dir) {
        let meta = read_ppo_meta(dir)?;
        return Ok(TrainedOn {
            obs_dim: meta.obs_dim,
            act_dim: meta.action_low.len(),
            task: meta.task,
        });
    }
    let meta = read_agent_meta(dir)?;
    Ok(TrainedOn {
        obs_dim: meta.obs_dim,
        act_dim: meta.action_low.len(),
        task: meta.task,
    })
}
