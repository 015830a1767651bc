//! `robocraft train`: train a policy (CrossQ or SAC here; `main` hands
//! `--algorithm ppo` to `train_ppo.rs`, which shares these flags) on one or several
//! robots into a resumable run folder (config, TensorBoard events,
//! checkpoints, final evaluation).

use std::path::PathBuf;

use robocraft_agents::TrainConfig;
use robocraft_agents::run::{TrainOptions, TrainSummary, train_with};
use robocraft_agents::{AlgorithmSpec, Backend, DeviceKind, Trains};

/// Arguments of `robocraft train`.
#[derive(clap::Args)]
pub struct Args {
    /// Robots, comma separated (each episode runs on one); default: the seven bundled ones.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<String>,
    /// Algorithm (any registered one; default: crossq, or ppo for a config with a `[ppo]` section).
    #[arg(long, value_parser = super::algorithm_parser())]
    pub algorithm: Option<&'static AlgorithmSpec>,
    /// Env steps in total (all envs together).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Stop earlier (with a checkpoint and the final evaluation) once the
    /// run has spent this many minutes of process CPU time, all sessions
    /// together; a later `train` with a larger budget carries on.
    #[arg(long, value_name = "MINUTES")]
    pub cpu_budget: Option<f64>,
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
    /// What computes the CrossQ/SAC updates: fused (the CPU kernels, the
    /// fastest on a CPU) or candle (overrides `[agent] backend`; PPO always
    /// runs on candle).
    #[arg(long)]
    pub backend: Option<Backend>,
    /// candle's device: cpu, cuda or metal (overrides `[agent] device`, or
    /// `[ppo] device`; cuda and metal need a build with their feature).
    #[arg(long)]
    pub device: Option<DeviceKind>,
    /// Log losses, mean Q and its allowed range to TensorBoard every this
    /// many env steps (default 200).
    #[arg(long, value_name = "STEPS")]
    pub log_every: Option<u64>,
    /// Resume a folder whose newest checkpoint lost its replay buffer
    /// (deleted, damaged): from that checkpoint's networks, optimisers and
    /// counters, with an empty buffer that the policy refills for STEPS env
    /// steps before updates go on. Not an exact resume; with an intact
    /// buffer it changes nothing.
    #[arg(long, value_name = "STEPS")]
    pub refill_buffer: Option<u64>,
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
    if let Some(spec) = args.algorithm {
        let Trains::OffPolicy(algorithm) = spec.trains else {
            anyhow::bail!(
                "--algorithm {}: not trained by the off-policy trainer (`train_ppo`'s)",
                spec.name
            );
        };
        let keep = config.agent.clone();
        config.agent = robocraft_agents::AgentConfig { algorithm, ..keep };
    }
    if let Some(s) = args.steps {
        config.total_steps = s;
    }
    if args.cpu_budget.is_some() {
        config.cpu_budget_minutes = args.cpu_budget;
    }
    if let Some(backend) = args.backend {
        config.agent.backend = backend;
    }
    if let Some(device) = args.device {
        device.ensure_built("--device")?;
        config.agent.device = device;
    }
    if config.agent.backend == Backend::Fused && config.agent.device != DeviceKind::Cpu {
        anyhow::bail!(
            "device {}: the fused backend runs on the CPU only: add --backend candle (or set \
             [agent] backend = \"candle\"), or use --device cpu",
            config.agent.device
        );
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
    let options = TrainOptions {
        progress: true,
        refill_buffer: args.refill_buffer,
    };
    let summary = train_with(&config, &args.out, &options)?;
    crate::machine::record_session_or_warn(&summary.run_dir, "train", config.agent.threads);
    print_trained(&summary, "trained", "updates");
    Ok(())
}

/// What a training session did (`trained`: how the line starts, `updates`:
/// what the algorithm calls its gradient steps), where the final
/// checkpoint is, and the final evaluation on each robot.
pub(super) fn print_trained(summary: &TrainSummary, trained: &str, updates: &str) {
    println!(
        "{trained} {} env steps ({} {updates}, {:.0} steps/s this session, {:.3} CPU hours in all) into {}",
        summary.env_steps,
        summary.updates,
        summary.steps_per_second,
        summary.spent.cpu_hours(),
        summary.run_dir.display()
    );
    println!("final checkpoint: {}", summary.final_checkpoint.display());
    for r in &summary.eval {
        super::rollout::print_summary(&format!("evaluation on {}", r.robot), &r.summary);
    }
}
