//! PPO training runs on the fall-recovery task: the entry point behind
//! `robocraft train --algorithm ppo`.
//!
//! A run folder is laid out as an off-policy run's (see
//! `run_folder.rs`): `config.toml` (a [`PpoTrainConfig`]), TensorBoard
//! event files (`train/policy_gradient_loss`, `train/value_loss`,
//! `train/entropy_loss`, `train/approx_kl`, `train/clip_fraction`,
//! `train/explained_variance`, `train/std`, `rollout/ep_return`,
//! `rollout/ep_length`, `rollout/success`, per design
//! `rollout/<robot>/ep_return` and `rollout/<robot>/success`, `time/fps`),
//! `episodes.csv`, `checkpoints/step_<N>/` (PPO checkpoints with
//! `trainer.json`, `checkpoints/latest` naming the newest), `final/` and
//! `eval.json`. Rollouts are never split: a checkpoint is written at the
//! end of the first rollout at or past each multiple of
//! `checkpoint_every`, and a run ends at the first rollout boundary at or
//! past `total_steps`. The folder has one writer (its lock); calling
//! [`train_ppo`] on a folder that holds a run resumes it exactly from its
//! newest complete checkpoint.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use robocraft_env::fall_recovery::{EvalSummary, FallRecoveryConfig, episodes_batched};
use robocraft_env::robots;

use crate::algorithm::ppo::{PpoAgent, PpoConfig};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::run::budget::CpuMeter;
use crate::run::episode_log::EpisodeLog;
use crate::run::ppo_checkpoint::{save_ppo_agent, verify_ppo_checkpoint};
use crate::run::ppo_trainer::PpoTrainer;
use crate::run::run_folder::{
    RobotEval, RunConfig, TrainSummary, check_and_write_config, find_resume_point, lock_run_folder,
    open_envs, print_step_line, require_robots, steps_bar, write_checkpoint,
};
use crate::run::tensorboard::{self, EventWriter, SharedWriter};

/// Every setting of a PPO run. The top-level fields mean what they mean
/// in [`crate::TrainConfig`]; `[ppo]` holds the algorithm's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoTrainConfig {
    /// Robots; each episode runs on one of them.
    pub robots: Vec<String>,
    /// Env steps to train for (all envs together; rounded up to whole rollouts).
    pub total_steps: u64,
    /// Stop earlier, with a checkpoint, at the first rollout boundary after
    /// the run has spent this many minutes of process CPU time in all of
    /// its sessions (see [`crate::run::CpuMeter`]); a resume may change it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_budget_minutes: Option<f64>,
    /// Envs stepped in parallel.
    pub num_envs: usize,
    /// Worker threads of the vector env (0: one per core, at most one per env).
    pub env_threads: usize,
    /// Env steps between checkpoints (each at the next rollout boundary).
    pub checkpoint_every: u64,
    /// Evaluation episodes per robot at the end (0: none).
    pub eval_episodes: usize,
    /// Seed of the evaluation falls.
    pub eval_seed: u64,
    /// Start the actor from this SAC/CrossQ checkpoint (its weights, a
    /// fixed observation normaliser from its input statistics; see
    /// `ppo.value_warmup_rollouts`).
    pub init_from: Option<PathBuf>,
    /// Train with `env.observation` even where the `init_from` checkpoint
    /// was trained with another convention.
    pub allow_observation_mismatch: bool,
    /// PPO's settings.
    pub ppo: PpoConfig,
    /// The fall-recovery task.
    pub env: FallRecoveryConfig,
}

impl Default for PpoTrainConfig {
    fn default() -> Self {
        Self {
            robots: robots::PAPER_ROBOTS.iter().map(|s| s.to_string()).collect(),
            total_steps: 1_000_000,
            cpu_budget_minutes: None,
            num_envs: 16,
            env_threads: 0,
            checkpoint_every: 100_000,
            eval_episodes: 10,
            eval_seed: 0,
            init_from: None,
            allow_observation_mismatch: false,
            ppo: PpoConfig::default(),
            env: FallRecoveryConfig::default(),
        }
    }
}

impl PpoTrainConfig {
    /// A run of a few minutes on two cores: sigmaban, 16 envs of 256 steps
    /// (4096 per rollout), 5 s episodes, 40 960 env steps.
    pub fn quick() -> Self {
        let mut c = Self {
            robots: vec!["sigmaban".into()],
            total_steps: 40_960,
            checkpoint_every: 20_480,
            eval_episodes: 4,
            ..Self::default()
        };
        c.ppo.n_steps = 256;
        c.env.episode_seconds = 5.0;
        c
    }

    /// Reads a TOML file (missing fields keep their defaults).
    pub fn load(path: &Path) -> Result<Self> {
        crate::algorithm::config::load_toml(path)
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> Result<String> {
        crate::algorithm::config::toml_text(self)
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        require_robots(&self.robots)?;
        use crate::run::limits::{MAX_ENVS, MAX_EPISODES, require_in_range};
        require_in_range(&[("num_envs", self.num_envs as u64, MAX_ENVS)])?;
        if self.eval_episodes > 0 {
            require_in_range(&[("eval_episodes", self.eval_episodes as u64, MAX_EPISODES)])?;
        }
        crate::run::budget::validate_minutes("cpu_budget_minutes", self.cpu_budget_minutes)?;
        AgentError::require_counts(&[
            ("total_steps", self.total_steps),
            ("checkpoint_every", self.checkpoint_every),
        ])?;
        self.ppo.validate("ppo")?;
        if self.ppo.batch_size > self.ppo.rollout_size(self.num_envs) {
            return Err(AgentError::setting(
                "ppo.batch_size",
                self.ppo.batch_size,
                format!(
                    "must be at most the rollout size, ppo.n_steps × num_envs = {}",
                    self.ppo.rollout_size(self.num_envs)
                ),
            ));
        }
        self.env.validate()?;
        Ok(())
    }
}

impl RunConfig for PpoTrainConfig {
    fn load(path: &Path) -> Result<Self> {
        PpoTrainConfig::load(path)
    }

    fn to_toml(&self) -> Result<String> {
        PpoTrainConfig::to_toml(self)
    }

    fn total_steps(&self) -> u64 {
        self.total_steps
    }

    fn clear_resumable(&mut self) {
        self.total_steps = 0;
        self.cpu_budget_minutes = None;
    }
}

/// Trains PPO (or resumes it) into `run_dir` (see the module docs);
/// `progress` shows a progress bar (plain lines when output is redirected).
pub fn train_ppo(config: &PpoTrainConfig, run_dir: &Path, progress: bool) -> Result<TrainSummary> {
    config.validate()?;
    let _lock = lock_run_folder(run_dir)?;
    let resume = find_resume_point(run_dir, verify_ppo_checkpoint)?;
    check_and_write_config(config, run_dir, resume.as_ref())?;
    if let Some(point) = &resume {
        eprintln!("{}", point.note);
    }
    let (env_config, pool, envs) = open_envs(
        &config.env,
        config.init_from.as_deref(),
        config.allow_observation_mismatch,
        &config.robots,
        (config.num_envs, config.env_threads),
    )?;
    let mut trainer = match &resume {
        Some(point) => PpoTrainer::resume(&point.dir, envs, None)?,
        None => {
            let space = envs.action_space().clone();
            let mut agent = PpoAgent::new(
                config.ppo.clone(),
                envs.observation_space().dim(),
                space.low.clone(),
                space.high.clone(),
            )?;
            if let Some(init) = &config.init_from {
                agent.init_actor_from(init)?;
            }
            PpoTrainer::new(agent, envs)?
        }
    };
    trainer
        .agent_mut()
        .set_task(Some(TaskRecord::of(&env_config)));
    let resumed_from = resume.as_ref().map(|_| trainer.env_steps());
    tensorboard::truncate_after(run_dir, trainer.env_steps())?;
    let events = SharedWriter::new(EventWriter::create(run_dir)?);
    trainer.set_logger(Some(Box::new(events.clone())));
    let mut episode_log = EpisodeLog::open(
        &run_dir.join("episodes.csv"),
        trainer.env_steps(),
        &config.robots,
    )?;
    let bar = steps_bar(config.total_steps, trainer.env_steps(), progress)?;
    let plain = progress && bar.is_hidden();
    let (start, start_steps) = (Instant::now(), trainer.env_steps());
    let mut last_line = Instant::now();
    let ckpt_root = run_dir.join("checkpoints");
    let meter = CpuMeter::resuming(
        resume.as_ref().map(|p| p.dir.as_path()),
        config.cpu_budget_minutes,
    )?;
    let mut out_of_budget = meter.exhausted();
    while trainer.env_steps() < config.total_steps && !out_of_budget {
        let before = trainer.env_steps();
        let target = (before + 1).min(config.total_steps);
        trainer.run_until(target, &mut |p| {
            bar.set_position(p.env_steps);
            let mean = p.mean_return.map_or("-".into(), |r| format!("{r:.1}"));
            let msg = format!(
                "{:.0} steps/s  mean return of 20: {mean}  updates {}",
                p.steps_per_second, p.updates
            );
            if plain
                && (last_line.elapsed().as_secs_f64() > 30.0 || p.env_steps >= config.total_steps)
            {
                last_line = Instant::now();
                print_step_line(p.env_steps, config.total_steps, &msg, start);
            }
            bar.set_message(msg);
        })?;
        let episodes = trainer.take_episodes();
        let at = trainer.env_steps();
        episode_log.record(&episodes, at, |tag, step, v| {
            trainer.log_scalar(tag, step, v)
        })?;
        let crossed = at / config.checkpoint_every > before / config.checkpoint_every;
        // Read once: the checkpoint and the loop's end must agree.
        out_of_budget = meter.exhausted();
        if crossed || at >= config.total_steps || out_of_budget {
            write_checkpoint(&ckpt_root, at, &events, &config.to_toml()?, &meter, |dir| {
                trainer.save(dir)
            })?;
        }
    }
    bar.finish_and_clear();
    let spent = meter.spent();
    let stopped_by_budget = trainer.env_steps() < config.total_steps;
    if stopped_by_budget {
        meter.note_stop(trainer.env_steps(), config.total_steps);
    }
    let state = trainer.state().clone();
    let updates = trainer.agent().n_updates();
    let final_dir = run_dir.join("final");
    save_ppo_agent(trainer.agent(), &final_dir)?;
    let mut eval = Vec::new();
    if config.eval_episodes > 0 {
        let (mut agent, mut envs) = trainer.into_parts();
        let mut policy = agent.policy(true);
        let mut seen = std::collections::HashSet::new();
        for (name, robot) in config.robots.iter().zip(&pool) {
            if !seen.insert(name) {
                continue;
            }
            let records = episodes_batched(
                &mut envs,
                &mut policy,
                robot.clone(),
                config.eval_episodes,
                config.eval_seed,
            )?;
            eval.push(RobotEval {
                robot: name.clone(),
                summary: EvalSummary::from_episodes(&records, env_config.episode_seconds),
            });
        }
        let json =
            serde_json::to_string_pretty(&eval).map_err(|e| AgentError::Other(e.to_string()))?;
        robocraft_fsutil::write_atomic(run_dir.join("eval.json"), json.as_bytes())?;
    }
    let wall = start.elapsed().as_secs_f64();
    let recent = &state.recent;
    Ok(TrainSummary {
        run_dir: run_dir.into(),
        env_steps: state.env_steps,
        updates,
        episodes: state.episodes,
        resumed_from,
        wall_seconds: wall,
        steps_per_second: (state.env_steps - start_steps) as f64 / wall.max(1e-9),
        spent,
        stopped_by_budget,
        recent_return: (!recent.is_empty())
            .then(|| recent.iter().map(|e| e.ret).sum::<f64>() / recent.len() as f64),
        final_checkpoint: final_dir,
        eval,
    })
}
