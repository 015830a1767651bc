//! PPO checkpoints, in the project's format (safetensors plus JSON, every
//! file written atomically and checked by SHA-256 on load):
//! - `ppo.json`: format `robocraft-ppo` and version, the [`PpoConfig`],
//!   the spaces, the update counter, Adam's step counts, the observation
//!   normaliser (its running mean and variance in `f64`), the generator
//!   of the action noise and minibatches, the task record and each tensor
//!   file's SHA-256;
//! - `weights.safetensors`: `actor.<tensor>` and `value.<tensor>`
//!   (`fc<l>.weight` `[in, out]`, `fc<l>.bias`, `head.weight`, `head.bias`;
//!   the actor's head is `[hidden, 2·A]`: means, then log σ, as the
//!   SAC/CrossQ actor's);
//! - `optimizer.safetensors`: Adam's moments, `<net>.adam_m.<tensor>` and
//!   `<net>.adam_v.<tensor>`.
//!
//! A trainer checkpoint adds `trainer.json` (sealed: the loop's counters,
//! generators, reward scaler and the env count), from which
//! [`PpoTrainer::resume`] continues exactly.

use std::collections::BTreeMap;
use std::path::Path;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use robocraft_env::Env;
use robocraft_env::vector::VectorEnv;

use crate::algorithm::ppo::{DeviceKind, Net, ObsNormalizer, PpoAgent, PpoConfig};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::run::checkpoint::{
    TensorFile, TensorSet, VERSION, check_header, check_header_of, read_json, read_verified,
};
use crate::run::ppo_trainer::{PpoTrainer, PpoTrainerState};

/// The version of `ppo.json` this code writes: 2, sealed (see
/// `robocraft_fsutil`). Version 1, written without a seal before
/// seals reached PPO checkpoints, is still read; a version 2 file without
/// its seal is refused.
pub const PPO_VERSION: u32 = 2;

/// The `format` field of `ppo.json`.
pub const PPO_FORMAT: &str = "robocraft-ppo";
/// The `format` field of a PPO `trainer.json`.
pub const PPO_TRAINER_FORMAT: &str = "robocraft-ppo-trainer";
/// The agent description's file name.
pub const PPO_META: &str = "ppo.json";

const WEIGHTS: &str = "weights.safetensors";
const OPTIMIZER: &str = "optimizer.safetensors";

/// `ppo.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoMeta {
    /// [`PPO_FORMAT`].
    pub format: String,
    /// The checkpoint version.
    pub version: u32,
    /// The agent's settings.
    pub config: PpoConfig,
    /// Observation width.
    pub obs_dim: usize,
    /// Lower action bounds.
    pub action_low: Vec<f32>,
    /// Upper action bounds.
    pub action_high: Vec<f32>,
    /// Gradient steps done.
    pub n_updates: u64,
    /// Adam step counts: actor, value.
    pub adam_steps: [u64; 2],
    /// The observation normaliser.
    pub obs_norm: ObsNormalizer,
    /// The action-noise and minibatch generator.
    pub rng: ChaCha8Rng,
    /// SHA-256 of each tensor file.
    pub files: BTreeMap<String, String>,
    /// The task settings it was trained under.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskRecord>,
}

/// PPO's `trainer.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PpoTrainerMeta {
    format: String,
    version: u32,
    num_envs: usize,
    state: PpoTrainerState,
}

fn nets(agent: &PpoAgent) -> [(&'static str, &Net); 2] {
    [("actor", agent.actor()), ("value", agent.value_net())]
}

/// Writes `agent` into `dir` (created if needed).
pub fn save_ppo_agent(agent: &PpoAgent, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| AgentError::io(dir, e))?;
    let mut weights = TensorSet::default();
    let mut optim = TensorSet::default();
    let opts = [&agent.actor_opt, &agent.value_opt];
    for ((name, net), opt) in nets(agent).into_iter().zip(opts) {
        for (k, p) in net.params.iter().enumerate() {
            weights.add(format!("{name}.{}", p.name), p.shape.clone(), &p.values()?);
            for (moment, t) in [("adam_m", &opt.m[k]), ("adam_v", &opt.v[k])] {
                let values = crate::algorithm::ppo::nets::to_host(t)?;
                optim.add(
                    format!("{name}.{moment}.{}", p.name),
                    p.shape.clone(),
                    &values,
                );
            }
        }
    }
    let mut files = BTreeMap::new();
    files.insert(WEIGHTS.to_string(), weights.write(&dir.join(WEIGHTS))?);
    files.insert(OPTIMIZER.to_string(), optim.write(&dir.join(OPTIMIZER))?);
    let meta = PpoMeta {
        format: PPO_FORMAT.into(),
        version: PPO_VERSION,
        config: agent.config().clone(),
        obs_dim: agent.obs_dim(),
        action_low: agent.action_low().to_vec(),
        action_high: agent.action_high().to_vec(),
        n_updates: agent.n_updates,
        adam_steps: [agent.actor_opt.t, agent.value_opt.t],
        obs_norm: agent.obs_norm.clone(),
        rng: agent.rng.clone(),
        files,
        task: agent.task().cloned(),
    };
    // Sealed: the checkpoint's description (and the hashes of its tensor
    // files in it) is read only as this program wrote it.
    robocraft_fsutil::write_json_sealed(dir.join(PPO_META), &meta)?;
    Ok(())
}

/// Reads and checks `ppo.json`.
pub fn read_ppo_meta(dir: &Path) -> Result<PpoMeta> {
    let path = dir.join(PPO_META);
    // Read for its errors (not found, malformed) first, then for its seal.
    let _: serde_json::Value = read_json(&path)?;
    let meta: PpoMeta =
        robocraft_fsutil::read_json_sealed_since(&path, "version", PPO_VERSION.into())?;
    check_header_of(
        &path,
        &meta.format,
        PPO_FORMAT,
        meta.version,
        &[1, PPO_VERSION],
    )?;
    meta.config
        .validate("config")
        .map_err(|e| AgentError::checkpoint(&path, e.to_string()))?;
    Ok(meta)
}

/// Whether `dir` holds a PPO checkpoint (a `ppo.json`).
pub fn is_ppo_checkpoint(dir: &Path) -> bool {
    dir.join(PPO_META).is_file()
}

/// Loads the PPO agent saved in `dir`, everything restored (networks,
/// Adam, normaliser, counters, generator); `device` overrides the one it
/// was trained on (results on another device differ by rounding).
pub fn load_ppo_agent(dir: &Path, device: Option<DeviceKind>) -> Result<PpoAgent> {
    let meta = read_ppo_meta(dir)?;
    let mut config = meta.config.clone();
    if let Some(d) = device {
        config.device = d;
    }
    let mut agent = PpoAgent::new(
        config,
        meta.obs_dim,
        meta.action_low.clone(),
        meta.action_high.clone(),
    )
    .map_err(|e| AgentError::checkpoint(dir.join(PPO_META), e.to_string()))?;
    let weights = TensorFile::open(dir, WEIGHTS, &meta.files)?;
    let optim = TensorFile::open(dir, OPTIMIZER, &meta.files)?;
    let (wt, ot) = (weights.tensors(), optim.tensors());
    let device = agent.actor().params[0].var.device().clone();
    for (name, net, opt) in [
        ("actor", &agent.actor, &mut agent.actor_opt),
        ("value", &agent.value, &mut agent.value_opt),
    ] {
        for (k, p) in net.params.iter().enumerate() {
            let mut buf = vec![0f32; p.shape.iter().product()];
            weights.read_into(&wt, &format!("{name}.{}", p.name), &p.shape, &mut buf)?;
            p.set_values(buf.clone())?;
            for (moment, slot) in [("adam_m", &mut opt.m[k]), ("adam_v", &mut opt.v[k])] {
                optim.read_into(
                    &ot,
                    &format!("{name}.{moment}.{}", p.name),
                    &p.shape,
                    &mut buf,
                )?;
                *slot = candle_core::Tensor::from_vec(buf.clone(), p.shape.as_slice(), &device)?;
            }
        }
    }
    agent.actor_opt.t = meta.adam_steps[0];
    agent.value_opt.t = meta.adam_steps[1];
    agent.n_updates = meta.n_updates;
    agent.obs_norm = meta.obs_norm;
    agent.rng = meta.rng;
    agent.task = meta.task;
    Ok(agent)
}

impl<E: Env + 'static> PpoTrainer<E> {
    /// Saves the whole training state into `dir`: the agent and the loop's
    /// counters and generators. An episode boundary (see `ppo_trainer.rs`).
    pub fn save(&mut self, dir: &Path) -> Result<()> {
        self.restart_episodes()?;
        save_ppo_agent(self.agent(), dir)?;
        let meta = PpoTrainerMeta {
            format: PPO_TRAINER_FORMAT.into(),
            version: VERSION,
            num_envs: self.envs_mut().num_envs(),
            state: self.state().clone(),
        };
        robocraft_fsutil::write_json_sealed(dir.join("trainer.json"), &meta)?;
        Ok(())
    }

    /// Resumes the training state saved by [`PpoTrainer::save`] in `dir`
    /// on `envs` (built as for the original run, with as many envs).
    pub fn resume(dir: &Path, envs: VectorEnv<E>, device: Option<DeviceKind>) -> Result<Self> {
        let meta = read_trainer_meta(dir)?;
        if meta.num_envs != envs.num_envs() {
            return Err(AgentError::checkpoint(
                dir.join("trainer.json"),
                format!(
                    "saved with {} envs, resumed on {}: an exact resume needs the same count",
                    meta.num_envs,
                    envs.num_envs()
                ),
            ));
        }
        let agent = load_ppo_agent(dir, device)?;
        PpoTrainer::from_parts(agent, envs, meta.state)
    }
}

fn read_trainer_meta(dir: &Path) -> Result<PpoTrainerMeta> {
    let path = dir.join("trainer.json");
    let _: serde_json::Value = read_json(&path)?;
    let meta: PpoTrainerMeta = robocraft_fsutil::read_json_sealed(&path)?;
    check_header(&path, &meta.format, PPO_TRAINER_FORMAT, meta.version)?;
    Ok(meta)
}

/// Checks that `dir` is a complete PPO trainer checkpoint without loading
/// it (both JSON files parse and seal, every listed file has its recorded
/// SHA-256); returns the env step it was saved at.
pub fn verify_ppo_checkpoint(dir: &Path) -> Result<u64> {
    let meta = read_trainer_meta(dir)?;
    let agent = read_ppo_meta(dir)?;
    for (name, want) in &agent.files {
        read_verified(&dir.join(name), want)?;
    }
    Ok(meta.state.env_steps)
}
