//! # robocraft-onnx
//!
//! Policies in and out as ONNX, the format policies travel in: the
//! reference project publishes its CrossQ actor as one, and a robot's
//! on-board runtime reads one.
//!
//! - `import.rs`: an MLP actor from ONNX (what sbx/jax2tf, PyTorch or
//!   tf2onnx exports of such actors contain: `MatMul`/`Gemm` + `Add`,
//!   `Relu` or `Max(x, 0)`, `Tanh`, batch normalisation or renormalisation
//!   at inference, either as `BatchNormalization` or folded into
//!   `Sub`/`Mul`/`Add` with constants) into our agent's architecture, saved
//!   as a checkpoint that `eval`, `codesign --policy` and `distill` use;
//! - `export.rs`: our actor as ONNX (opset 17): `observations` (N × 27) in,
//!   `actions` (N × 5, the deterministic `tanh(μ)` in [−1, 1]; the env's
//!   action is that times the action scale, 2π here) out, the same
//!   convention as the reference project's published file; `export_ppo.rs`
//!   the same for a PPO actor, with its observation normaliser in front;
//!   `export_checkpoint.rs` writes either from a checkpoint folder.
//!
//! Both read and write ONNX's protobuf through tract-onnx's generated types;
//! tract also runs the models in the tests, as the reference inference.

mod export;
mod export_checkpoint;
mod export_ppo;
mod import;

pub use export::export_actor;
pub use export_checkpoint::export_checkpoint;
pub use export_ppo::export_ppo_actor;
pub use import::{ImportOptions, ImportedActor, import_policy, load_onnx_agent, read_actor};

use std::path::PathBuf;

/// Everything that can go wrong reading or writing an ONNX policy.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    /// A file that cannot be read or written (the OS error in the
    /// message, not a `source`: `{:#}` shows it once).
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        error: std::io::Error,
    },
    /// Bytes that are not an ONNX model.
    #[error("{path}: not an ONNX model: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The protobuf decoder's message.
        message: String,
    },
    /// A graph this importer cannot turn into an MLP actor.
    #[error("ONNX node '{node}' ({op}): {message}")]
    Node {
        /// The node's name (or its first output's, when unnamed).
        node: String,
        /// Its operator.
        op: String,
        /// What is wrong, and what is supported.
        message: String,
    },
    /// A graph-level problem (inputs, outputs, widths, layer order).
    #[error("ONNX graph: {0}")]
    Graph(String),
    /// Building, loading or saving the agent failed.
    #[error(transparent)]
    Agent(#[from] robocraft_agents::AgentError),
}

/// The result type of this crate.
pub type Result<T> = std::result::Result<T, OnnxError>;
