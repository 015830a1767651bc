//! `robocraft train`: train a policy (CrossQ or SAC here; `main` hands
//! `--algorithm ppo` to `train_ppo.rs`, which shares these flags) on one or several
//! robots into a resumable run folder (config, TensorBoard events,
//! checkpoints, final evaluation).

use std::path::PathBuf;

use robocraft_agents::Algorithm;
use robocraft_agents::{TrainConfig, train};

/// Arguments of `robocraft train`.
#[derive(clap::Args)]
pub struct Args {
    /// Robots, comma separated (each episode runs on one); default: the seven bundled ones.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<String>,
    /// Algorithm: crossq, sac or ppo (default: crossq, or ppo for a config with a `[ppo]` section).
    #[arg(long)]
    pub algorithm: Option<String>,
    /// Env steps in total (all envs together).
    #[arg(long)]
    pub steps: Option<u64>,
    /// TOML file with any TrainConfig values (agent, trainer, env sections).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Start from the `quick` settings (a few minutes) instead of the paper's.
    #[arg(long)]
    pub quick: bool,
    /// Finetune: start from this checkpoint's networks.
    #[arg(long)]
    pub init_from: Option<PathBuf>,
    /// Next curriculum stage: start a new run from this checkpoint's whole
    /// training state (networks, optimisers, replay buffer, counters).
    #[arg(long)]
    pub continue_from: Option<PathBuf>,
    /// Seed of the run.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Log losses, mean Q and its allowed range to TensorBoard every this
    /// many env steps (default 200).
    #[arg(long, value_name = "STEPS")]
    pub log_every: Option<u64>,
    /// Run folder; a folder that holds a run is resumed.
    #[arg(long)]
    pub out: PathBuf,
    /// The env's observation convention (default: the `init_from` or
    /// `continue_from` checkpoint's, else reference).
    #[command(flatten)]
    pub observation: super::observation::ObservationArgs,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(p) => TrainConfig::load(p)?,
        None if args.quick => TrainConfig::quick(),
        None => TrainConfig::paper(),
    };
    if !args.robots.is_empty() {
        config.robots = args.robots.clone();
    }
    if let Some(a) = &args.algorithm {
        let algorithm = match a.as_str() {
            "crossq" => Algorithm::CrossQ,
            "sac" => Algorithm::Sac,
            other => anyhow::bail!("unknown algorithm '{other}': use 'crossq', 'sac' or 'ppo'"),
        };
        let keep = config.agent.clone();
        config.agent = robocraft_agents::AgentConfig { algorithm, ..keep };
    }
    if let Some(s) = args.steps {
        config.total_steps = s;
    }
    if let Some(seed) = args.seed {
        config.agent.seed = seed;
        config.trainer.seed = seed;
    }
    if let Some(n) = args.log_every {
        config.trainer.log_every = n;
    }
    if args.init_from.is_some() {
        config.init_from = args.init_from.clone();
    }
    if args.continue_from.is_some() {
        config.continue_from = args.continue_from.clone();
    }
    args.observation
        .apply_to_run(&mut config.env, &mut config.allow_observation_mismatch);
    let summary = train(&config, &args.out, true)?;
    crate::machine::record_session_or_warn(&summary.run_dir, "train", config.agent.threads);
    println!(
        "trained {} env steps ({} updates, {:.0} steps/s this session) into {}",
        summary.env_steps,
        summary.updates,
        summary.steps_per_second,
        summary.run_dir.display()
    );
    println!("final checkpoint: {}", summary.final_checkpoint.display());
    for r in &summary.eval {
        super::rollout::print_summary(&format!("evaluation on {}", r.robot), &r.summary);
    }
    Ok(())
}
