//! `robocraft report`.

/// Arguments of `robocraft report`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`robocraft report` is not available yet")
}
