//! Co-design.
