//! Co-design (the paper's Algorithm 1): the loop that alternates morphology
//! search and policy finetuning, the searchers, the scores it keeps, and the
//! reports of finished runs.
//!
//! | module | what it is |
//! |---|---|
//! | [`codesign_loop`] | Algorithm 1 as a resumable run folder |
//! | [`config`] | every setting, the `quick`, `medium` and `paper` presets |
//! | [`finetune`] | the per-iteration policy update and its acceptance rule |
//! | [`falls`] | which falls each score is measured on (search, guard, held-out) |
//! | [`search`] | the morphology searchers behind one ask/tell trait |
//! | [`priority_buffer`] | the Top-K of morphologies |
//! | [`controller`], [`learner`] | the policy side the loop drives |
//! | [`decomposition`], [`result`], [`report`] | RQ1-RQ3 figures of finished runs |
pub mod codesign_loop;
pub mod config;
pub mod controller;
pub mod decomposition;
pub mod falls;
pub mod finetune;
pub mod learner;
pub mod priority_buffer;
pub mod report;
pub mod result;
pub mod search;
