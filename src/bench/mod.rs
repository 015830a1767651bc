//! The measurements behind `robocraft bench learner` and `bench train`
//! (the command's arguments and `bench env` are `commands/bench.rs`):
//!
//! - [`figures`]: stated targets, the statistics of repeated rounds and the
//!   timing of updates that every benchmark shares;
//! - [`learner`]: gradient updates per second of the learners at the
//!   paper's sizes (fused and candle backends side by side) against the
//!   machine's matrix-multiply rate, a profile of one update, acting cost;
//! - [`train`]: end-to-end training against the learner alone.
//!
//! They work through `robocraft-agents`' public API; the profile of an
//! update uses its [`robocraft_agents::nn::profile`].

pub(crate) mod figures;
pub(crate) mod learner;
pub(crate) mod train;
