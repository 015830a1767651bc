//! Co-design.
pub mod codesign_loop;
pub mod config;
pub mod controller;
pub mod decomposition;
pub mod learner;
pub mod priority_buffer;
pub mod report;
pub mod result;
pub mod search;
