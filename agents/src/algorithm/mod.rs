//! SAC and CrossQ (paper Section IV-A and its setup).
//!
//! [`Agent`] holds the actor, the twin critics and the entropy coefficient
//! and hands each update to its backend, with its settings (the
//! paper's defaults) in [`AgentConfig`]; [`ReplayBuffer`] stores the
//! transitions; [`PolicyHandle`] is a snapshot of the actor that acts on
//! batches in evaluation threads while the agent keeps training; a
//! [`TaskRecord`] says which task a policy was trained on; a finetuning's
//! settings are one value, [`FinetuneSettings`], applied by
//! [`Agent::finetuning`] and put back when its [`Finetuning`] is dropped;
//! the algorithms by name are in `names.rs` ([`ALGORITHMS`]). The update runs
//! on one of two backends ([`Backend`]), each one function per loss and
//! named alike: the fused CPU passes of `nn/` (`fused/`, the update top to
//! bottom with its equations), or candle's tensor ops with autograd on a
//! [`DeviceKind`] (`candle/`). [`ppo`] is PPO on candle, the policy-gradient agent.

pub(crate) mod agent;
pub(crate) mod candle;
pub(crate) mod config;
pub(crate) mod device;
pub(crate) mod fused;
pub(crate) mod names;
pub(crate) mod policy;
pub mod ppo;
pub(crate) mod replay;
pub(crate) mod state;
pub(crate) mod task;

pub use agent::{Agent, AgentSnapshot, FinetuneSettings, Finetuning};
pub use config::{AgentConfig, Algorithm, Backend, EntCoefLoss};
pub use device::{DeviceKind, default_candle_threads};
pub use names::{ALGORITHMS, AlgorithmSpec, Trains, algorithm_names, algorithm_spec};
pub use policy::PolicyHandle;
pub use replay::{Batch, ReplayBuffer};
pub use state::{CriticTargets, UpdateMetrics};
pub use task::TaskRecord;
