//! `robocraft export`: a checkpoint's networks as a weights-only checkpoint,
//! the form a pretrained policy ships in (`assets/policy`). Adam's moments
//! are two thirds of a CrossQ checkpoint's bytes and matter only for exact
//! resume; finetuning from the export starts fresh optimisers.

use std::path::PathBuf;

use robocraft_agents::checkpoint::{load_agent, save_agent_weights};

/// Arguments of `robocraft export`.
#[derive(clap::Args)]
pub struct Args {
    /// Checkpoint folder (a trainer's, an average, or an export).
    pub checkpoint: PathBuf,
    /// Folder to write the weights-only checkpoint to.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.out == args.checkpoint {
        anyhow::bail!(
            "--out {} is the checkpoint being exported; write the export elsewhere",
            args.out.display()
        );
    }
    let agent = load_agent(&args.checkpoint, None)?;
    save_agent_weights(&agent, &args.out)?;
    println!(
        "exported {}'s networks ({} updates) into {}",
        args.checkpoint.display(),
        agent.n_updates(),
        args.out.display()
    );
    Ok(())
}
