//! # robocraft-agents
//!
//! The control side of RoboCraft: SAC and CrossQ (paper Section IV-A and
//! its setup), the replay buffer, the trainer, checkpoints and TensorBoard
//! logging.
//!
//! Where things are:
//! - the update of both algorithms: [`agent`]; its networks: [`mlp`], with
//!   batch renormalisation in [`brn`], the squashed Gaussian in [`squash`],
//!   the optimiser in [`adam`], the matrix products in [`linalg`] and the
//!   vectorised element-wise loops' dispatch in [`simd`];
//! - the same update in candle's tensor ops with autograd, the tests'
//!   reference and a device-generic learner: [`candle_ref`];
//! - settings with the paper's defaults: [`config`];
//! - acting on batches: [`policy`]; evaluating: [`eval`]; choosing a
//!   checkpoint on held-out falls: [`selection`];
//! - distilling any actor into ours (DAgger): [`distill`];
//! - the replay buffer: [`replay`]; the training loop: [`trainer`];
//!   training runs (run folders, resume, finetuning): [`train`], with their
//!   per-episode log in [`episode_log`];
//! - checkpoints and exact resume: [`checkpoint`], with the task settings
//!   a policy was trained under in [`task`]; averaging checkpoints
//!   (SWA): [`averaging`]; TensorBoard: [`tensorboard`];
//! - `robocraft bench learner`: [`bench`].
//!
//! ```no_run
//! use robocraft_agents::train::{TrainConfig, train};
//! let mut config = TrainConfig::quick();
//! config.robots = vec!["sigmaban".into(), "bez1".into()];
//! let summary = train(&config, std::path::Path::new("runs/quick"), true)?;
//! println!("{:?}", summary.eval);
//! # Ok::<(), robocraft_agents::AgentError>(())
//! ```

pub mod adam;
pub mod agent;
pub mod averaging;
pub mod bench;
pub mod brn;
pub mod candle_ref;
pub mod checkpoint;
pub mod config;
pub mod distill;
pub mod episode_log;
pub mod error;
pub mod eval;
pub mod linalg;
pub mod mlp;
pub mod policy;
pub mod replay;
pub mod selection;
pub mod simd;
pub mod squash;
pub mod task;
pub mod tensorboard;
pub mod train;
pub mod trainer;

pub use agent::{Agent, UpdateMetrics};
pub use config::{AgentConfig, Algorithm};
pub use error::{AgentError, Result};
pub use policy::{Policy, PolicyHandle};
pub use replay::{Batch, ReplayBuffer};
pub use trainer::{Progress, Trainer, TrainerConfig};
