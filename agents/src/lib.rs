//! # robocraft-agents
//!
//! The control side of RoboCraft: SAC and CrossQ (paper Section IV-A and
//! its setup), PPO on candle ([`algorithm::ppo`]), the replay buffer, the
//! trainers, checkpoints and TensorBoard logging.
//!
//! Three layers, each importing only from the ones below it:
//! - [`nn`]: the numeric kernels (fused MLP, batch renormalisation, the
//!   squashed Gaussian, the one Adam, matrix products, SIMD dispatch);
//! - [`algorithm`]: SAC and CrossQ, the replay buffer, the policy handle,
//!   and the candle reference of the update;
//! - [`run`]: the trainer, training runs, evaluation, selection,
//!   averaging, distillation, checkpoints, logging and the benchmark.
//!
//! The most used items are re-exported here.
//!
//! ```no_run
//! use robocraft_agents::{TrainConfig, train};
//! let mut config = TrainConfig::quick();
//! config.robots = vec!["sigmaban".into(), "bez1".into()];
//! let summary = train(&config, std::path::Path::new("runs/quick"), true)?;
//! println!("{:?}", summary.eval);
//! # Ok::<(), robocraft_agents::AgentError>(())
//! ```

pub mod algorithm;
mod error;
pub mod nn;
pub mod run;

pub use algorithm::{
    ALGORITHMS, Agent, AgentConfig, AgentSnapshot, Algorithm, AlgorithmSpec, Backend, Batch,
    DeviceKind, EntCoefLoss, FinetuneSettings, Finetuning, PolicyHandle, ReplayBuffer, TaskRecord,
    Trains, UpdateMetrics, algorithm_names, algorithm_spec,
};
pub use error::{AgentError, Result};
pub use run::{Progress, TrainConfig, Trainer, TrainerConfig, train};
