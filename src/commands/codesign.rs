//! `robocraft codesign`.

/// Arguments of `robocraft codesign`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs the command.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`robocraft codesign` is not available yet")
}
