//! `robocraft refit-critics`: a policy's critics refitted to its own
//! episodes with its actor frozen (see `robocraft_agents::run::refit_critics`),
//! by default under the exploration the co-design presets finetune with,
//! so that a finetuning's first actor updates follow critics that value
//! the policy it runs. The actor's deterministic actions are unchanged.

use std::path::PathBuf;

use robocraft_agents::run::{
    CriticRefit, load_agent, refit_critics, resolve_observation, save_agent_weights,
};
use robocraft_codesign::{CodesignConfig, Preset, search::SearcherKind};

use super::overwrite::refuse_checkpoint_out;

/// Arguments of `robocraft refit-critics`.
#[derive(clap::Args)]
pub struct Args {
    /// The policy's checkpoint folder.
    pub checkpoint: PathBuf,
    /// Folder to write the refitted policy to (weights only, as `export`).
    #[arg(long)]
    pub out: PathBuf,
    /// Robots, comma separated; default: the seven bundled ones.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<String>,
    /// Env steps of the policy's own episodes.
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
    /// Envs stepped together.
    #[arg(long, default_value_t = 4)]
    pub envs: usize,
    /// The actor's log σ (default: the quick and medium presets' finetuning start).
    #[arg(long, allow_negative_numbers = true)]
    pub explore_log_std: Option<f32>,
    /// The entropy coefficient α (default: the presets' finetuning start).
    #[arg(long)]
    pub ent_coef: Option<f32>,
    /// Keep the checkpoint's own σ and α instead of the presets'.
    #[arg(long, conflicts_with_all = ["explore_log_std", "ent_coef"])]
    pub own_noise: bool,
    /// The critics' Adam learning rate (default: the presets' finetuning critic rate).
    #[arg(long)]
    pub critic_lr: Option<f32>,
    /// Episode length in seconds (default: the presets').
    #[arg(long)]
    pub episode_seconds: Option<f64>,
    /// Seed of the falls, the replay's sampling and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace an existing folder at --out.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    refuse_checkpoint_out(&args.out, "the checkpoint", &args.checkpoint, args.force)?;
    let robots = if args.robots.is_empty() {
        robocraft_env::robots::bundled()
    } else {
        args.robots.clone()
    };
    // The env and finetuning start of the small presets: one source for
    // what a co-design finetuning runs (their values do not depend on the
    // robot or searcher).
    let preset = CodesignConfig::preset(Preset::QUICK, &robots[0], SearcherKind::EVO);
    let mut env = preset.env.clone();
    if let Some(s) = args.episode_seconds {
        if !(s.is_finite() && s > 0.0 && s <= 600.0) {
            anyhow::bail!("--episode-seconds {s}: must be in (0, 600] seconds");
        }
        env.episode_seconds = s;
    }
    let observation = resolve_observation(&mut env, &args.checkpoint, false)?;
    let (log_std, ent_coef) = if args.own_noise {
        (None, None)
    } else {
        let f = &preset.finetune;
        (
            args.explore_log_std.or(f.explore_log_std.map(|v| v as f32)),
            args.ent_coef.or(f.ent_coef.map(|v| v as f32)),
        )
    };
    if let Some(v) = log_std
        && !(v.is_finite() && (-10.0..=2.0).contains(&v))
    {
        anyhow::bail!("--explore-log-std {v}: must be a log standard deviation in [-10, 2]");
    }
    if let Some(v) = ent_coef
        && !(v.is_finite() && v > 0.0 && v <= 10.0)
    {
        anyhow::bail!("--ent-coef {v}: must be in (0, 10]");
    }
    let critic_lr = args.critic_lr.unwrap_or(preset.finetune.critic_lr as f32);
    if !(critic_lr.is_finite() && critic_lr > 0.0 && critic_lr <= 1.0) {
        anyhow::bail!("--critic-lr {critic_lr}: must be in (0, 1]");
    }
    let limit = robocraft_agents::run::limits::MAX_TRANSITIONS;
    if args.steps == 0 || args.steps > limit {
        anyhow::bail!("--steps {}: must be in 1..={limit}", args.steps);
    }
    if args.envs == 0 || args.envs > 256 {
        anyhow::bail!("--envs {}: must be in 1..=256", args.envs);
    }
    let pool = robocraft_env::robots::compile_pool(&robots)?;
    let mut agent = load_agent(&args.checkpoint, None)?;
    let refit = CriticRefit {
        envs: args.envs,
        log_std,
        ent_coef,
        critic_lr: Some(critic_lr),
        seed: args.seed,
        report_every: (args.steps / 10).max(1),
        ..CriticRefit::new(args.steps)
    };
    println!(
        "refitting {}'s critics on {} ({} env steps, {} envs, {observation} observations, \
         {} s episodes, log σ {}, α {}, critic lr {critic_lr})",
        args.checkpoint.display(),
        robots.join(", "),
        args.steps,
        args.envs,
        env.episode_seconds,
        log_std.map_or("the checkpoint's".into(), |v| v.to_string()),
        ent_coef.map_or("the checkpoint's".into(), |v| v.to_string()),
    );
    let summary = refit_critics(&mut agent, &pool, &env, &refit)?;
    for p in &summary.curve {
        println!(
            "  env step {:>7}: critic loss {:.4}, mean Q {:.2}",
            p.env_steps, p.critic_loss, p.mean_q
        );
    }
    // Written into a new folder beside --out (created exclusively, so
    // nothing planted there is reused), then renamed: a kill never leaves
    // a half policy at --out.
    let name = args
        .out
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = args
        .out
        .with_file_name(format!(".{name}.partial-{}", std::process::id()));
    std::fs::create_dir(&tmp)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", tmp.display()))?;
    let written = (|| -> anyhow::Result<()> {
        save_agent_weights(&agent, &tmp)?;
        let json = serde_json::to_string_pretty(&summary)?;
        robocraft_fsutil::write_atomic(tmp.join("refit.json"), json.as_bytes())?;
        match std::fs::symlink_metadata(&args.out) {
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(&args.out)?,
            Ok(_) => std::fs::remove_file(&args.out)?,
            Err(_) => {}
        }
        std::fs::rename(&tmp, &args.out)?;
        Ok(())
    })();
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written?;
    println!(
        "wrote {} (mean return of its episodes {}; the curve is in refit.json)",
        args.out.display(),
        summary
            .mean_return
            .map_or("n/a".into(), |r| format!("{r:.2}"))
    );
    Ok(())
}
