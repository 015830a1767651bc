//! `robocraft train`.

/// Arguments of `robocraft train`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`robocraft train` is not available yet")
}
