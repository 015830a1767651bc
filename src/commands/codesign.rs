//! `robocraft codesign`: Algorithm 1 on one robot, as a resumable run folder.

use std::path::PathBuf;

use anyhow::Context;
use robocraft_codesign::CodesignRun;
use robocraft_codesign::RunResult;
use robocraft_codesign::report::{DesignChanges, fixed, signed};
use robocraft_codesign::search::SearcherKind;
use robocraft_codesign::{AgentLoader, shipped_policy};
use robocraft_codesign::{CodesignConfig, Preset};

use crate::progress::Progress;

/// Arguments of `robocraft codesign`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot: a bundled name, `uhg:<name>`, or a profile TOML.
    #[arg(long, default_value = "bez1", conflicts_with = "resume")]
    pub robot: String,
    /// Morphology searcher (any registered searcher).
    #[arg(long, default_value = "evo", conflicts_with = "resume", value_parser = super::searcher_names())]
    pub searcher: String,
    /// Settings preset (any registered preset).
    #[arg(long, default_value = Preset::QUICK.as_str(), conflicts_with = "resume", value_parser = super::preset_parser())]
    pub preset: Preset,
    /// Pretrained policy π0 (a checkpoint folder); default: the shipped one.
    #[arg(long, conflicts_with = "resume")]
    pub policy: Option<PathBuf>,
    /// TOML file overriding any preset value.
    #[arg(long, conflicts_with = "resume")]
    pub config: Option<PathBuf>,
    /// Seed of the run.
    #[arg(long, conflicts_with = "resume")]
    pub seed: Option<u64>,
    /// Keep π0 fixed (the RQ3 ablation).
    #[arg(long, conflicts_with = "resume")]
    pub no_finetune: bool,
    /// Run folder to create.
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Resume the run in this folder where it stopped, with the settings it
    /// started with (a flag that would change them is refused).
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
        config.finetune.enabled = false;
        if let Some(f) = config.final_finetune.as_mut() {
            f.enabled = false;
        }
    }
    config.validate()?;
    Ok(config)
}

/// Runs co-design, showing its progress (a bar on a terminal, plain lines
/// otherwise); returns the run's result and folder.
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
            default_run_dir(&config.robot, config.searcher.as_str(), args.preset)
        });
        // --policy, else the config's `policy`, else the shipped one: a
        // config's policy is never silently replaced.
        let pi0 = match args.policy.clone().or_else(|| config.policy.clone()) {
            Some(p) => p,
            None => shipped_policy().map_err(|e| anyhow::anyhow!("{e}"))?,
        };
        if robocraft_agents::run::is_ppo_checkpoint(&pi0) {
            anyhow::bail!(
                "policy {}: a PPO checkpoint; co-design finetunes a SAC or CrossQ policy \
                 (its critics and replay), so start it from one of those (eval, select and \
                 video take PPO checkpoints)",
                pi0.display()
            );
        }
        args.observation.apply(&mut config.env, &pi0)?;
        (
            CodesignRun::start(config, &dir, &pi0, &AgentLoader::for_run)?,
            dir,
        )
    };
    let command = if args.resume.is_some() {
        "codesign --resume"
    } else {
        "codesign"
    };
    crate::machine::record_session_or_warn(&dir, command, run.config().threads);
    let total = run.config().total_evaluations();
    let mut progress = Progress::new(total);
    if progress.is_lines() {
        println!("co-design into {}: {total} evaluations", dir.display());
    }
    let result = run.run(&mut |event| progress.show(event))?;
    progress.finish();
    Ok((result, dir))
}

/// The run folder without `--out`: `runs/<robot>-<searcher>-<preset>`, the
/// robot as the report's file names have it (`uhg:bez1` → `uhg_bez1`, a
/// profile path → its folder's name), not the whole path with its slashes
/// replaced.
fn default_run_dir(robot: &str, searcher: &str, preset: Preset) -> PathBuf {
    let robot = robocraft_codesign::report::robot_slug(robot);
    PathBuf::from("runs").join(format!("{robot}-{searcher}-{}", preset.as_str()))
}

/// Prints the headline numbers of a finished run.
pub fn print_headline(result: &RunResult, dir: &std::path::Path) {
    let e = &result.evaluations;
    let d = &result.decomposition;
    let f2 = |v| fixed(v, 2);
    println!(
        "co-design of {} with {} ({} iterations, episodes of {} s), on {} held-out falls:",
        result.robot,
        result.searcher,
        result.iterations,
        result.episode_seconds,
        result.final_episodes
    );
    println!(
        "  base      J(π0, ψ0) = {}  (success {:.0} %)",
        f2(e.pi0_psi0),
        100.0 * result.success.pi0_psi0
    );
    println!(
        "  final     J(πN, ψN) = {}  (success {:.0} %), gain {} %",
        f2(e.pin_psin),
        100.0 * result.success.pin_psin,
        signed(result.gain_percent(), 1)
    );
    println!(
        "  ΔJ = {} = control {} + morphology {}",
        f2(d.delta),
        f2(d.control),
        f2(d.morphology),
    );
    println!(
        "  in-loop best {} over {} search falls (not comparable: see the report)",
        f2(result.in_loop_best),
        result.eval_episodes
    );
    if let Some(line) = selection_line(result) {
        println!("  {line}");
    }
    if let Some(p) = &result.search_progress {
        println!("  searcher: {} {}", p.count, p.unit);
    }
    println!("  {}", what_changed(result));
    println!("  best morphology: {}", dir.join("best.xml").display());
}

/// How ψN was chosen among ψ0 and the final buffer on the selection falls
/// (`None`: no selection, ψN is the buffer's best).
fn selection_line(result: &RunResult) -> Option<String> {
    let (psi0, buffer) = result.selection.split_first()?;
    let f2 = |v| fixed(v, 2);
    let members: Vec<String> = buffer
        .iter()
        .enumerate()
        .map(|(k, &v)| match result.selection_margins.get(k) {
            Some(m) if result.select_z > 0.0 => {
                format!("{} ({} vs ±{})", f2(v), signed(v - psi0, 2), f2(*m))
            }
            _ => f2(v),
        })
        .collect();
    let rule = if result.select_z > 0.0 {
        format!(
            "a member replaces ψ0 when its paired gain clears {} standard errors",
            result.select_z
        )
    } else {
        "the best mean wins".to_string()
    };
    Some(format!(
        "ψN selected under πN on its own falls ({rule}): ψ0 {}, buffer [{}]",
        f2(*psi0),
        members.join(", ")
    ))
}

/// One sentence on what changed: the morphology's largest parameter moves
/// (those beyond [`robocraft_codesign::report::CHANGE_THRESHOLD`] of their
/// range, counted as the report's pictures count them) and the policy's
/// finetunings, with their shares of ΔJ.
pub fn what_changed(result: &RunResult) -> String {
    let d = &result.decomposition;
    let changes = DesignChanges::of(&result.parameters, None);
    let morphology = if changes.moved.is_empty() {
        format!(
            "the morphology is the initial one within {:.0} % of each range ({}) and adds {}",
            100.0 * robocraft_codesign::report::CHANGE_THRESHOLD,
            changes.count_phrase(),
            signed(d.morphology, 2)
        )
    } else {
        format!(
            "the morphology ({}, most {}) adds {}",
            changes.count_phrase(),
            changes.largest(3).join(", "),
            signed(d.morphology, 2)
        )
    };
    let finetuned: Vec<_> = result
        .curve
        .iter()
        .filter_map(|c| c.finetune.as_ref())
        .collect();
    let control = if !result.finetune {
        "the policy stayed π0 (no finetuning)".to_string()
    } else {
        let kept = finetuned.iter().filter(|f| f.accepted).count();
        format!(
            "the policy ({kept} of {} finetunings kept) adds {}",
            finetuned.len(),
            signed(d.control, 2)
        )
    };
    format!("What changed: {morphology}; {control}.")
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    // A co-design takes minutes to days: never start one into a folder the
    // user did not name.
    if args.out.is_none() && args.resume.is_none() {
        let suggested = default_run_dir(&args.robot, &args.searcher, args.preset);
        anyhow::bail!(
            "codesign needs --out DIR (the new run folder) or --resume DIR (a run to continue); \
             e.g. robocraft codesign --robot {} --searcher {} --preset {} --out {}",
            args.robot,
            args.searcher,
            args.preset.as_str(),
            suggested.display()
        );
    }
    let (result, dir) = run_with_progress(args)?;
    let files = robocraft_codesign::report::write_report(
        std::slice::from_ref(&result),
        &dir.join("report"),
    )?;
    print_headline(&result, &dir);
    println!("  report: {}", files.markdown.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_run_dirs_name_the_robot_by_its_slug() {
        for (robot, dir) in [
            ("bez1", "runs/bez1-evo-quick"),
            ("uhg:bez1", "runs/uhg_bez1-evo-quick"),
            (
                "examples/robots/my_robot/profile.toml",
                "runs/my_robot-evo-quick",
            ),
            ("/abs/path/tall.toml", "runs/tall-evo-quick"),
        ] {
            assert_eq!(
                default_run_dir(robot, "evo", Preset::QUICK),
                PathBuf::from(dir),
                "{robot}"
            );
        }
    }
}
