//! `robocraft average`: one checkpoint whose networks are the element-wise
//! mean of several checkpoints' (stochastic weight averaging; see
//! `robocraft_agents::run`).

use std::path::PathBuf;

use robocraft_agents::run::{average_checkpoints, refresh_actor_statistics};
use robocraft_agents::run::{load_replay, save_agent};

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
    /// Re-estimate the actor's batch-renormalisation statistics on the
    /// replay buffer of this trainer checkpoint (a run's newest one).
    #[arg(long)]
    pub refresh_stats_from: Option<PathBuf>,
    /// Minibatches for `--refresh-stats-from` (the statistics move 1 % per
    /// batch, so 1000 leave nothing of the averaged ones).
    #[arg(long, default_value_t = 1000)]
    pub refresh_batches: usize,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.checkpoints.contains(&args.out) {
        anyhow::bail!(
            "--out {} is one of the checkpoints being averaged; write the average elsewhere",
            args.out.display()
        );
    }
    let mut agent = average_checkpoints(&args.checkpoints)?;
    if let Some(dir) = &args.refresh_stats_from {
        let buffer = load_replay(dir, agent.obs_dim(), agent.act_dim())?;
        refresh_actor_statistics(&mut agent, &buffer, args.refresh_batches, 0)?;
        println!(
            "actor statistics re-estimated on {} minibatches of {}'s replay buffer ({} transitions)",
            args.refresh_batches,
            dir.display(),
            buffer.len()
        );
    }
    save_agent(&agent, &args.out)?;
    println!(
        "averaged {} checkpoints into {}",
        args.checkpoints.len(),
        args.out.display()
    );
    Ok(())
}
