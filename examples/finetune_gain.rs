//! What one co-design finetuning does to a policy on one design: finetunes
//! the shipped policy (or `--policy CKPT`) on a robot's initial design ψ0
//! with the `medium` preset's `[finetune]` settings (a TOML file laid over
//! them, as `robocraft codesign --config` does), then scores the policy
//! before and after on the same held-out falls and prints the paired gain
//! and its standard error: the evidence the co-design loop's guard weighs.
//! A file with `[finetune] algorithm = "ars"` measures the search of
//! `codesign/src/ars.rs` instead, its iterations' scores printed as they come.
//!
//! ```text
//! cargo run --release --example finetune_gain -- [robot] [--config FILE] [--steps N] [--falls N] [--seed S] [--policy CKPT] [--policy-noise]
//! ```
//! Defaults: bez1, 40 falls, seed 1, the shipped policy, the preset's
//! steps (`--steps N` finetunes for N env steps, its learning start and
//! critic warm-up cut to a quarter of them where longer). `--policy-noise`
//! starts the finetuning from the checkpoint's own σ and α instead of the
//! preset's `explore_log_std` and `ent_coef`: the experiment of
//! `docs/notebook/finetuning.md` § Exploration the finetuning starts from.

use std::path::{Path, PathBuf};

use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_agents::run::{episode_returns, mean};
use robocraft_codesign::{
    AgentLoader, CodesignConfig, ControllerLoader, FinetuneAlgorithm, PairedGain, Preset,
    search::SearcherKind, shipped_policy,
};
use robocraft_env::fall_recovery::FallRecoveryEnv;

mod common;

/// Prints an ARS finetuning's per-iteration scores as they come (the
/// learner's own scalars are left to TensorBoard).
struct PrintSearchProgress;

impl ScalarSink for PrintSearchProgress {
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        if let Some(name) = tag.strip_prefix("finetune/ars_") {
            println!("  ars at {step} env steps: {name} {value:.3}");
        }
    }
    fn flush(&mut self) {}
}

/// Falls of the held-out score are reset with seeds from here on, far from
/// the finetuning's own fall stream.
const HELD_OUT_SEED: u64 = 900_000;

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut robot = "bez1".to_string();
    let (mut config_file, mut policy) = (None::<PathBuf>, None::<PathBuf>);
    let (mut falls, mut seed) = (40usize, 1u64);
    let mut policy_noise = false;
    let mut steps = None::<u64>;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--config" => config_file = Some(value()?.into()),
            "--policy" => policy = Some(value()?.into()),
            "--falls" => falls = value()?.parse()?,
            "--steps" => steps = Some(value()?.parse()?),
            "--seed" => seed = value()?.parse()?,
            "--policy-noise" => policy_noise = true,
            _ if a.starts_with("--") => return Err(format!("unknown option {a}").into()),
            _ => robot = a,
        }
    }
    if falls < 2 {
        return Err("--falls must be at least 2 (a standard error needs two)".into());
    }
    let robot = common::robot_name(robot);
    let mut config = CodesignConfig::preset(Preset::MEDIUM, &robot, SearcherKind::EVO);
    if let Some(path) = &config_file {
        config = config.with_overrides(path)?;
    }
    let mut settings = config.finetune.clone();
    if let Some(n) = steps {
        if n < 4 {
            return Err("--steps must be at least 4".into());
        }
        settings.steps = n;
        settings.learning_starts = settings.learning_starts.min(n / 4);
        settings.critic_warmup = settings.critic_warmup.min(n / 4);
    }
    if policy_noise {
        settings.explore_log_std = None;
        settings.ent_coef = None;
    }
    let loader = AgentLoader {
        env: config.env.clone(),
        envs: config.envs,
        threads: config.threads,
    };
    let policy = match policy {
        Some(p) => p,
        None => shipped_policy()?,
    };
    let mut controller = loader.load(Path::new(&policy))?;
    let base = robocraft_env::robots::compile(&robot)?;
    let mut env = FallRecoveryEnv::new(vec![base.clone()], config.env.clone())?;
    let method = match settings.algorithm {
        FinetuneAlgorithm::Learner => format!(
            "actor lr {} (ramped over {} steps), explore_log_std {:?}, ent_coef {:?}, anchor {:?}",
            settings.actor_lr,
            settings.actor_lr_ramp,
            settings.explore_log_std,
            settings.ent_coef,
            settings.anchor,
        ),
        FinetuneAlgorithm::Ars => format!("ARS {:?}", settings.ars_settings()),
    };
    println!(
        "finetuning {} on {} (ψ0): {} steps, {method}; scored on {falls} held-out falls",
        policy.display(),
        common::describe_robot(&robot)?,
        settings.steps,
    );
    let before = episode_returns(&mut env, controller.as_mut(), falls, HELD_OUT_SEED)?;
    let started = std::time::Instant::now();
    // Only the search's scalars are printed: the learner runs without a logger.
    let progress = (settings.algorithm == FinetuneAlgorithm::Ars)
        .then(|| Box::new(PrintSearchProgress) as Box<dyn ScalarSink>);
    let stats = controller.finetune(vec![base], &settings, seed, progress)?;
    let after = episode_returns(&mut env, controller.as_mut(), falls, HELD_OUT_SEED)?;
    for (at, g) in &stats.checkpoint_gains {
        println!(
            "checkpoint at {at} env steps: {:+.2} ± {:.2} over the start on its own falls",
            g.mean, g.margin
        );
    }
    // z = 1: the margin is one standard error of the mean paired gain.
    let gain = PairedGain::of(&before, &after, 1.0);
    println!(
        "training episodes' mean return {}{}; J before {:.2}, after {:.2}: paired gain {:+.2} ± {:.2} (finetuning {:.0} s)",
        stats
            .mean_return
            .map_or("- (no episode finished)".into(), |r| format!("{r:.2}")),
        stats.kept_at.map_or(String::new(), |at| format!(
            "; kept the checkpoint at {at} env steps of {} ({} falls each)",
            settings.steps, settings.keep_best_falls
        )),
        mean(&before),
        mean(&after),
        gain.mean,
        gain.margin,
        started.elapsed().as_secs_f64(),
    );
    Ok(())
}
