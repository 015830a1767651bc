//! Training runs on the fall-recovery task: the entry point behind
//! `robocraft train`.
//!
//! A run is a folder:
//! - `config.toml`: the [`TrainConfig`] it was started with;
//! - `events.out.tfevents.*`: TensorBoard scalars (episode return and
//!   length, get-ups from falls, losses, α, mean Q, steps per second; per
//!   design and checkpoint interval, `rollout/<robot>/ep_return` and
//!   `rollout/<robot>/success` of the fall starts), one file per session;
//! - `episodes.csv`: every finished training episode (step, return, length,
//!   robot, start, success, final head ratio; see [`crate::run::episode_log`]);
//! - `checkpoints/step_<N>/`: agent checkpoints every `checkpoint_every`
//!   env steps; the newest one (named in `checkpoints/latest`) also holds
//!   the trainer state and the replay buffer, from which a killed run
//!   resumes exactly;
//! - `final/`: the final agent checkpoint;
//! - `eval.json`: the final evaluation of the deterministic policy on every
//!   training robot over a seeded set of falls (mean return, success rate,
//!   per-term reward means).
//!
//! Calling [`train`] on a folder that holds a run resumes it (the config
//! must be the same except `total_steps`, which may grow). Several robots
//! make a multi-design run: every env holds all of them and draws one per
//! episode, as the paper's pretraining does; a name listed twice is drawn
//! twice as often. `init_from` starts from a checkpoint's networks
//! (finetuning: fresh optimisers, an empty replay buffer). `continue_from`
//! starts a new folder from a checkpoint's whole training state (networks,
//! optimisers, α, replay buffer, step counters), so that a curriculum stage
//! can change the task (robots, falls, standing starts) or the learning
//! rate and carry on exactly where the previous stage stopped.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::algorithm::agent::Agent;
use crate::algorithm::config::AgentConfig;
use crate::algorithm::policy::PolicyHandle;
use crate::error::{AgentError, Result};
use crate::run::budget::{CpuMeter, Spent};
use crate::run::checkpoint::{self, Restore};
use crate::run::episode_log::EpisodeLog;
use crate::run::evaluation::evaluate_on_robot;
use crate::run::tensorboard::{self, EventWriter, SharedWriter};
use crate::run::trainer::{Trainer, TrainerConfig};
use robocraft_env::CompiledRobot;
use robocraft_env::fall_recovery::{EvalSummary, FallRecoveryConfig, FallRecoveryEnv};
use robocraft_env::robots;
use robocraft_env::vector::VectorEnv;

/// Every setting of a training run; the defaults are the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Robots (bundled names, `uhg:<name>` or profile paths); each episode
    /// runs on one of them.
    pub robots: Vec<String>,
    /// Env steps to train for (all envs together).
    pub total_steps: u64,
    /// Stop earlier, with a checkpoint, once the run has spent this many
    /// minutes of process CPU time in all of its sessions (none: no limit;
    /// see [`crate::run::CpuMeter`]). Like `total_steps`, a resume may change it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_budget_minutes: Option<f64>,
    /// Envs stepped in parallel (one batched policy call serves them all).
    pub num_envs: usize,
    /// Worker threads of the vector env (0: one per core, at most one per env).
    pub env_threads: usize,
    /// Env steps between checkpoints.
    pub checkpoint_every: u64,
    /// Evaluation episodes per robot at the end (0: no evaluation).
    pub eval_episodes: usize,
    /// Seed of the evaluation falls.
    pub eval_seed: u64,
    /// Start from this checkpoint's networks (finetuning).
    pub init_from: Option<PathBuf>,
    /// Start from this checkpoint's whole training state (one that holds
    /// `trainer.json` and the replay buffer: the newest of a run); the agent
    /// and trainer settings must be the checkpoint's, except the agent's
    /// learning rate, which the new stage sets.
    pub continue_from: Option<PathBuf>,
    /// Train with `env.observation` even where it is not the convention the
    /// `init_from` or `continue_from` checkpoint was trained with (see
    /// `task`); without it such a run is refused.
    pub allow_observation_mismatch: bool,
    /// The agent.
    pub agent: AgentConfig,
    /// The training loop.
    pub trainer: TrainerConfig,
    /// The fall-recovery task.
    pub env: FallRecoveryConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl TrainConfig {
    /// The paper's pretraining: CrossQ, [512, 512, 256], lr 1e-3, γ 0.99,
    /// 6·10⁵ env steps over the seven bundled designs.
    pub fn paper() -> Self {
        Self {
            robots: robots::PAPER_ROBOTS.iter().map(|s| s.to_string()).collect(),
            total_steps: 600_000,
            cpu_budget_minutes: None,
            num_envs: 4,
            env_threads: 0,
            checkpoint_every: 50_000,
            eval_episodes: 10,
            eval_seed: 0,
            init_from: None,
            continue_from: None,
            allow_observation_mismatch: false,
            agent: AgentConfig::crossq(),
            trainer: TrainerConfig::default(),
            env: FallRecoveryConfig::default(),
        }
    }

    /// A run of a few minutes on two cores (demos, smoke tests): one robot,
    /// [256, 256] networks, 5000 env steps, 5 s episodes.
    pub fn quick() -> Self {
        let mut c = Self::paper();
        c.robots = vec!["sigmaban".into()];
        c.total_steps = 5000;
        c.checkpoint_every = 2500;
        c.eval_episodes = 4;
        c.agent.actor_hidden = vec![256, 256];
        c.agent.critic_hidden = vec![256, 256];
        c.trainer.learning_starts = 1000;
        c.trainer.buffer_size = 100_000;
        c.env.episode_seconds = 5.0;
        c
    }

    /// Reads a TOML file (missing fields keep their defaults).
    pub fn load(path: &Path) -> Result<Self> {
        crate::algorithm::config::load_toml(path)
    }

    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| AgentError::Config {
            path: PathBuf::from("<config>"),
            message: robocraft_env::error::toml_message(text, &e),
        })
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
        crate::run::budget::validate_minutes("cpu_budget_minutes", self.cpu_budget_minutes)?;
        if self.eval_episodes > 0 {
            require_in_range(&[("eval_episodes", self.eval_episodes as u64, MAX_EPISODES)])?;
        }
        if self.total_steps == 0 {
            return Err(AgentError::setting(
                "total_steps",
                0,
                "must be at least 1 (--steps 0 would only write an untrained final/)",
            ));
        }
        if self.checkpoint_every == 0 {
            return Err(AgentError::setting(
                "checkpoint_every",
                0,
                "must be at least 1",
            ));
        }
        if let (Some(_), Some(c)) = (&self.init_from, &self.continue_from) {
            return Err(AgentError::setting(
                "continue_from",
                c.display(),
                "cannot be combined with init_from: continue_from already restores the networks",
            ));
        }
        self.agent.validate("agent")?;
        self.trainer.validate("trainer")?;
        self.env.validate()?;
        Ok(())
    }
}

/// What a run reports at its end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Env steps done in total.
    pub env_steps: u64,
    /// Gradient updates in total.
    pub updates: u64,
    /// Training episodes finished in total.
    pub episodes: u64,
    /// Env step the run resumed from, if it did.
    pub resumed_from: Option<u64>,
    /// Wall-clock seconds of this session.
    pub wall_seconds: f64,
    /// Env steps per second of this session.
    pub steps_per_second: f64,
    /// What the run has spent in all, every session included.
    pub spent: crate::run::budget::Spent,
    /// Whether the run stopped on its CPU budget before `total_steps`.
    pub stopped_by_budget: bool,
    /// Mean return of the last (up to 20) training episodes.
    pub recent_return: Option<f64>,
    /// The final checkpoint.
    pub final_checkpoint: PathBuf,
    /// Final evaluation per robot.
    pub eval: Vec<RobotEval>,
}

/// The evaluation of a policy on one robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotEval {
    /// Robot name as given.
    pub robot: String,
    /// The figures (reward terms in `robocraft_env::fall_recovery::RewardTerms::KEYS` order).
    pub summary: EvalSummary,
}

/// The progress bar of a run of `total` env steps, at `done` (hidden
/// unless `progress`).
pub(crate) fn steps_bar(total: u64, done: u64, progress: bool) -> Result<indicatif::ProgressBar> {
    let bar = if progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}",
        )
        .map_err(|e| AgentError::Other(e.to_string()))?
        .progress_chars("=> "),
    );
    bar.set_position(done);
    Ok(bar)
}

/// The line that takes the hidden progress bar's place (output redirected
/// to a log, CI, a cluster job): where the run stands, and for how long it
/// has run this session.
pub(crate) fn print_step_line(env_steps: u64, total_steps: u64, msg: &str, start: Instant) {
    println!(
        "step {env_steps}/{total_steps}: {msg} ({:.0} s)",
        start.elapsed().as_secs_f64()
    );
}

/// The task a run trains on and its vector env: `env`, observing as the
/// checkpoint the run starts from (`start`) was trained to unless
/// `allow_mismatch` lets the config say otherwise, over the compiled
/// `robots` (`(num_envs, env_threads)`: envs and worker threads).
pub(crate) fn open_envs(
    env: &FallRecoveryConfig,
    start: Option<&Path>,
    allow_mismatch: bool,
    robots: &[String],
    (num_envs, env_threads): (usize, usize),
) -> Result<(
    FallRecoveryConfig,
    Vec<Arc<CompiledRobot>>,
    VectorEnv<FallRecoveryEnv>,
)> {
    let mut env_config = env.clone();
    if let Some(start) = start {
        crate::run::task_check::resolve_observation(&mut env_config, start, allow_mismatch)?;
    }
    let pool = robots::compile_pool(robots)?;
    let envs = VectorEnv::fall_recovery(&pool, &env_config, num_envs, env_threads)?;
    Ok((env_config, pool, envs))
}

/// Writes checkpoint `step_<at>` under `ckpt_root` and names it in
/// `latest`: the events first, so that every scalar up to this step is on
/// disk before the checkpoint a resume starts after exists; then the run's
/// config (`config_toml`), the trainer's files (`save`) and the CPU time
/// spent so far. Returns the checkpoint's folder.
pub(crate) fn write_checkpoint(
    ckpt_root: &Path,
    at: u64,
    events: &SharedWriter,
    config_toml: &str,
    meter: &CpuMeter,
    save: impl FnOnce(&Path) -> Result<()>,
) -> Result<PathBuf> {
    let name = format!("step_{at:010}");
    let dir = ckpt_root.join(&name);
    events.flush_now()?;
    robocraft_fsutil::write_atomic(dir.join(CHECKPOINT_CONFIG), config_toml.as_bytes())?;
    save(&dir)?;
    meter.spent().save(&dir)?;
    robocraft_fsutil::write_atomic(ckpt_root.join("latest"), name.as_bytes())?;
    Ok(dir)
}

/// The checkpoint a run folder resumes from, and how it was chosen.
pub(crate) struct ResumePoint {
    pub(crate) dir: PathBuf,
    /// The env step it was saved at.
    pub(crate) step: u64,
    /// A line for the user: which checkpoint, and why that one.
    pub(crate) note: String,
}

/// The step of a checkpoint folder name `step_<N>`.
fn checkpoint_step(name: &str) -> Option<u64> {
    name.strip_prefix("step_")?.parse().ok()
}

/// The newest checkpoint of `run_dir` that verifies as a complete resume
/// state (`verify`: [`checkpoint::verify_trainer_checkpoint`], or PPO's), whatever
/// `checkpoints/latest` says (it is only a pointer, and a kill can leave it
/// missing, dangling or one behind). `None` when the run has no checkpoint
/// folder yet; an error, never a silent restart, when it has checkpoints
/// but none can be resumed from.
pub(crate) fn find_resume_point(
    run_dir: &Path,
    verify: fn(&Path) -> Result<u64>,
) -> Result<Option<ResumePoint>> {
    let root = run_dir.join("checkpoints");
    if !root.is_dir() {
        return Ok(None);
    }
    let mut steps: Vec<(u64, PathBuf)> = std::fs::read_dir(&root)
        .map_err(|e| AgentError::io(&root, e))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .filter_map(|e| Some((checkpoint_step(e.file_name().to_str()?)?, e.path())))
        .collect();
    if steps.is_empty() {
        return Ok(None);
    }
    steps.sort_by_key(|s| std::cmp::Reverse(s.0));
    let latest_file = root.join("latest");
    let latest = std::fs::read_to_string(&latest_file)
        .ok()
        .map(|n| n.trim().to_string());
    let mut rejected = Vec::new();
    let mut seen_state = false;
    for (step, dir) in &steps {
        match verify(dir) {
            Ok(saved) if saved == *step => {
                let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
                let why = match &latest {
                    Some(l) if l == name => "named in checkpoints/latest".to_string(),
                    Some(l) => format!(
                        "the newest complete one; checkpoints/latest names '{l}'{}",
                        if root.join(l).is_dir() {
                            ""
                        } else {
                            ", which does not exist"
                        }
                    ),
                    None => "the newest complete one; checkpoints/latest is missing".into(),
                };
                let mut note = format!("resuming from {} at step {step} ({why})", dir.display());
                if !rejected.is_empty() {
                    note.push_str(&format!("; newer but incomplete: {}", rejected.join("; ")));
                }
                return Ok(Some(ResumePoint {
                    dir: dir.clone(),
                    step: *step,
                    note,
                }));
            }
            Ok(saved) => rejected.push(format!(
                "{} records step {saved}, not {step}",
                dir.display()
            )),
            // Older ones that never had a state say the same: name a few.
            Err(_) if rejected.len() >= 3 => {}
            Err(e) => rejected.push(e.to_string()),
        }
        // Older checkpoints keep only their networks: the first one without
        // a trainer state below one that had it ends the search (it says why
        // below). The newest may lack it because it was cut short while
        // being saved (a kill, a full disk): the search goes on below it.
        if !dir.join("trainer.json").is_file() && seen_state {
            break;
        }
        seen_state |= dir.join("trainer.json").is_file();
    }
    Err(AgentError::Other(format!(
        "{} holds {} checkpoint(s) but none with a complete resume state ({}): refusing to start \
         the run over. Restore the newest checkpoint's trainer.json and replay.safetensors; \
         where only the replay buffer is lost, `robocraft train --refill-buffer STEPS` resumes \
         with a buffer the policy refills (not exactly); or train into a new folder (a \
         checkpoint's networks can seed one with init_from)",
        root.display(),
        steps.len(),
        rejected.join("; ")
    )))
}

/// A continued stage keeps the checkpoint's agent (but for the learning
/// rate, already applied) and trainer: settings that say otherwise would be
/// silently ignored, so they are an error.
fn check_continued_settings<E: robocraft_env::Env + 'static>(
    trainer: &Trainer<E>,
    config: &TrainConfig,
    dir: &Path,
) -> Result<()> {
    let mut theirs = trainer.agent().config().clone();
    theirs.threads = config.agent.threads;
    let differs = if theirs != config.agent {
        Some(("agent", "agent.json"))
    } else if trainer.config() != &config.trainer {
        Some(("trainer", "trainer.json"))
    } else {
        None
    };
    match differs {
        None => Ok(()),
        Some((section, file)) => Err(AgentError::Config {
            path: dir.join(file),
            message: format!(
                "continue_from keeps the checkpoint's [{section}] settings, but the config's [{section}] \
                 section differs; copy the checkpoint's settings into the config"
            ),
        }),
    }
}

/// The settings that differ between two configs, as dotted paths with
/// both values (`env.episode_seconds: 5 in the run, 10 now`).
pub(crate) fn differing_settings(
    saved: &toml::Value,
    new: &toml::Value,
    prefix: &str,
    out: &mut Vec<String>,
) {
    match (saved, new) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => differing_settings(x, y, &path, out),
                    (Some(x), None) => out.push(format!("{path}: {x} in the run, unset now")),
                    (None, Some(y)) => out.push(format!("{path}: unset in the run, {y} now")),
                    (None, None) => {}
                }
            }
        }
        (a, b) if a != b => out.push(format!("{prefix}: {a} in the run, {b} now")),
        _ => {}
    }
}

/// What the run-folder set-up (resume checks, `config.toml`) needs of a
/// run's config: [`TrainConfig`] and PPO's.
pub(crate) trait RunConfig: Clone + Serialize + Sized {
    /// Reads the config from a TOML file.
    fn load(path: &Path) -> Result<Self>;
    /// The config as TOML.
    fn to_toml(&self) -> Result<String>;
    /// Env steps the run trains for.
    fn total_steps(&self) -> u64;
    /// Blanks the settings a resume may change (`total_steps`,
    /// `cpu_budget_minutes`, and whatever else the run type allows), so
    /// that what is left must be equal for a folder to resume.
    fn clear_resumable(&mut self);
}

impl RunConfig for TrainConfig {
    fn load(path: &Path) -> Result<Self> {
        TrainConfig::load(path)
    }

    fn to_toml(&self) -> Result<String> {
        TrainConfig::to_toml(self)
    }

    fn total_steps(&self) -> u64 {
        self.total_steps
    }

    fn clear_resumable(&mut self) {
        self.total_steps = 0;
        self.cpu_budget_minutes = None;
        self.agent.threads = 0;
    }
}

/// The settings (but those [`RunConfig::clear_resumable`] blanks) that
/// differ between two configs; empty when they are the same run.
fn config_differences<C: RunConfig>(saved: &C, new: &C) -> Vec<String> {
    let strip = |c: &C| {
        let mut c = c.clone();
        c.clear_resumable();
        toml::Value::try_from(&c).ok()
    };
    let (a, b) = (strip(saved), strip(new));
    let mut differing = Vec::new();
    if a != b {
        if let (Some(a), Some(b)) = (&a, &b) {
            differing_settings(a, b, "", &mut differing);
        }
        if differing.is_empty() {
            differing.push("the config".into());
        }
    }
    differing
}

/// Takes `run_dir`'s lock (a folder has one writer), saying so on stderr
/// where a process that ended without releasing it left it behind.
pub(crate) fn lock_run_folder(run_dir: &Path) -> Result<robocraft_fsutil::RunLock> {
    let lock = robocraft_fsutil::RunLock::acquire(run_dir)?;
    if let Some(pid) = lock.stale_holder() {
        eprintln!(
            "note: {} was left by process {pid}, which ended without releasing it (a crash or a kill); taking it over",
            lock.path().display()
        );
    }
    Ok(lock)
}

/// The checks a run folder makes before it (re)writes `config.toml` from
/// `config`, then the write. Resuming from `resume`, the folder's
/// `config.toml` must still be there, unedited since that checkpoint (its
/// copy [`CHECKPOINT_CONFIG`]), and the checkpoint's step must not be past
/// `total_steps`; a `config.toml` already there must equal `config` but
/// for the settings a resume may change. The error names every differing
/// setting with both values.
pub(crate) fn check_and_write_config<C: RunConfig>(
    config: &C,
    run_dir: &Path,
    resume: Option<&ResumePoint>,
) -> Result<()> {
    let config_path = run_dir.join("config.toml");
    if let Some(point) = resume {
        if !config_path.is_file() {
            return Err(AgentError::Config {
                path: config_path.clone(),
                message: format!(
                    "the run's config.toml was deleted, so its checkpoint {} cannot be checked \
                     against the settings it was trained with; restore it (a copy is in {}) or \
                     train into a new folder",
                    point.dir.display(),
                    point.dir.join(CHECKPOINT_CONFIG).display()
                ),
            });
        }
        let recorded = point.dir.join(CHECKPOINT_CONFIG);
        if recorded.is_file() {
            let at_checkpoint = C::load(&recorded)?;
            let on_disk = C::load(&config_path)?;
            let edited = config_differences(&at_checkpoint, &on_disk);
            if !edited.is_empty() {
                return Err(AgentError::Config {
                    path: config_path.clone(),
                    message: format!(
                        "the file was edited after checkpoint {} was saved ({}; 'in the run' is \
                         the checkpoint's copy {}): restore the run's settings or train into a \
                         new folder",
                        point.dir.display(),
                        edited.join("; "),
                        recorded.display()
                    ),
                });
            }
        }
        if point.step > config.total_steps() {
            return Err(AgentError::setting(
                "total_steps",
                config.total_steps(),
                format!(
                    "the run in {} is already at step {}: a resume may keep or raise total_steps, not lower it",
                    run_dir.display(),
                    point.step
                ),
            ));
        }
    }
    if config_path.is_file() {
        let differing = config_differences(&C::load(&config_path)?, config);
        if !differing.is_empty() {
            return Err(AgentError::Config {
                path: config_path,
                message: format!(
                    "this folder holds a run with other settings ({}); resume it with its own config \
                     (only total_steps and cpu_budget_minutes may change) or train into a new folder",
                    differing.join("; ")
                ),
            });
        }
    }
    robocraft_fsutil::write_atomic(&config_path, config.to_toml()?.as_bytes())?;
    Ok(())
}

/// The copy of the run's config each checkpoint keeps: a resume checks
/// `config.toml` against it, so an edited `config.toml` cannot mix
/// settings into a run.
pub(crate) const CHECKPOINT_CONFIG: &str = "run_config.toml";

/// With a CPU budget, the loop looks at the meter after at most this many
/// env steps (a few seconds of training at the paper's settings).
const BUDGET_CHECK_STEPS: u64 = 512;

/// Trains (or resumes training) into `run_dir` (see the module docs).
/// `progress` shows an indicatif bar with steps/s and the latest return.
///
/// The folder has one writer: a second `train` (or anything else taking
/// the folder's [`robocraft_fsutil::RunLock`]) on it fails at once,
/// naming the holder's pid. A folder with checkpoints resumes from the
/// newest complete one (see the run's stderr line saying which), never
/// starts over; its `config.toml` must still be there, unedited since that
/// checkpoint, and equal to `config` but for `total_steps`.
pub fn train(config: &TrainConfig, run_dir: &Path, progress: bool) -> Result<TrainSummary> {
    train_with(
        config,
        run_dir,
        &TrainOptions {
            progress,
            ..TrainOptions::default()
        },
    )
}

/// How [`train_with`] runs, beside the run's settings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainOptions {
    /// Show an indicatif bar (plain lines when output is redirected).
    pub progress: bool,
    /// Where the newest checkpoint's replay buffer is missing or damaged,
    /// resume from it anyway with an empty buffer that the policy refills
    /// for this many env steps before updates go on (not an exact resume;
    /// see [`Trainer::resume_refilling`]). Without it such a folder is an
    /// error, and with an intact buffer it changes nothing.
    pub refill_buffer: Option<u64>,
}

/// [`train`] with [`TrainOptions`].
pub fn train_with(
    config: &TrainConfig,
    run_dir: &Path,
    options: &TrainOptions,
) -> Result<TrainSummary> {
    let progress = options.progress;
    config.validate()?;
    if options.refill_buffer == Some(0) {
        return Err(AgentError::setting(
            "refill_buffer",
            0,
            "must be at least 1 env step (the buffer needs a batch before updates)",
        ));
    }
    let _lock = lock_run_folder(run_dir)?;
    let mut refill = None;
    let resume = match find_resume_point(run_dir, checkpoint::verify_trainer_checkpoint) {
        Ok(point) => point,
        Err(exact) => match options.refill_buffer {
            Some(steps) => {
                let point =
                    find_resume_point(run_dir, checkpoint::verify_trainer_checkpoint_but_buffer)
                        .map_err(|_| exact)?;
                if let Some(p) = &point {
                    eprintln!(
                        "note: the replay buffer of {} is missing or damaged: resuming without it \
                         (not exactly); the policy refills it for {steps} env steps before updates go on",
                        p.dir.display()
                    );
                }
                refill = Some(steps);
                point
            }
            None => return Err(exact),
        },
    };
    check_and_write_config(config, run_dir, resume.as_ref())?;
    let resume_from = resume.as_ref().map(|p| p.dir.clone());
    if let Some(point) = &resume {
        eprintln!("{}", point.note);
    }

    // A run from a checkpoint observes as the checkpoint was trained to,
    // unless the config says otherwise (and may).
    let (env_config, pool, envs) = open_envs(
        &config.env,
        config
            .init_from
            .as_ref()
            .or(config.continue_from.as_ref())
            .map(PathBuf::as_path),
        config.allow_observation_mismatch,
        &config.robots,
        (config.num_envs, config.env_threads),
    )?;
    let mut trainer = match (&resume_from, &config.continue_from) {
        (Some(dir), _) => match refill {
            Some(steps) => Trainer::resume_refilling(dir, envs, Some(config.agent.threads), steps)?,
            None => Trainer::resume(dir, envs, Some(config.agent.threads))?,
        },
        (None, Some(dir)) => {
            let mut trainer = Trainer::resume(dir, envs, Some(config.agent.threads))?;
            trainer.agent_mut().set_lr(config.agent.lr);
            check_continued_settings(&trainer, config, dir)?;
            trainer
        }
        (None, None) => {
            let space = envs.action_space().clone();
            let mut agent = Agent::new(
                config.agent.clone(),
                envs.observation_space().dim(),
                space.low.clone(),
                space.high.clone(),
            )?;
            if let Some(init) = &config.init_from {
                checkpoint::load_into(&mut agent, init, Restore::Weights)?;
            }
            Trainer::new(agent, envs, config.trainer.clone())?
        }
    };
    trainer
        .agent_mut()
        .set_task(Some(crate::algorithm::task::TaskRecord::of(&env_config)));
    let resumed_from = resume_from.as_ref().map(|_| trainer.env_steps());
    // The killed session's records past the resumed step are written again
    // by this one: drop them (and a record the kill cut short), so the
    // folder's event stream is what an uninterrupted run writes.
    tensorboard::truncate_after(run_dir, trainer.env_steps())?;
    let events = SharedWriter::new(EventWriter::create(run_dir)?);
    trainer.set_logger(Some(Box::new(events.clone())));

    let bar = steps_bar(config.total_steps, trainer.env_steps(), progress)?;
    // Warnings (critics leaving their value range) print above the bar.
    let warn_bar = bar.clone();
    trainer.set_warning_hook(Some(Box::new(move |m: &str| {
        warn_bar.suspend(|| eprintln!("warning: {m}"))
    })));

    let mut episode_log = EpisodeLog::open(
        &run_dir.join("episodes.csv"),
        trainer.env_steps(),
        &config.robots,
    )?;

    let start = Instant::now();
    let start_steps = trainer.env_steps();
    let ckpt_root = run_dir.join("checkpoints");
    let mut previous_full = resume_from.clone();
    let mut last_draw = Instant::now();
    // With output redirected (a log, CI, a cluster job) the bar is hidden:
    // a plain line every half minute takes its place.
    let plain = progress && bar.is_hidden();
    let mut last_line = Instant::now();
    let meter = CpuMeter::resuming(resume_from.as_deref(), config.cpu_budget_minutes)?;
    let mut out_of_budget = meter.exhausted();
    while trainer.env_steps() < config.total_steps && !out_of_budget {
        let next_ckpt =
            (trainer.env_steps() / config.checkpoint_every + 1) * config.checkpoint_every;
        let mut chunk = next_ckpt.min(config.total_steps) - trainer.env_steps();
        if config.cpu_budget_minutes.is_some() {
            // Look at the meter every few vector steps, not only at checkpoints.
            chunk = chunk.min(BUDGET_CHECK_STEPS);
        }
        trainer.run_steps(chunk, &mut |p| {
            if last_draw.elapsed().as_secs_f64() > 0.2 || p.env_steps >= p.target {
                last_draw = Instant::now();
                bar.set_position(p.env_steps);
                let ret = p
                    .last_return
                    .map(|r| format!("{r:.1}"))
                    .unwrap_or_else(|| "-".into());
                let mean = p
                    .mean_return
                    .map(|r| format!("{r:.1}"))
                    .unwrap_or_else(|| "-".into());
                let msg = format!(
                    "{:.0} steps/s  return {ret} (mean of 20: {mean})  updates {}",
                    p.steps_per_second, p.updates
                );
                // A line at the run's end, not at every chunk's (a budget makes chunks short).
                let done = p.env_steps >= config.total_steps;
                if plain && (last_line.elapsed().as_secs_f64() > 30.0 || done) {
                    last_line = Instant::now();
                    print_step_line(p.env_steps, config.total_steps, &msg, start);
                }
                bar.set_message(msg);
            }
        })?;
        let episodes = trainer.take_episodes();
        let at = trainer.env_steps();
        episode_log.record(&episodes, at, |tag, step, v| {
            trainer.log_scalar(tag, step, v)
        })?;
        // Read once: the checkpoint and the loop's end must agree.
        out_of_budget = meter.exhausted();
        if at % config.checkpoint_every == 0 || at >= config.total_steps || out_of_budget {
            let dir =
                write_checkpoint(&ckpt_root, at, &events, &config.to_toml()?, &meter, |dir| {
                    trainer.save(dir, true)
                })?;
            // Older checkpoints keep their networks but not the (large) resume state.
            if let Some(prev) = previous_full.replace(dir.clone())
                && prev != dir
            {
                let _ = std::fs::remove_file(prev.join("replay.safetensors"));
                let _ = std::fs::remove_file(prev.join("trainer.json"));
            }
        }
    }
    bar.finish_and_clear();

    let spent = meter.spent();
    let stopped_by_budget = trainer.env_steps() < config.total_steps;
    if stopped_by_budget {
        meter.note_stop(trainer.env_steps(), config.total_steps);
    }
    let totals = TrainerTotals {
        spent,
        stopped_by_budget,
        env_steps: trainer.env_steps(),
        updates: trainer.agent().n_updates(),
        episodes: trainer.state().episodes,
        recent: mean_recent(&trainer),
    };
    let final_dir = run_dir.join("final");
    checkpoint::save_agent(trainer.agent(), &final_dir)?;
    let mut eval = Vec::new();
    if config.eval_episodes > 0 {
        let policy = PolicyHandle::from_agent(trainer.agent(), 0);
        let (_, mut envs, _) = trainer.into_parts();
        let mut seen = std::collections::HashSet::new();
        for (name, robot) in config.robots.iter().zip(&pool) {
            if !seen.insert(name) {
                continue; // a repeated name weights training, not the evaluation
            }
            let summary = evaluate_on_robot(
                &policy,
                robot.clone(),
                config.eval_episodes,
                config.eval_seed,
                &mut envs,
                &env_config,
            )?;
            eval.push(RobotEval {
                robot: name.clone(),
                summary,
            });
        }
        let json =
            serde_json::to_string_pretty(&eval).map_err(|e| AgentError::Other(e.to_string()))?;
        robocraft_fsutil::write_atomic(run_dir.join("eval.json"), json.as_bytes())?;
    }
    Ok(summary_of(
        run_dir,
        start,
        start_steps,
        resumed_from,
        final_dir,
        eval,
        totals,
    ))
}

/// Totals taken from the trainer before it is taken apart.
struct TrainerTotals {
    spent: Spent,
    stopped_by_budget: bool,
    env_steps: u64,
    updates: u64,
    episodes: u64,
    recent: Option<f64>,
}

fn mean_recent<E: robocraft_env::Env + 'static>(t: &Trainer<E>) -> Option<f64> {
    let r = &t.state().recent;
    (!r.is_empty()).then(|| r.iter().map(|e| e.ret).sum::<f64>() / r.len() as f64)
}

#[allow(
    clippy::too_many_arguments,
    reason = "the summary's fields, each computed by a different stage of the run"
)]
fn summary_of(
    run_dir: &Path,
    start: Instant,
    start_steps: u64,
    resumed_from: Option<u64>,
    final_checkpoint: PathBuf,
    eval: Vec<RobotEval>,
    t: TrainerTotals,
) -> TrainSummary {
    let wall = start.elapsed().as_secs_f64();
    TrainSummary {
        run_dir: run_dir.into(),
        env_steps: t.env_steps,
        updates: t.updates,
        episodes: t.episodes,
        resumed_from,
        wall_seconds: wall,
        steps_per_second: (t.env_steps.saturating_sub(start_steps)) as f64 / wall.max(1e-9),
        spent: t.spent,
        stopped_by_budget: t.stopped_by_budget,
        recent_return: t.recent,
        final_checkpoint,
        eval,
    }
}

/// A run's `robots` setting names at least one robot.
pub(crate) fn require_robots(robots: &[String]) -> Result<()> {
    if robots.is_empty() {
        return Err(AgentError::setting(
            "robots",
            "[]",
            "must name at least one robot",
        ));
    }
    Ok(())
}
