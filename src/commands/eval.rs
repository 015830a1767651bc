//! `robocraft eval`.

/// Arguments of `robocraft eval`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`robocraft eval` is not available yet")
}
