//! The settings of PPO, named as in the PPO paper and Stable-Baselines3,
//! with SB3's defaults, and the candle device they run on.

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

/// The hidden-layer activation of the PPO networks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `tanh` (SB3's default for PPO).
    Tanh,
    /// ReLU (the SAC/CrossQ actors'; needed to start from one).
    Relu,
}

pub use crate::algorithm::device::DeviceKind;

/// Every setting of PPO (see the module docs of [`crate::algorithm::ppo`]).
///
/// `n_steps` is per env, as in SB3: a rollout holds `n_steps × num_envs`
/// transitions, split into minibatches of `batch_size` for `n_epochs` passes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Env steps per env and rollout.
    pub n_steps: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Passes over each rollout.
    pub n_epochs: usize,
    /// Discount factor γ.
    pub gamma: f32,
    /// GAE's λ.
    pub gae_lambda: f32,
    /// The surrogate's clip range ε (the ratio is kept in [1 − ε, 1 + ε]).
    pub clip_range: f32,
    /// Clip range of the value prediction around the rollout's (None: no
    /// value clipping, SB3's default).
    pub clip_range_vf: Option<f32>,
    /// Weight of the entropy bonus.
    pub ent_coef: f32,
    /// Weight of the value loss.
    pub vf_coef: f32,
    /// Largest global gradient norm (clipped above it).
    pub max_grad_norm: f32,
    /// Stop a rollout's epochs once a minibatch's approximate KL exceeds
    /// 1.5 × this (None: never, SB3's default).
    pub target_kl: Option<f32>,
    /// Adam's learning rate (actor and value network).
    pub lr: f32,
    /// Normalise the advantages of each minibatch.
    pub normalize_advantage: bool,
    /// Normalise observations by running mean and variance (SB3's VecNormalize).
    pub normalize_observations: bool,
    /// Scale rewards by the running std of the discounted return (VecNormalize's `norm_reward`).
    pub normalize_reward: bool,
    /// Normalised observations are clipped to ± this.
    pub clip_obs: f32,
    /// Hidden widths of the actor.
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the value network.
    pub value_hidden: Vec<usize>,
    /// Hidden activation (`relu` to start from a SAC/CrossQ actor).
    pub activation: Activation,
    /// Initial log σ (the bias of the actor's log σ outputs).
    pub log_std_init: f32,
    /// Rollouts at the start that train only the value network (the actor
    /// frozen): the warm-up of a value network for an `init_from` actor.
    pub value_warmup_rollouts: usize,
    /// Where the networks live.
    pub device: DeviceKind,
    /// Seed of the weights, the action noise, the minibatches and the env resets.
    pub seed: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            clip_range_vf: None,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            lr: 3e-4,
            normalize_advantage: true,
            normalize_observations: true,
            normalize_reward: false,
            clip_obs: 10.0,
            actor_hidden: vec![64, 64],
            value_hidden: vec![64, 64],
            activation: Activation::Tanh,
            log_std_init: 0.0,
            value_warmup_rollouts: 0,
            device: DeviceKind::Cpu,
            seed: 0,
        }
    }
}

impl PpoConfig {
    /// Checks every value, naming the first bad one with its allowed range
    /// (`prefix`: where the settings sit in the config file, e.g. `ppo`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let name = |f: &str| AgentError::setting_name(prefix, f);
        for (field, v, max) in [
            ("n_steps", self.n_steps, 1 << 20),
            ("batch_size", self.batch_size, 1 << 20),
            ("n_epochs", self.n_epochs, 10_000),
        ] {
            if v == 0 || v > max {
                return Err(AgentError::setting(
                    name(field),
                    v,
                    format!("must be in 1..={max}"),
                ));
            }
        }
        for (field, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(AgentError::setting(name(field), v, "must be in [0, 1]"));
            }
        }
        let positive = [
            ("clip_range", Some(self.clip_range)),
            ("clip_range_vf", self.clip_range_vf),
            ("max_grad_norm", Some(self.max_grad_norm)),
            ("target_kl", self.target_kl),
            ("lr", Some(self.lr)),
            ("clip_obs", Some(self.clip_obs)),
        ];
        for (field, v) in positive {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(AgentError::setting(
                    name(field),
                    v,
                    "must be a positive finite number",
                ));
            }
        }
        for (field, v) in [("ent_coef", self.ent_coef), ("vf_coef", self.vf_coef)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(AgentError::setting(
                    name(field),
                    v,
                    "must be a finite number ≥ 0",
                ));
            }
        }
        if !(-20.0..=2.0).contains(&self.log_std_init) {
            return Err(AgentError::setting(
                name("log_std_init"),
                self.log_std_init,
                "must be in [-20, 2] (the clip of log σ)",
            ));
        }
        AgentError::require_layer_widths(&[
            (name("actor_hidden"), &self.actor_hidden),
            (name("value_hidden"), &self.value_hidden),
        ])?;
        Ok(())
    }

    /// Transitions per rollout with `num_envs` envs.
    pub fn rollout_size(&self, num_envs: usize) -> usize {
        self.n_steps * num_envs
    }
}
