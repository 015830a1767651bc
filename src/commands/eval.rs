//! `robocraft eval`: a policy checkpoint on a robot over seeded falls —
//! mean return, get-up success rate and per-term reward means.

use std::path::PathBuf;

use robocraft_agents::eval::evaluate_checkpoint;
use robocraft_env::fall_recovery::FallRecoveryConfig;

/// Arguments of `robocraft eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Checkpoint folder (default: the shipped pretrained policy).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Robots, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "sigmaban")]
    pub robot: Vec<String>,
    /// Number of seeded falls.
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// Seed of the set of falls.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episode length (s).
    #[arg(long)]
    pub episode_seconds: Option<f64>,
    /// Parallel envs.
    #[arg(long, default_value_t = 8)]
    pub envs: usize,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let policy = match args.policy {
        Some(p) => p,
        None => robocraft_codesign::learner::shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let mut config = FallRecoveryConfig::default();
    if let Some(s) = args.episode_seconds {
        config.episode_seconds = s;
    }
    for robot in &args.robot {
        let s = evaluate_checkpoint(&policy, robot, args.episodes, args.seed, &config, args.envs)?;
        super::rollout::print_summary(&format!("policy {} on {robot}", policy.display()), &s);
    }
    Ok(())
}
