//! Co-design.
pub mod search;
