//! `robocraft distill`: DAgger distillation of any actor (one of our
//! checkpoints, or an ONNX policy imported with `robocraft import-policy`)
//! into our CrossQ agent's architecture, under this run's observation
//! convention, into a resumable folder (see `robocraft_agents::run::distill`).

use std::path::PathBuf;

use robocraft_agents::run::{DistillConfig, distill};
use robocraft_env::fall_recovery::ObservationConvention;

/// Arguments of `robocraft distill`.
#[derive(clap::Args)]
pub struct Args {
    /// The teacher's checkpoint folder.
    #[arg(long)]
    pub teacher: Option<PathBuf>,
    /// Robots, comma separated; default: the seven bundled ones.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<String>,
    /// TOML file with any DistillConfig values (student, env sections...).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// DAgger rounds.
    #[arg(long)]
    pub rounds: Option<usize>,
    /// Env steps per round.
    #[arg(long)]
    pub steps_per_round: Option<usize>,
    /// The student's observation convention (default: reference).
    #[arg(long)]
    pub observation: Option<ObservationConvention>,
    /// The teacher's observation convention (default: its checkpoint's).
    #[arg(long)]
    pub teacher_observation: Option<ObservationConvention>,
    /// Seed of the run.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run folder; a folder that holds a distillation is resumed.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(p) => DistillConfig::load(p)?,
        None => DistillConfig::default(),
    };
    if let Some(t) = &args.teacher {
        config.teacher = t.clone();
    }
    if config.teacher.as_os_str().is_empty() {
        anyhow::bail!("no teacher: pass --teacher CKPT or set `teacher` in the config");
    }
    if !args.robots.is_empty() {
        config.robots = args.robots.clone();
    }
    if let Some(r) = args.rounds {
        config.rounds = r;
    }
    if let Some(s) = args.steps_per_round {
        config.steps_per_round = s;
    }
    if args.observation.is_some() {
        config.env.observation = args.observation;
    }
    if args.teacher_observation.is_some() {
        config.teacher_observation = args.teacher_observation;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
        config.student.seed = seed;
    }
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let summary = distill(&config, &args.out, progress)?;
    println!(
        "distilled into {} (imitation loss {:.4} in the first round, {:.4} in the last)",
        summary.final_checkpoint.display(),
        summary.first_loss,
        summary.last_loss
    );
    for r in &summary.eval {
        super::rollout::print_summary(&format!("student on {}", r.robot), &r.summary);
    }
    Ok(())
}
