//! Checkpoints: safetensors weights plus a JSON description, and the full
//! training state for exact resume.
//!
//! An agent checkpoint is a folder:
//! - `agent.json`: format and version, the [`AgentConfig`], the spaces, the
//!   update counter, `log α`, the BRN clocks, Adam's step counts, the
//!   generators' states, and the SHA-256 of each tensor file;
//! - `weights.safetensors`: every network's parameters and running
//!   statistics, named `<net>.<tensor>` with `<net>` one of `actor`,
//!   `critic0`, `critic1` (and `target0`, `target1` for SAC), e.g.
//!   `critic1.fc0.weight` (`[in, out]`), `actor.bn_in.mean`;
//! - `optimizer.safetensors`: Adam's moments, `<net>.adam_m.<tensor>` and
//!   `<net>.adam_v.<tensor>`.
//!
//! A weights-only checkpoint ([`save_agent_weights`], the shipped
//! pretrained policy) leaves out `optimizer.safetensors` and lists no such
//! file in `agent.json`; loading it starts the optimisers, counters and
//! generators fresh, as [`Restore::Weights`] does.
//!
//! A trainer checkpoint adds `trainer.json` (the loop's settings, counters
//! and generators, the replay buffer's position) and `replay.safetensors`
//! (the filled part of the buffer). Every file is written atomically, and
//! loading checks the hashes, the format, and every tensor's name, type and
//! shape, so a truncated, corrupted or foreign checkpoint gives an error
//! that names the file and what is wrong.

use std::borrow::BorrowMut;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use rand_chacha::ChaCha8Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::algorithm::agent::Agent;
use crate::algorithm::config::{AgentConfig, Backend};
use crate::algorithm::device::DeviceKind;
use crate::algorithm::replay::ReplayBuffer;
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::nn::mlp::{Mlp, TensorSlot};
use crate::run::trainer::{Trainer, TrainerConfig, TrainerState};
use robocraft_env::Env;
use robocraft_env::vector::VectorEnv;

/// The `format` field of `agent.json`.
pub const AGENT_FORMAT: &str = "robocraft-agent";
/// The `format` field of `trainer.json`.
pub const TRAINER_FORMAT: &str = "robocraft-trainer";
/// The version this code writes and reads (of every file but `agent.json`).
pub const VERSION: u32 = 1;
/// The version of `agent.json` this code writes: 2, sealed (see
/// `robocraft_fsutil`). Version 1, written without a seal (the shipped
/// policies), is still read; a version 2 file without its seal is refused.
pub const AGENT_VERSION: u32 = 2;

const WEIGHTS: &str = "weights.safetensors";
const OPTIMIZER: &str = "optimizer.safetensors";
const REPLAY: &str = "replay.safetensors";

/// `agent.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentMeta {
    /// [`AGENT_FORMAT`].
    pub format: String,
    /// [`AGENT_VERSION`] (1 in checkpoints from before the seal).
    pub version: u32,
    /// The agent's settings.
    pub config: AgentConfig,
    /// Observation width.
    pub obs_dim: usize,
    /// Lower action bounds.
    pub action_low: Vec<f32>,
    /// Upper action bounds.
    pub action_high: Vec<f32>,
    /// Gradient updates done.
    pub n_updates: u64,
    /// `log α`.
    pub log_alpha: f32,
    /// BRN clocks: actor, critic0, critic1 (, target0, target1).
    pub bn_steps: Vec<u64>,
    /// Adam step counts: actor, critic0, critic1, α.
    pub adam_steps: [u64; 4],
    /// Adam moments of `log α` (m, v).
    pub alpha_moments: [f32; 2],
    /// The update's noise generator.
    pub noise_rng: ChaCha8Rng,
    /// The acting generator.
    pub act_rng: ChaCha8Rng,
    /// SHA-256 of each tensor file.
    pub files: BTreeMap<String, String>,
    /// The task settings it was trained under (absent in checkpoints from
    /// before the record existed, all trained with the delayed convention).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskRecord>,
}

/// `trainer.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerMeta {
    /// [`TRAINER_FORMAT`].
    pub format: String,
    /// [`VERSION`].
    pub version: u32,
    /// The loop's settings.
    pub config: TrainerConfig,
    /// Counters and generators.
    pub state: TrainerState,
    /// Replay buffer capacity.
    pub buffer_capacity: usize,
    /// Replay buffer write position.
    pub buffer_position: usize,
    /// SHA-256 of each file (the replay buffer's, if saved).
    pub files: BTreeMap<String, String>,
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 4);
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    robocraft_fsutil::write_atomic(path, bytes).map_err(AgentError::from)
}

/// A set of named f32 tensors to serialise.
#[derive(Default)]
pub(crate) struct TensorSet {
    entries: Vec<(String, Vec<usize>, Vec<u8>)>,
}

impl TensorSet {
    pub(crate) fn add(&mut self, name: String, shape: Vec<usize>, data: &[f32]) {
        self.entries.push((name, shape, f32_bytes(data)));
    }

    fn add_slots(&mut self, prefix: &str, slots: &[TensorSlot], buf: &[f32]) {
        for s in slots {
            self.add(
                format!("{prefix}.{}", s.name),
                s.shape.clone(),
                &buf[s.range()],
            );
        }
    }

    /// Serialises and writes the set; returns the file's SHA-256.
    pub(crate) fn write(&self, path: &Path) -> Result<String> {
        let views = self
            .entries
            .iter()
            .map(|(n, shape, data)| {
                TensorView::new(Dtype::F32, shape.clone(), data)
                    .map(|v| (n.clone(), v))
                    .map_err(|e| AgentError::checkpoint(path, format!("tensor '{n}': {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        let bytes = safetensors::serialize(views, None)
            .map_err(|e| AgentError::checkpoint(path, e.to_string()))?;
        let hash = sha256_hex(&bytes);
        write_file(path, &bytes)?;
        Ok(hash)
    }
}

/// A tensor file read and checked against its recorded hash.
pub(crate) struct TensorFile {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// The bytes of `path`, checked against the SHA-256 its checkpoint recorded.
pub(crate) fn read_verified(path: &Path, want: &str) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path)
        .map_err(|e| AgentError::checkpoint(path, format!("cannot read: {e}")))?;
    let got = sha256_hex(&bytes);
    if got != want {
        return Err(AgentError::checkpoint(
            path,
            format!("the file is corrupt: its SHA-256 is {got}, the checkpoint recorded {want}"),
        ));
    }
    Ok(bytes)
}

impl TensorFile {
    pub(crate) fn open(dir: &Path, name: &str, files: &BTreeMap<String, String>) -> Result<Self> {
        let path = dir.join(name);
        let Some(want) = files.get(name) else {
            return Err(AgentError::checkpoint(
                &path,
                "the checkpoint description does not list this file (incomplete checkpoint)",
            ));
        };
        let bytes = read_verified(&path, want)?;
        SafeTensors::deserialize(&bytes).map_err(|e| {
            AgentError::checkpoint(&path, format!("not a valid safetensors file: {e}"))
        })?;
        Ok(Self { path, bytes })
    }

    pub(crate) fn tensors(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).expect("checked in open")
    }

    /// Copies tensor `name` of shape `shape` into `out`.
    pub(crate) fn read_into(
        &self,
        st: &SafeTensors,
        name: &str,
        shape: &[usize],
        out: &mut [f32],
    ) -> Result<()> {
        let t = self.f32_tensor(
            st,
            name,
            ": the checkpoint was made for other networks (sizes or algorithm)",
        )?;
        if t.shape() != shape {
            return Err(AgentError::checkpoint(
                &self.path,
                format!(
                    "tensor '{name}' has shape {:?} in the file, the network needs {shape:?}",
                    t.shape()
                ),
            ));
        }
        for (o, v) in out.iter_mut().zip(f32_values(&t)) {
            *o = v;
        }
        // A network with a NaN or infinite weight (a diverged run) would only
        // fail later, as an env's "action component 0 is NaN" that names no
        // checkpoint; export and average would pass it on.
        if let Some((i, v)) = out.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(AgentError::checkpoint(
                &self.path,
                format!(
                    "tensor '{name}' holds {v} at index {i}: every weight and statistic must be a \
                     finite number (was the run that saved it diverging?)"
                ),
            ));
        }
        Ok(())
    }

    fn read_slots(
        &self,
        st: &SafeTensors,
        prefix: &str,
        slots: &[TensorSlot],
        buf: &mut [f32],
    ) -> Result<()> {
        for s in slots {
            let r = s.range();
            self.read_into(st, &format!("{prefix}.{}", s.name), &s.shape, &mut buf[r])?;
        }
        Ok(())
    }

    fn read_vec(&self, st: &SafeTensors, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let t = self.f32_tensor(st, name, "")?;
        Ok((t.shape().to_vec(), f32_values(&t).collect()))
    }

    /// Tensor `name` of the file, which must be there (else an error whose
    /// message ends in `why_missing`) and hold F32 values.
    fn f32_tensor<'a>(
        &self,
        st: &'a SafeTensors,
        name: &str,
        why_missing: &str,
    ) -> Result<TensorView<'a>> {
        let t = st.tensor(name).map_err(|_| {
            AgentError::checkpoint(
                &self.path,
                format!("tensor '{name}' is missing{why_missing}"),
            )
        })?;
        if t.dtype() != Dtype::F32 {
            return Err(AgentError::checkpoint(
                &self.path,
                format!("tensor '{name}' is {:?}, expected F32", t.dtype()),
            ));
        }
        Ok(t)
    }
}

/// The values of an F32 tensor (little-endian in the file).
fn f32_values<'a>(t: &'a TensorView<'_>) -> impl Iterator<Item = f32> + 'a {
    t.data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        AgentError::checkpoint(
            path,
            if e.kind() == std::io::ErrorKind::NotFound {
                "not found (is this a checkpoint folder?)".to_string()
            } else {
                format!("cannot read: {e}")
            },
        )
    })?;
    serde_json::from_str(&text).map_err(|e| AgentError::checkpoint(path, format!("malformed: {e}")))
}

/// Every network of an agent with its checkpoint name, in a fixed order:
/// the actor, the critics, then (SAC) the target critics.
pub(crate) fn nets(agent: &Agent) -> Vec<(String, &Mlp)> {
    let mut v = vec![("actor".to_string(), agent.actor())];
    for (k, c) in agent.critics().iter().enumerate() {
        v.push((format!("critic{k}"), c));
    }
    if let Some(t) = agent.targets() {
        for (k, c) in t.iter().enumerate() {
            v.push((format!("target{k}"), c));
        }
    }
    v
}

/// Writes an agent checkpoint into `dir` (created if needed).
pub fn save_agent(agent: &Agent, dir: &Path) -> Result<()> {
    write_agent(agent, dir, true)
}

/// Writes a weights-only agent checkpoint into `dir`: `agent.json` and
/// `weights.safetensors`, without Adam's moments (two thirds of a CrossQ
/// checkpoint's bytes). This is what ships as a pretrained policy: it
/// loads as any checkpoint does, and [`load_agent`] restores it as
/// [`Restore::Weights`] would, with fresh optimisers, counters and
/// generators.
pub fn save_agent_weights(agent: &Agent, dir: &Path) -> Result<()> {
    write_agent(agent, dir, false)
}

fn write_agent(agent: &Agent, dir: &Path, with_optimizer: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| AgentError::io(dir, e))?;
    let state = agent.state();
    let mut weights = TensorSet::default();
    let mut optim = TensorSet::default();
    for (name, net) in nets(agent) {
        weights.add_slots(&name, net.param_slots(), net.params());
        weights.add_slots(&name, net.stat_slots(), net.stats());
    }
    let opts = [
        ("actor", &state.actor_opt, agent.actor()),
        ("critic0", &state.critic_opts[0], &agent.critics()[0]),
        ("critic1", &state.critic_opts[1], &agent.critics()[1]),
    ];
    for (name, opt, net) in opts {
        optim.add_slots(&format!("{name}.adam_m"), net.param_slots(), &opt.m);
        optim.add_slots(&format!("{name}.adam_v"), net.param_slots(), &opt.v);
    }
    let mut files = BTreeMap::new();
    files.insert(WEIGHTS.to_string(), weights.write(&dir.join(WEIGHTS))?);
    if with_optimizer {
        files.insert(OPTIMIZER.to_string(), optim.write(&dir.join(OPTIMIZER))?);
    } else {
        // A stale file from an earlier full save would look like part of this one.
        match std::fs::remove_file(dir.join(OPTIMIZER)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(AgentError::io(dir.join(OPTIMIZER), e));
            }
            _ => {}
        }
    }
    let mut bn_steps: Vec<u64> = vec![agent.actor().bn_steps()];
    bn_steps.extend(agent.critics().iter().map(|c| c.bn_steps()));
    if let Some(t) = agent.targets() {
        bn_steps.extend(t.iter().map(|c| c.bn_steps()));
    }
    let meta = AgentMeta {
        format: AGENT_FORMAT.into(),
        version: AGENT_VERSION,
        config: agent.config().clone(),
        obs_dim: agent.obs_dim(),
        action_low: agent.action_low().to_vec(),
        action_high: agent.action_high().to_vec(),
        n_updates: state.n_updates,
        log_alpha: state.log_alpha,
        bn_steps,
        adam_steps: [
            state.actor_opt.t,
            state.critic_opts[0].t,
            state.critic_opts[1].t,
            state.alpha_opt.t,
        ],
        alpha_moments: [state.alpha_opt.m[0], state.alpha_opt.v[0]],
        noise_rng: state.noise_rng.clone(),
        act_rng: agent.act_rng(),
        files,
        task: agent.task().cloned(),
    };
    // Sealed: a checkpoint's description (and the hashes of its tensor files
    // in it) is read only as this program wrote it.
    robocraft_fsutil::write_json_sealed(dir.join("agent.json"), &meta)?;
    Ok(())
}

/// Checks the `format` and `version` fields of a checkpoint's JSON file.
pub(crate) fn check_header(path: &Path, format: &str, expected: &str, version: u32) -> Result<()> {
    check_header_of(path, format, expected, version, &[VERSION])
}

/// [`check_header`] for a file of which this build reads the versions `reads`.
pub(crate) fn check_header_of(
    path: &Path,
    format: &str,
    expected: &str,
    version: u32,
    reads: &[u32],
) -> Result<()> {
    if format != expected {
        return Err(AgentError::checkpoint(
            path,
            format!("format '{format}' is not '{expected}'"),
        ));
    }
    if !reads.contains(&version) {
        let reads: Vec<String> = reads.iter().map(u32::to_string).collect();
        return Err(AgentError::checkpoint(
            path,
            format!(
                "version {version} cannot be read by this build (it reads version {})",
                reads.join(" or ")
            ),
        ));
    }
    Ok(())
}

/// Reads and checks `agent.json`.
pub fn read_agent_meta(dir: &Path) -> Result<AgentMeta> {
    let path = dir.join("agent.json");
    // Read for its errors (not found, malformed) first, then for its seal.
    let _: serde_json::Value = read_json(&path)?;
    let meta: AgentMeta =
        robocraft_fsutil::read_json_sealed_since(&path, "version", AGENT_VERSION.into())?;
    check_header_of(
        &path,
        &meta.format,
        AGENT_FORMAT,
        meta.version,
        &[1, AGENT_VERSION],
    )?;
    meta.config
        .validate("config")
        .map_err(|e| AgentError::checkpoint(&path, e.to_string()))?;
    Ok(meta)
}

/// What to restore from a checkpoint into an agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Restore {
    /// Everything: exact resume.
    All,
    /// Networks and running statistics only (finetuning starts with fresh
    /// optimisers, α from the checkpoint, counters at zero).
    Weights,
}

/// Loads the agent saved in `dir` (its own settings; `threads` overrides
/// the thread count, which does not change the results).
pub fn load_agent(dir: &Path, threads: Option<usize>) -> Result<Agent> {
    restored_agent(dir, threads, Restore::All)
}

/// An agent with the settings of the checkpoint in `dir` (its thread count
/// replaced by `threads`), restored to `what`.
fn restored_agent(dir: &Path, threads: Option<usize>, what: Restore) -> Result<Agent> {
    let meta = read_agent_meta(dir)?;
    let mut config = meta.config.clone();
    if let Some(t) = threads {
        config.threads = t;
    }
    if what == Restore::Weights {
        // A weights-only load acts or is read, never trained: on the fused
        // CPU path, so that a policy trained on a GPU loads where there is none.
        config.backend = Backend::Fused;
        config.device = DeviceKind::Cpu;
    }
    let mut agent = Agent::new(
        config,
        meta.obs_dim,
        meta.action_low.clone(),
        meta.action_high.clone(),
    )
    .map_err(|e| AgentError::checkpoint(dir.join("agent.json"), e.to_string()))?;
    restore(&mut agent, dir, &meta, what)?;
    Ok(agent)
}

/// Loads the networks of the checkpoint in `dir` into `agent`, which must
/// have the same networks (algorithm, sizes, spaces); with
/// [`Restore::All`] also its optimisers, α, counters and generators.
pub fn load_into(agent: &mut Agent, dir: &Path, what: Restore) -> Result<()> {
    let meta = read_agent_meta(dir)?;
    let path = dir.join("agent.json");
    let (c, m) = (agent.config(), &meta.config);
    let mismatch = |what: &str, ours: String, theirs: String| {
        Err(AgentError::checkpoint(
            &path,
            format!("{what} differs: the checkpoint has {theirs}, this agent {ours}"),
        ))
    };
    if c.algorithm != m.algorithm {
        return mismatch(
            "the algorithm",
            c.algorithm.to_string(),
            m.algorithm.to_string(),
        );
    }
    if c.actor_hidden != m.actor_hidden {
        return mismatch(
            "actor_hidden",
            format!("{:?}", c.actor_hidden),
            format!("{:?}", m.actor_hidden),
        );
    }
    if c.critic_hidden != m.critic_hidden {
        return mismatch(
            "critic_hidden",
            format!("{:?}", c.critic_hidden),
            format!("{:?}", m.critic_hidden),
        );
    }
    if agent.obs_dim() != meta.obs_dim || agent.act_dim() != meta.action_low.len() {
        return mismatch(
            "the observation/action width",
            format!("{}/{}", agent.obs_dim(), agent.act_dim()),
            format!("{}/{}", meta.obs_dim, meta.action_low.len()),
        );
    }
    restore(agent, dir, &meta, what)
}

fn restore(agent: &mut Agent, dir: &Path, meta: &AgentMeta, what: Restore) -> Result<()> {
    let json = dir.join("agent.json");
    let weights = TensorFile::open(dir, WEIGHTS, &meta.files)?;
    let wt = weights.tensors();
    let expected_nets = 3 + if agent.targets().is_some() { 2 } else { 0 };
    if meta.bn_steps.len() != expected_nets {
        return Err(AgentError::checkpoint(
            &json,
            format!(
                "bn_steps lists {} networks, the agent has {expected_nets}",
                meta.bn_steps.len()
            ),
        ));
    }
    if meta.task.is_some() {
        agent.set_task(meta.task.clone());
    }
    let s = agent.state_mut();
    for ((name, net), &steps) in s.networks_mut().into_iter().zip(&meta.bn_steps) {
        let (pslots, sslots) = (net.param_slots().to_vec(), net.stat_slots().to_vec());
        weights.read_slots(&wt, &name, &pslots, net.params_mut())?;
        weights.read_slots(&wt, &name, &sslots, net.stats_mut())?;
        net.set_bn_steps(steps);
    }
    s.log_alpha = meta.log_alpha;
    // A weights-only checkpoint (no optimiser file listed; a listed but
    // missing one is an error below) has nothing more to restore.
    if what == Restore::Weights || !meta.files.contains_key(OPTIMIZER) {
        return Ok(());
    }
    let optim = TensorFile::open(dir, OPTIMIZER, &meta.files)?;
    let ot = optim.tensors();
    let slots = agent_slots(&s.actor);
    optim.read_slots(&ot, "actor.adam_m", &slots, &mut s.actor_opt.m)?;
    optim.read_slots(&ot, "actor.adam_v", &slots, &mut s.actor_opt.v)?;
    for k in 0..2 {
        let slots = agent_slots(&s.critics[k]);
        let opt = &mut s.critic_opts[k];
        optim.read_slots(&ot, &format!("critic{k}.adam_m"), &slots, &mut opt.m)?;
        optim.read_slots(&ot, &format!("critic{k}.adam_v"), &slots, &mut opt.v)?;
    }
    s.actor_opt.t = meta.adam_steps[0];
    s.critic_opts[0].t = meta.adam_steps[1];
    s.critic_opts[1].t = meta.adam_steps[2];
    s.alpha_opt.t = meta.adam_steps[3];
    s.alpha_opt.m[0] = meta.alpha_moments[0];
    s.alpha_opt.v[0] = meta.alpha_moments[1];
    s.n_updates = meta.n_updates;
    s.noise_rng = meta.noise_rng.clone();
    agent.set_act_rng(meta.act_rng.clone());
    Ok(())
}

fn agent_slots(net: &Mlp) -> Vec<TensorSlot> {
    net.param_slots().to_vec()
}

/// Loads the networks of `dir` into an agent with the checkpoint's settings
/// (optimisers fresh), on the fused CPU backend whatever backend and
/// device trained it.
pub fn load_agent_weights(dir: &Path) -> Result<Agent> {
    restored_agent(dir, Some(1), Restore::Weights)
}

fn save_buffer(buffer: &ReplayBuffer, path: &Path) -> Result<String> {
    let mut set = TensorSet::default();
    for (name, data, width) in buffer.arrays() {
        let rows = data.len() / width.max(1);
        let shape = if width == 1 {
            vec![rows]
        } else {
            vec![rows, width]
        };
        set.add(name.to_string(), shape, data);
    }
    set.write(path)
}

impl<E: Env + 'static, A: BorrowMut<Agent>> Trainer<E, A> {
    /// Saves the whole training state into `dir`: the agent, the loop's
    /// counters and generators, and (with `with_buffer`) the replay buffer,
    /// which [`Trainer::resume`] needs. This is an episode boundary: the
    /// running episodes end and the envs restart (see `trainer.rs`).
    pub fn save(&mut self, dir: &Path, with_buffer: bool) -> Result<()> {
        self.restart_episodes()?;
        save_agent(self.agent(), dir)?;
        let mut files = BTreeMap::new();
        if with_buffer {
            files.insert(
                REPLAY.to_string(),
                save_buffer(self.buffer(), &dir.join(REPLAY))?,
            );
        }
        let meta = TrainerMeta {
            format: TRAINER_FORMAT.into(),
            version: VERSION,
            config: self.config().clone(),
            state: self.state().clone(),
            buffer_capacity: self.buffer().capacity(),
            buffer_position: self.buffer().position(),
            files,
        };
        // Sealed: a resumed run continues from counters this program wrote.
        robocraft_fsutil::write_json_sealed(dir.join("trainer.json"), &meta)?;
        Ok(())
    }
}

impl<E: Env + 'static> Trainer<E> {
    /// Resumes the training state saved by [`Trainer::save`] in `dir` on
    /// `envs` (built as for the original run). `threads` overrides the
    /// agent's thread count (results do not depend on it).
    pub fn resume(dir: &Path, envs: VectorEnv<E>, threads: Option<usize>) -> Result<Self> {
        let meta = read_trainer_meta(dir)?;
        let agent = load_agent(dir, threads)?;
        let buffer = replay_of(
            dir,
            (meta.buffer_capacity, meta.buffer_position),
            &meta.files,
            agent.obs_dim(),
            agent.act_dim(),
        )?;
        Trainer::from_parts(agent, envs, buffer, meta.config, meta.state)
    }

    /// Resumes the training state in `dir` whose replay buffer is lost or
    /// damaged: the agent (networks, optimisers, α), the counters and the
    /// generators as saved, and an empty buffer of the saved capacity that
    /// the policy refills for `refill_steps` env steps before updates
    /// resume. Not an exact resume: the updates after it sample a
    /// different, smaller buffer (docs/agents.md measures what it costs).
    pub fn resume_refilling(
        dir: &Path,
        envs: VectorEnv<E>,
        threads: Option<usize>,
        refill_steps: u64,
    ) -> Result<Self> {
        let meta = read_trainer_meta(dir)?;
        let agent = load_agent(dir, threads)?;
        let (o, a) = (agent.obs_dim(), agent.act_dim());
        crate::run::limits::check_buffer_memory("buffer_size", meta.buffer_capacity as u64, o, a)?;
        let buffer = ReplayBuffer::new(meta.buffer_capacity, o, a)?;
        let mut state = meta.state;
        state.refill_until = state.env_steps + refill_steps;
        state.update_budget = 0.0;
        Trainer::from_parts(agent, envs, buffer, meta.config, state)
    }
}

/// [`verify_trainer_checkpoint`] but for the replay buffer, which may be
/// missing or damaged: the checkpoint a run resumes from with a refilled
/// buffer ([`Trainer::resume_refilling`]).
pub fn verify_trainer_checkpoint_but_buffer(dir: &Path) -> Result<u64> {
    verify_checkpoint_files(dir, false)
}

/// Checks that `dir` is a complete trainer checkpoint a run can resume
/// from, without loading it: `trainer.json` and `agent.json` parse with the
/// right format, `trainer.json` lists a replay buffer, and every file either
/// lists is present with the SHA-256 it recorded. Returns the env step the
/// checkpoint was saved at; the error names the first file that fails.
pub fn verify_trainer_checkpoint(dir: &Path) -> Result<u64> {
    verify_checkpoint_files(dir, true)
}

/// Both verifications: every file `trainer.json` and `agent.json` list,
/// the replay buffer too where `with_buffer`; the checkpoint's env step.
fn verify_checkpoint_files(dir: &Path, with_buffer: bool) -> Result<u64> {
    let meta = read_trainer_meta(dir)?;
    let agent = read_agent_meta(dir)?;
    for (name, want) in meta.files.iter().chain(&agent.files) {
        if with_buffer || name != REPLAY {
            read_verified(&dir.join(name), want)?;
        }
    }
    Ok(meta.state.env_steps)
}

/// Reads and checks `trainer.json`.
fn read_trainer_meta(dir: &Path) -> Result<TrainerMeta> {
    let path = dir.join("trainer.json");
    // Read for its errors (not found, malformed) first, then for its seal.
    let _: serde_json::Value = read_json(&path)?;
    let meta: TrainerMeta = robocraft_fsutil::read_json_sealed(&path)?;
    check_header(&path, &meta.format, TRAINER_FORMAT, meta.version)?;
    if !meta.files.contains_key(REPLAY) {
        return Err(AgentError::checkpoint(
            &path,
            "this checkpoint has no replay buffer, so training cannot resume from it exactly \
             (it can still be used to finetune or evaluate)",
        ));
    }
    Ok(meta)
}

/// The buffer of capacity `capacity`, written up to `position`, in `dir`'s
/// replay file (checked against `files`' hash).
fn replay_of(
    dir: &Path,
    (capacity, position): (usize, usize),
    files: &BTreeMap<String, String>,
    obs_dim: usize,
    act_dim: usize,
) -> Result<ReplayBuffer> {
    let file = TensorFile::open(dir, REPLAY, files)?;
    let st = file.tensors();
    let mut arrays: [Vec<f32>; 5] = Default::default();
    let names = ["obs", "next_obs", "actions", "rewards", "terminated"];
    for (slot, name) in arrays.iter_mut().zip(names) {
        *slot = file.read_vec(&st, name)?.1;
    }
    ReplayBuffer::from_arrays(capacity, obs_dim, act_dim, position, arrays)
        .map_err(|e| AgentError::checkpoint(&file.path, e.to_string()))
}

/// The replay buffer of the trainer checkpoint in `dir` (a run's newest
/// checkpoint holds one), for an agent with these spaces.
pub fn load_replay(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<ReplayBuffer> {
    let meta = read_trainer_meta(dir)?;
    replay_of(
        dir,
        (meta.buffer_capacity, meta.buffer_position),
        &meta.files,
        obs_dim,
        act_dim,
    )
}

/// `dataset.json`: a replay buffer saved on its own (a distillation's
/// labelled states), beside `replay.safetensors`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DatasetMeta {
    format: String,
    version: u32,
    buffer_capacity: usize,
    buffer_position: usize,
    files: BTreeMap<String, String>,
}

const DATASET_FORMAT: &str = "robocraft-dataset";

/// Writes `buffer` into `dir` as `replay.safetensors` and `dataset.json`.
pub fn save_dataset(buffer: &ReplayBuffer, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| AgentError::io(dir, e))?;
    let mut files = BTreeMap::new();
    files.insert(REPLAY.to_string(), save_buffer(buffer, &dir.join(REPLAY))?);
    let meta = DatasetMeta {
        format: DATASET_FORMAT.into(),
        version: VERSION,
        buffer_capacity: buffer.capacity(),
        buffer_position: buffer.position(),
        files,
    };
    let json = serde_json::to_string_pretty(&meta).map_err(|e| AgentError::Other(e.to_string()))?;
    write_file(&dir.join("dataset.json"), json.as_bytes())
}

/// Reads back what [`save_dataset`] wrote, checking its hash and shapes.
pub fn load_dataset(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<ReplayBuffer> {
    let path = dir.join("dataset.json");
    let meta: DatasetMeta = read_json(&path)?;
    check_header(&path, &meta.format, DATASET_FORMAT, meta.version)?;
    replay_of(
        dir,
        (meta.buffer_capacity, meta.buffer_position),
        &meta.files,
        obs_dim,
        act_dim,
    )
}

/// The file name of a saved replay buffer.
pub const REPLAY_FILE: &str = REPLAY;

/// Tensor names and shapes of a checkpoint's weights file (for inspection).
pub fn list_tensors(dir: &Path) -> Result<HashMap<String, Vec<usize>>> {
    let meta = read_agent_meta(dir)?;
    let f = TensorFile::open(dir, WEIGHTS, &meta.files)?;
    Ok(f.tensors()
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.shape().to_vec()))
        .collect())
}
