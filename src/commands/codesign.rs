//! `robocraft codesign`: Algorithm 1 on one robot, as a resumable run folder.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use robocraft_codesign::codesign_loop::{CodesignRun, Event};
use robocraft_codesign::config::{CodesignConfig, Preset};
use robocraft_codesign::learner::{AgentLoader, shipped_policy};
use robocraft_codesign::result::RunResult;
use robocraft_codesign::search::SearcherKind;

/// Arguments of `robocraft codesign`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot: a bundled name, `uhg:<name>`, or a profile TOML.
    #[arg(long, default_value = "bez1")]
    pub robot: String,
    /// Morphology searcher: evo, cmaes, bo or rl.
    #[arg(long, default_value = "evo")]
    pub searcher: String,
    /// Settings preset.
    #[arg(long, value_enum, default_value_t = Preset::Quick)]
    pub preset: Preset,
    /// Pretrained policy π0 (a checkpoint folder); default: the shipped one.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// TOML file overriding any preset value.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the run.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Keep π0 fixed (the RQ3 ablation).
    #[arg(long)]
    pub no_finetune: bool,
    /// Run folder to create.
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Resume the run in this folder where it stopped.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// The env's observation convention (default: π0's; the config's
    /// `[env] observation` counts as asked for).
    #[command(flatten)]
    pub observation: super::observation::ObservationArgs,
}

/// Builds the run's settings from the arguments.
pub fn config_from(args: &Args) -> anyhow::Result<CodesignConfig> {
    let searcher: SearcherKind = args.searcher.parse()?;
    let mut config = CodesignConfig::preset(args.preset, &args.robot, searcher);
    if let Some(path) = &args.config {
        config = config.with_overrides(path)?;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if args.no_finetune {
        config.finetune = false;
    }
    config.validate()?;
    Ok(config)
}

/// Runs co-design with a progress bar; returns the run's result and folder.
pub fn run_with_progress(args: Args) -> anyhow::Result<(RunResult, PathBuf)> {
    let (mut run, dir) = if let Some(dir) = &args.resume {
        (
            CodesignRun::resume(dir, &AgentLoader::for_run)
                .with_context(|| format!("resuming {}", dir.display()))?,
            dir.clone(),
        )
    } else {
        let mut config = config_from(&args)?;
        let dir = args.out.clone().unwrap_or_else(|| {
            PathBuf::from(format!(
                "runs/{}-{}-{}",
                config.robot.replace([':', '/'], "_"),
                config.searcher.as_str(),
                args.preset_name()
            ))
        });
        let pi0 = match &args.policy {
            Some(p) => p.clone(),
            None => shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
        };
        args.observation.apply(&mut config.env, &pi0)?;
        (
            CodesignRun::start(config, &dir, &pi0, &AgentLoader::for_run)?,
            dir,
        )
    };
    let total = run.config().total_evaluations() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} evaluations {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let result = run.run(&mut |event| match event {
        Event::Evaluated { done, score, .. } => {
            bar.set_position(done as u64);
            bar.set_message(format!("last J {score:.2}"));
        }
        Event::Iteration { index, best, mean } => bar.println(format!(
            "iteration {index}: buffer best {best:.2}, mean {mean:.2}"
        )),
        Event::Stage(s) => bar.set_message(s),
    })?;
    bar.finish_and_clear();
    Ok((result, dir))
}

impl Args {
    fn preset_name(&self) -> &'static str {
        match self.preset {
            Preset::Paper => "paper",
            Preset::Quick => "quick",
        }
    }
}

/// Prints the headline numbers of a finished run.
pub fn print_headline(result: &RunResult, dir: &std::path::Path) {
    let e = &result.evaluations;
    let d = &result.decomposition;
    println!(
        "co-design of {} with {} ({} iterations, episodes of {} s):",
        result.robot, result.searcher, result.iterations, result.episode_seconds
    );
    println!(
        "  base      J(π0, ψ0) = {:.2}  (success {:.0} %)",
        e.pi0_psi0,
        100.0 * result.success.pi0_psi0
    );
    println!(
        "  final     J(πN, ψN) = {:.2}  (success {:.0} %), gain {:+.1} %",
        e.pin_psin,
        100.0 * result.success.pin_psin,
        result.gain_percent()
    );
    println!(
        "  ΔJ = {:.2} = control {:.2} + morphology {:.2}  (over {} falls)",
        d.delta, d.control, d.morphology, result.final_episodes
    );
    println!("  best morphology: {}", dir.join("best.xml").display());
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (result, dir) = run_with_progress(args)?;
    let files = robocraft_codesign::report::write_report(
        std::slice::from_ref(&result),
        &dir.join("report"),
    )?;
    print_headline(&result, &dir);
    println!("  report: {}", files.markdown.display());
    Ok(())
}
