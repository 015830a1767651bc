//! `robocraft average`: one checkpoint whose networks are the element-wise
//! mean of several checkpoints' (stochastic weight averaging; see
//! `robocraft_agents::averaging`).

use std::path::PathBuf;

use robocraft_agents::averaging::average_checkpoints;
use robocraft_agents::checkpoint::save_agent;

/// Arguments of `robocraft average`.
#[derive(clap::Args)]
pub struct Args {
    /// Checkpoint folders (at least two, with the same networks); the last
    /// one's optimiser state, α and counters are kept.
    #[arg(required = true, num_args = 2..)]
    pub checkpoints: Vec<PathBuf>,
    /// Folder to write the averaged checkpoint to.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.checkpoints.contains(&args.out) {
        anyhow::bail!(
            "--out {} is one of the checkpoints being averaged; write the average elsewhere",
            args.out.display()
        );
    }
    let agent = average_checkpoints(&args.checkpoints)?;
    save_agent(&agent, &args.out)?;
    println!(
        "averaged {} checkpoints into {}",
        args.checkpoints.len(),
        args.out.display()
    );
    Ok(())
}
