//! The numeric kernels: no reinforcement learning in here.
//!
//! The fused MLP ([`Mlp`]: forward, backward and their caches) runs its
//! matrix products on gemm (`linalg`), its element-wise loops through one
//! run-time SIMD dispatch (`simd`), and CrossQ's batch renormalisation
//! ([`brn`]) between layers; `squash` is the tanh-squashed Gaussian of the
//! actor's head, and [`Adam`] is the one optimiser of the workspace (the
//! agent's networks, its entropy coefficient and the co-design's RL
//! searcher all step with it). [`profile`] times an update's products and
//! steps for `robocraft bench learner`.

pub(crate) mod adam;
pub mod brn;
pub(crate) mod layout;
pub(crate) mod linalg;
pub(crate) mod mlp;
pub mod profile;
pub(crate) mod simd;
pub(crate) mod squash;

pub use adam::{Adam, AdamConfig};
pub use linalg::resolve_threads;
pub use mlp::{Mlp, MlpCache, MlpSpec, Mode, SplitEvalCache, TensorSlot};
