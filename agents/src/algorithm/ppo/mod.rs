//! PPO (Schulman et al., 2017) on candle: the policy-gradient control agent.
//!
//! - [`PpoConfig`] (`config.rs`): the hyperparameters, named and defaulted
//!   as in SB3 (`n_steps`, `batch_size`, `n_epochs`, `gamma`,
//!   `gae_lambda`, `clip_range`, `ent_coef`, `vf_coef`, `max_grad_norm`,
//!   `target_kl`, `lr`), and the candle device (`cpu`, `cuda`, `metal`);
//! - [`PpoAgent`] (`agent.rs`): the tanh-squashed Gaussian actor (the
//!   SAC/CrossQ actor's output layout), the value network, Adam, and the
//!   update, one short function per loss;
//! - `rollout.rs`: the rollout buffer and GAE(λ);
//! - `normalize.rs`: running observation and reward normalisation;
//! - `nets.rs`: the networks and Adam on candle tensors;
//! - `init.rs`: starting the actor from a SAC/CrossQ checkpoint.
//!
//! The loop that collects rollouts on a vector env and the run folder
//! around it are in `crate::run` (`ppo_trainer.rs`, `ppo_run.rs`).

pub(crate) mod agent;
pub(crate) mod config;
pub(crate) mod init;
pub(crate) mod nets;
pub(crate) mod normalize;
pub(crate) mod rollout;

pub use agent::{PpoAgent, PpoMetrics, PpoPolicy, Sampled};
pub use config::{Activation, DeviceKind, PpoConfig};
pub use nets::{Net, Param};
pub use normalize::{ObsNormalizer, RewardScaler, RunningMeanStd};
pub use rollout::{Rollout, explained_variance};
