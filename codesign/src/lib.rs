//! Co-design (the paper's Algorithm 1): the loop that alternates morphology
//! search and policy finetuning, the searchers, the scores it keeps, and the
//! reports of finished runs.
//!
//! | file | what it is | its face |
//! |---|---|---|
//! | `codesign_loop.rs` | Algorithm 1 as a resumable run folder | [`CodesignRun`], [`RunPaths`] |
//! | `config.rs` | every setting of a run, its checks and its config file; lays a preset over the paper's values | [`CodesignConfig`] |
//! | `config_error.rs` | the error of a setting or a config file | [`ConfigError`] |
//! | `preset.rs` | the presets by name (`quick`, `medium`, `paper`): each one's differences from the paper's values, as data | [`Preset`], [`PRESETS`] |
//! | `finetune.rs` | the per-iteration policy update and its acceptance rule | [`FinetuneConfig`], [`Accept`] |
//! | `falls.rs` | which falls each score is measured on (search, guard, held-out) | [`FallSet`] |
//! | `paired.rs` | paired tests on the same falls: the guard's and the selection's rule | (internal) |
//! | [`search`] | the morphology searchers behind one ask/tell trait | [`search::Searcher`] |
//! | `priority_buffer.rs` | the Top-K of morphologies | [`PriorityBuffer`] |
//! | `controller.rs`, `learner.rs` | the policy side the loop drives | [`Controller`], [`AgentController`] |
//! | `ars.rs` | augmented random search on the actor's mean head: the `algorithm = "ars"` finetuning | [`ArsConfig`] |
//! | `decomposition.rs`, `result.rs`, [`report`] | RQ1-RQ3 figures of finished runs | [`Decomposition`], [`RunResult`] |
mod ars;
mod codesign_loop;
mod config;
mod config_error;
mod controller;
mod decomposition;
mod falls;
mod finetune;
mod learner;
mod paired;
mod preset;
mod priority_buffer;
pub mod report;
mod result;
pub mod search;

pub use codesign_loop::{CodesignRun, Event, Result, RunError, RunPaths};
pub use config::{CodesignConfig, parse_run_config};
pub use config_error::ConfigError;
pub use controller::{Controller, ControllerError, ControllerLoader, FinetuneStats};
pub use decomposition::{Decomposition, FourEvaluations, rq3_ratio};
pub use falls::FallSet;
pub use finetune::{
    ACTOR_LR_RAMP_PIECES, Accept, ArsConfig, ArsPlan, FinetuneAlgorithm, FinetuneConfig,
    FinetuneLog, FinetuneRecord,
};
pub use learner::{AgentController, AgentLoader, shipped_policy};
pub use paired::PairedGain;
pub use preset::{PRESETS, Preset, PresetSpec};
pub use priority_buffer::{PriorityBuffer, Scored};
pub use result::{HeldOutReturns, IterationSummary, ParameterValue, RunFalls, RunResult};
