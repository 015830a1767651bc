//! The `robocraft` command line.
fn main() {}
