//! `robocraft train --algorithm ppo` (or a config file with a `[ppo]`
//! section): PPO on candle into a resumable run folder, with the same
//! flags as the off-policy `train` where they apply.

use robocraft_agents::run::{PpoTrainConfig, train_ppo};

use super::train::{Args, print_trained};

/// Whether `args` ask for PPO: `--algorithm ppo`, or no `--algorithm` and
/// a config file with a `[ppo]` section.
pub fn wanted(args: &Args) -> anyhow::Result<bool> {
    if let Some(spec) = args.algorithm {
        return Ok(spec.trains == robocraft_agents::Trains::Ppo);
    }
    let Some(path) = &args.config else {
        return Ok(false);
    };
    let text = robocraft_fsutil::read_settings(path)
        .map_err(|e| anyhow::anyhow!("config {}: cannot read the file: {e}", path.display()))?;
    Ok(text
        .parse::<toml::Table>()
        .is_ok_and(|t| t.get("ppo").is_some_and(toml::Value::is_table)))
}

/// Runs PPO training as `args` say.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.continue_from.is_some() {
        anyhow::bail!(
            "--continue-from is not supported with --algorithm ppo: resume a PPO run by training \
             into its folder again, or start one from an actor with --init-from"
        );
    }
    if args.backend == Some(robocraft_agents::Backend::Fused) {
        anyhow::bail!(
            "--backend fused is for crossq and sac: PPO runs on candle only (drop --backend, and \
             pick its device with --device)"
        );
    }
    if args.log_every.is_some() {
        anyhow::bail!(
            "--log-every is for crossq and sac: PPO logs its losses once per rollout (set \
             [ppo] n_steps for a finer curve)"
        );
    }
    let mut config = match &args.config {
        Some(p) => PpoTrainConfig::load(p)?,
        None if args.quick => PpoTrainConfig::quick(),
        None => PpoTrainConfig::default(),
    };
    if !args.robots.is_empty() {
        config.robots = args.robots.clone();
    }
    if args.refill_buffer.is_some() {
        anyhow::bail!(
            "--refill-buffer: PPO keeps no replay buffer (each rollout is collected afresh); a PPO run resumes exactly from its newest checkpoint without it"
        );
    }
    if let Some(s) = args.steps {
        config.total_steps = s;
    }
    if args.cpu_budget.is_some() {
        config.cpu_budget_minutes = args.cpu_budget;
    }
    if let Some(seed) = args.seed {
        config.ppo.seed = seed;
    }
    if let Some(device) = args.device {
        device.ensure_built("--device")?;
        config.ppo.device = device;
    }
    if args.init_from.is_some() {
        config.init_from = args.init_from.clone();
    }
    args.observation
        .apply_to_run(&mut config.env, &mut config.allow_observation_mismatch);
    let summary = train_ppo(&config, &args.out, true)?;
    crate::machine::record_session_or_warn(&summary.run_dir, "train (ppo)", config.env_threads);
    print_trained(&summary, "trained PPO for", "gradient steps");
    Ok(())
}
