//! The settings of an agent (networks, losses, optimisers), with the
//! paper's values as defaults.
//!
//! Paper (Section V, setup): SAC augmented with CrossQ, MLP hidden sizes
//! [512, 512, 256], learning rate 1e-3, γ = 0.99. CrossQ's own settings
//! (Bhatt et al., 2024, as sbx implements them): batch renormalisation in
//! actor and critics, no target networks, Adam β1 = 0.5, policy delay 3.
//! Plain SAC keeps target networks (τ = 0.005), Adam β1 = 0.9 and updates
//! the actor at every step. Settings that differ between the two are
//! `Option`s whose `None` means "the algorithm's default".

use serde::{Deserialize, Serialize};

use crate::algorithm::device::DeviceKind;
use crate::error::{AgentError, Result};
use crate::nn::adam::AdamConfig;
use crate::nn::brn::BrnConfig;

/// Which off-policy algorithm an agent runs. Its names (what configs and
/// the CLI say, and how it reads and writes itself) are in the algorithm
/// registry, `names.rs`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// Soft Actor-Critic (Haarnoja et al., 2018) with target critics.
    Sac,
    /// CrossQ (Bhatt et al., 2024): SAC with batch renormalisation, no target
    /// networks and a joint forward pass of current and next state-actions.
    CrossQ,
}

/// How the entropy coefficient's loss is written. Both descend towards the
/// target entropy; they differ in the size of the step on `log α`, which
/// Adam does not fully normalise away when it changes from step to step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EntCoefLoss {
    /// `α (H − H_target)`: the gradient on `log α` is `α (H − H_target)`,
    /// shrinking with α (the SAC paper's objective by the chain rule; older
    /// sbx releases). Adam's steps on `log α` then fall below its learning
    /// rate as α falls (measured on bez1: α 0.03 at 20k env steps where the
    /// log form's is 0.003).
    #[default]
    Alpha,
    /// `log α (H − H_target)`: the gradient on `log α` is `H − H_target`
    /// (SB3, softlearning, sbx 0.28): `log α` moves at Adam's full rate
    /// while the entropy stays on one side of its target.
    Log,
}

/// Which implementation computes an agent's updates. Both update the same
/// state in the same way (to float rounding), so checkpoints, acting and
/// finetuning do not depend on it; see `docs/candle_backend.md`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The hand-written CPU passes of `nn/` (the fastest on a CPU).
    #[default]
    Fused,
    /// candle's tensor operations with autograd, on `device`
    /// (`agents/src/algorithm/candle/`).
    Candle,
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Backend::Fused => "fused",
            Backend::Candle => "candle",
        })
    }
}

impl std::str::FromStr for Backend {
    type Err = AgentError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "fused" => Ok(Backend::Fused),
            "candle" => Ok(Backend::Candle),
            _ => Err(AgentError::setting(
                "backend",
                s,
                "must be 'fused' or 'candle'",
            )),
        }
    }
}

/// Every setting of an [`crate::algorithm::agent::Agent`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// SAC or CrossQ.
    pub algorithm: Algorithm,
    /// Hidden layer widths of the actor.
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of each of the two critics.
    pub critic_hidden: Vec<usize>,
    /// Learning rate of the actor, the critics and the entropy coefficient.
    pub lr: f32,
    /// Discount factor.
    pub gamma: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Polyak rate of the target critics (SAC only).
    pub tau: f32,
    /// Actor (and entropy coefficient) updates every this many critic
    /// updates; default 3 for CrossQ, 1 for SAC.
    pub policy_delay: Option<u32>,
    /// Adam's β1 for the actor and the critics; default 0.5 for CrossQ, 0.9 for SAC.
    pub adam_beta1: Option<f32>,
    /// Adam's β2.
    pub adam_beta2: f32,
    /// Initial entropy coefficient α.
    pub ent_coef_init: f32,
    /// Learn α towards the target entropy (automatic entropy tuning).
    pub learn_ent_coef: bool,
    /// Target entropy; default −(action dimension).
    pub target_entropy: Option<f32>,
    /// The entropy coefficient's loss: `alpha` (default) or `log` (SB3's
    /// and sbx 0.28's); see [`EntCoefLoss`].
    pub ent_coef_loss: EntCoefLoss,
    /// Batch renormalisation settings (CrossQ).
    pub brn: BrnConfig,
    /// Threads of the update (0: `RAYON_NUM_THREADS`, else every core).
    pub threads: usize,
    /// Seed of the weight initialisation and of the update's noise.
    pub seed: u64,
    /// What computes the updates: `fused` (default, CPU) or `candle`.
    pub backend: Backend,
    /// candle's device for `backend = "candle"`: `cpu` (default), `cuda`
    /// or `metal` (each behind the cargo feature of its name).
    pub device: DeviceKind,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self::crossq()
    }
}

impl AgentConfig {
    /// The paper's CrossQ settings.
    pub fn crossq() -> Self {
        Self {
            algorithm: Algorithm::CrossQ,
            actor_hidden: vec![512, 512, 256],
            critic_hidden: vec![512, 512, 256],
            lr: 1e-3,
            gamma: 0.99,
            batch_size: 256,
            tau: 0.005,
            policy_delay: None,
            adam_beta1: None,
            adam_beta2: 0.999,
            ent_coef_init: 1.0,
            learn_ent_coef: true,
            target_entropy: None,
            ent_coef_loss: EntCoefLoss::Alpha,
            brn: BrnConfig::default(),
            threads: 0,
            seed: 0,
            backend: Backend::Fused,
            device: DeviceKind::Cpu,
        }
    }

    /// The paper's network sizes and rates with plain SAC.
    pub fn sac() -> Self {
        Self {
            algorithm: Algorithm::Sac,
            ..Self::crossq()
        }
    }

    /// Default settings for `algorithm`.
    pub fn for_algorithm(algorithm: Algorithm) -> Self {
        match algorithm {
            Algorithm::Sac => Self::sac(),
            Algorithm::CrossQ => Self::crossq(),
        }
    }

    /// Whether the networks have batch renormalisation (CrossQ).
    pub fn batch_norm(&self) -> bool {
        self.algorithm == Algorithm::CrossQ
    }

    /// The policy delay in force.
    pub fn policy_delay(&self) -> u32 {
        self.policy_delay.unwrap_or(match self.algorithm {
            Algorithm::CrossQ => 3,
            Algorithm::Sac => 1,
        })
    }

    /// Adam's settings for the actor and the critics.
    pub fn adam(&self) -> AdamConfig {
        AdamConfig {
            lr: self.lr,
            beta1: self.adam_beta1.unwrap_or(match self.algorithm {
                Algorithm::CrossQ => 0.5,
                Algorithm::Sac => 0.9,
            }),
            beta2: self.adam_beta2,
            eps: 1e-8,
        }
    }

    /// Adam's settings for the entropy coefficient (sbx: default Adam).
    pub fn alpha_adam(&self) -> AdamConfig {
        AdamConfig {
            lr: self.lr,
            beta1: 0.9,
            beta2: self.adam_beta2,
            eps: 1e-8,
        }
    }

    /// The target entropy for an action space of `act_dim` components.
    pub fn target_entropy(&self, act_dim: usize) -> f32 {
        self.target_entropy.unwrap_or(-(act_dim as f32))
    }

    /// The entropy coefficient's loss and its gradient on `log α`, for
    /// coefficient `alpha`, entropy estimate `entropy` and `act_dim`
    /// action components (see [`EntCoefLoss`]).
    pub fn ent_coef_loss_and_grad(&self, alpha: f32, entropy: f32, act_dim: usize) -> (f32, f32) {
        let gap = entropy - self.target_entropy(act_dim);
        match self.ent_coef_loss {
            EntCoefLoss::Alpha => (alpha * gap, alpha * gap),
            EntCoefLoss::Log => (alpha.ln() * gap, gap),
        }
    }

    /// Checks every value, naming the first bad one (`prefix` is where the
    /// settings sit in the config file, e.g. `agent`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let name = |f: &str| AgentError::setting_name(prefix, f);
        AgentError::require_layer_widths(&[
            (name("actor_hidden"), &self.actor_hidden),
            (name("critic_hidden"), &self.critic_hidden),
        ])?;
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(AgentError::setting(
                name("gamma"),
                self.gamma,
                "must be in [0, 1]",
            ));
        }
        if self.batch_size == 0 {
            return Err(AgentError::setting(
                name("batch_size"),
                0,
                "must be at least 1",
            ));
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return Err(AgentError::setting(
                name("tau"),
                self.tau,
                "must be in [0, 1]",
            ));
        }
        if self.policy_delay == Some(0) {
            return Err(AgentError::setting(
                name("policy_delay"),
                0,
                "must be at least 1",
            ));
        }
        if !(self.ent_coef_init.is_finite() && self.ent_coef_init > 0.0) {
            return Err(AgentError::setting(
                name("ent_coef_init"),
                self.ent_coef_init,
                "must be a positive finite number",
            ));
        }
        if let Some(t) = self.target_entropy
            && !t.is_finite()
        {
            return Err(AgentError::setting(
                name("target_entropy"),
                t,
                "must be a finite number",
            ));
        }
        if self.backend == Backend::Fused && self.device != DeviceKind::Cpu {
            return Err(AgentError::setting(
                name("device"),
                self.device,
                "the fused backend runs on the CPU only: use device = \"cpu\", or backend = \"candle\" for a GPU",
            ));
        }
        self.adam().validate(&name("adam"))?;
        self.brn.validate(&name("brn"))
    }
}

/// Reads a settings file as TOML; an error names the file and the parser's
/// reason (a misspelt field, a bad value).
pub(crate) fn load_toml<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = robocraft_fsutil::read_settings(path).map_err(|e| AgentError::Config {
        path: path.into(),
        message: format!("cannot read the file: {e}"),
    })?;
    toml::from_str(&text).map_err(|e| AgentError::Config {
        path: path.into(),
        message: robocraft_env::error::toml_message(&text, &e),
    })
}

/// A run's settings as the TOML text of its `config.toml`.
pub(crate) fn toml_text<T: Serialize>(settings: &T) -> Result<String> {
    toml::to_string_pretty(settings)
        .map_err(|e| AgentError::Other(format!("writing the config as TOML: {e}")))
}
