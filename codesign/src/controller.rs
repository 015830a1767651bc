//! The control side as the co-design loop sees it: a batched policy that can
//! be finetuned on a pool of morphologies and saved to a checkpoint folder.
//!
//! The agents crate's learner implements it ([`crate::learner`]); the loop
//! itself only needs these four operations, so other agents can drive
//! co-design too.

use std::path::Path;
use std::sync::Arc;

use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_env::{CompiledRobot, Policy};

use crate::finetune::FinetuneConfig;
use crate::paired::PairedGain;

/// Errors of the control side, as text (they come from another crate).
pub type ControllerError = Box<dyn std::error::Error + Send + Sync>;

/// What finetuning reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FinetuneStats {
    /// Environment steps taken.
    pub steps: u64,
    /// Mean return of the episodes finished while finetuning (`None` if
    /// none finished: a finetuning shorter than an episode).
    pub mean_return: Option<f64>,
    /// With `keep_best_every`: the env step of the checkpoint given back
    /// (0: the policy the finetuning started from).
    pub kept_at: Option<u64>,
    /// With `keep_best_every`: each scored checkpoint's env step and its
    /// paired gain over the starting policy on the judge's falls (its
    /// margin one standard error).
    pub checkpoint_gains: Vec<(u64, PairedGain)>,
}

/// A policy the loop can evaluate, finetune and checkpoint.
pub trait Controller: Policy + Send {
    /// Finetunes with `settings` on episodes drawn from `pool` (the priority
    /// buffer's morphologies and, for its share, the initial design),
    /// reproducibly from `seed`, logging its training scalars to `logger`
    /// when given (every `settings.log_every` env steps).
    fn finetune(
        &mut self,
        pool: Vec<Arc<CompiledRobot>>,
        settings: &FinetuneConfig,
        seed: u64,
        logger: Option<Box<dyn ScalarSink>>,
    ) -> Result<FinetuneStats, ControllerError>;

    /// Saves the policy to a checkpoint folder (atomically: a kill leaves
    /// the previous checkpoint intact).
    fn save(&self, dir: &Path) -> Result<(), ControllerError>;
}

/// Loads a controller from a checkpoint folder.
pub trait ControllerLoader {
    /// Loads the checkpoint at `dir`.
    fn load(&self, dir: &Path) -> Result<Box<dyn Controller>, ControllerError>;
}
