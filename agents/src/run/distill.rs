//! Distillation: any actor (a checkpoint of ours, or an imported ONNX
//! policy saved as one) into our CrossQ agent's architecture, behind
//! `robocraft distill`.
//!
//! DAgger (Ross et al., 2011) on the fall-recovery task: in round i each
//! episode is driven by the teacher with probability βᵢ = β₀·decayⁱ and by
//! the student otherwise; every visited state is labelled with the
//! teacher's deterministic action (a robot may have a teacher of its own,
//! `robot_teachers`, and another for the falls that leave it face down,
//! `front_teachers`), seen under the teacher's own
//! observation convention ([`FallRecoveryEnv::observation_as`]), and
//! aggregated into one dataset; then the student's actor takes
//! `updates_per_round` Adam steps of behaviour cloning on minibatches of
//! it ([`Agent::imitate`]). The student observes under its own convention,
//! so a teacher trained with the delayed convention yields a student for
//! the reference one. After the rounds, a critic warm-up with the actor
//! frozen ([`Agent::set_actor_frozen`]) fits the critics to the student, so
//! that the result finetunes like any of our checkpoints.
//!
//! A distillation is a folder:
//! - `config.toml`: the [`DistillConfig`];
//! - `events.out.tfevents.*`: TensorBoard scalars per round
//!   (`distill/imitation_loss`, `distill/beta`, `distill/dataset`,
//!   `distill/student_success/<robot>`: get-ups of the episodes the student
//!   drove);
//! - `checkpoints/round_<N>/`: after each round, the student (full agent
//!   state), the dataset and `distill.json` (the round reached, the
//!   sampling generator), written beside and renamed into place; a killed
//!   run resumes from the newest and repeats none of it (each round resets
//!   its envs from seeds of its own, so a resumed round is the same round);
//! - `final/`: the student after the critic warm-up; `eval.json`: its
//!   evaluation per robot.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::algorithm::agent::Agent;
use crate::algorithm::config::AgentConfig;
use crate::algorithm::policy::PolicyHandle;
use crate::algorithm::replay::{Batch, ReplayBuffer};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::run::checkpoint;
use crate::run::critic_refit::{CriticRefit, refit_critics};
use crate::run::limits;
use crate::run::policy_checkpoint::load_policy;
use crate::run::run_folder::RobotEval;
use crate::run::task_check::fall_recovery_observation;
use crate::run::tensorboard::EventWriter;
use robocraft_env::fall_recovery::{
    FallCache, FallRecoveryConfig, FallRecoveryEnv, ObservationConvention,
};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{Env, robots};

/// Every setting of a distillation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DistillConfig {
    /// The teacher: a checkpoint folder (an ONNX policy is imported into
    /// one first, `robocraft import-policy`).
    pub teacher: PathBuf,
    /// The teacher's observation convention; unset, its checkpoint's.
    pub teacher_observation: Option<ObservationConvention>,
    /// Other teachers for some robots (robot name as in `robots` →
    /// checkpoint folder), each observed under its checkpoint's
    /// convention: a student can learn each design from the policy best on
    /// it.
    pub robot_teachers: std::collections::BTreeMap<String, PathBuf>,
    /// Teachers for a robot's episodes that start face down (trunk pitch
    /// above 0 at the reset), overriding the robot's teacher there: one
    /// policy may get a design up from its front, another from its back.
    pub front_teachers: std::collections::BTreeMap<String, PathBuf>,
    /// Robots (bundled names, `uhg:<name>` or profile paths).
    pub robots: Vec<String>,
    /// Envs stepped together (one batched forward per step).
    pub num_envs: usize,
    /// DAgger rounds.
    pub rounds: usize,
    /// Env steps per round (all envs together).
    pub steps_per_round: usize,
    /// Imitation updates after each round.
    pub updates_per_round: usize,
    /// Minibatch rows of an imitation update.
    pub batch_size: usize,
    /// Share of episodes the teacher drives in round 0 (β₀).
    pub beta0: f64,
    /// β's factor per round.
    pub beta_decay: f64,
    /// Labelled states kept (the oldest are dropped first).
    pub dataset_size: usize,
    /// Start the student from the teacher's networks when they have the
    /// student's architecture (a convention change starts close).
    pub init_from_teacher: bool,
    /// Start the student from this checkpoint's networks instead (a second
    /// stage of distillation with other teachers); takes precedence over
    /// `init_from_teacher`.
    pub init_from: Option<PathBuf>,
    /// Env steps of the critic warm-up with the actor frozen (0: none).
    pub critic_warmup_steps: u64,
    /// Evaluation episodes per robot at the end (0: none).
    pub eval_episodes: usize,
    /// Seed of the evaluation falls.
    pub eval_seed: u64,
    /// Seed of the run.
    pub seed: u64,
    /// The student's agent (its `lr` is the imitation's learning rate).
    pub student: AgentConfig,
    /// The task; `observation` is the student's convention (unset: reference).
    pub env: FallRecoveryConfig,
}

impl Default for DistillConfig {
    fn default() -> Self {
        Self {
            teacher: PathBuf::new(),
            teacher_observation: None,
            robot_teachers: Default::default(),
            front_teachers: Default::default(),
            robots: robocraft_env::robots::PAPER_ROBOTS
                .iter()
                .map(|s| s.to_string())
                .collect(),
            num_envs: 8,
            rounds: 30,
            steps_per_round: 8000,
            updates_per_round: 2000,
            batch_size: 256,
            beta0: 0.5,
            beta_decay: 0.8,
            dataset_size: 400_000,
            init_from_teacher: true,
            init_from: None,
            critic_warmup_steps: 20_000,
            eval_episodes: 10,
            eval_seed: 0,
            seed: 0,
            student: AgentConfig {
                lr: 3e-4,
                ..AgentConfig::crossq()
            },
            env: FallRecoveryConfig::default(),
        }
    }
}

impl DistillConfig {
    /// Reads a TOML file (missing fields keep their defaults).
    pub fn load(path: &Path) -> Result<Self> {
        crate::algorithm::config::load_toml(path)
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        crate::run::run_folder::require_robots(&self.robots)?;
        AgentError::require_counts(&[
            ("num_envs", self.num_envs as u64),
            ("rounds", self.rounds as u64),
            ("steps_per_round", self.steps_per_round as u64),
            ("batch_size", self.batch_size as u64),
            ("dataset_size", self.dataset_size as u64),
        ])?;
        use crate::run::limits::{MAX_ENVS, MAX_EPISODES, MAX_TRANSITIONS, require_in_range};
        require_in_range(&[
            ("num_envs", self.num_envs as u64, MAX_ENVS),
            ("dataset_size", self.dataset_size as u64, MAX_TRANSITIONS),
            (
                "batch_size",
                self.batch_size as u64,
                self.dataset_size as u64,
            ),
        ])?;
        if self.critic_warmup_steps > 0 {
            require_in_range(&[(
                "critic_warmup_steps",
                self.critic_warmup_steps,
                MAX_TRANSITIONS,
            )])?;
        }
        if self.eval_episodes > 0 {
            require_in_range(&[("eval_episodes", self.eval_episodes as u64, MAX_EPISODES)])?;
        }
        for (name, map) in [
            ("robot_teachers", &self.robot_teachers),
            ("front_teachers", &self.front_teachers),
        ] {
            if let Some(unknown) = map.keys().find(|k| !self.robots.contains(k)) {
                return Err(AgentError::setting(
                    name,
                    unknown,
                    "names a robot that is not in `robots`",
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.beta0) {
            return Err(AgentError::setting(
                "beta0",
                self.beta0,
                "must be in [0, 1]",
            ));
        }
        if !(0.0..=1.0).contains(&self.beta_decay) {
            return Err(AgentError::setting(
                "beta_decay",
                self.beta_decay,
                "must be in [0, 1]",
            ));
        }
        self.student.validate("student")?;
        self.env.validate()?;
        Ok(())
    }

    /// β of round `round`.
    pub fn beta(&self, round: usize) -> f64 {
        self.beta0 * self.beta_decay.powi(round as i32)
    }
}

/// What a round left behind (`distill.json` of its checkpoint).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DistillState {
    /// Rounds done.
    rounds_done: usize,
    /// The minibatch generator.
    rng: ChaCha8Rng,
    /// Mean imitation loss of each round done.
    losses: Vec<f32>,
}

/// What a distillation reports at its end.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DistillSummary {
    /// Mean imitation loss of the first and the last round.
    pub first_loss: f32,
    /// See `first_loss`.
    pub last_loss: f32,
    /// The final student.
    pub final_checkpoint: PathBuf,
    /// Its evaluation per robot.
    pub eval: Vec<RobotEval>,
}

/// Per-robot get-ups of the episodes one driver finished.
struct Tally {
    episodes: Vec<u32>,
    successes: Vec<u32>,
}

fn to_unit(actions: &[f32], low: &[f32], high: &[f32]) -> Vec<f32> {
    let a = low.len();
    actions
        .iter()
        .enumerate()
        .map(|(i, v)| (2.0 * (v - low[i % a]) / (high[i % a] - low[i % a]) - 1.0).clamp(-1.0, 1.0))
        .collect()
}

/// Runs (or resumes) a distillation into `dir` (see the module docs).
pub fn distill(config: &DistillConfig, dir: &Path, progress: bool) -> Result<DistillSummary> {
    config.validate()?;
    std::fs::create_dir_all(dir).map_err(|e| AgentError::io(dir, e))?;
    // One writer per folder: two distillations in one folder would write
    // each other's rounds.
    let _lock = robocraft_fsutil::RunLock::acquire(dir)?;
    let config_path = dir.join("config.toml");
    let text = toml::to_string_pretty(config)
        .map_err(|e| AgentError::Other(format!("writing the config as TOML: {e}")))?;
    let ckpt_root = dir.join("checkpoints");
    let latest_path = ckpt_root.join("latest");
    let rounds_there = rounds_in(&ckpt_root);
    if !latest_path.is_file() && !rounds_there.is_empty() {
        return Err(AgentError::checkpoint(
            &latest_path,
            format!(
                "is missing, but the folder holds rounds ({}): this would restart from round 0 \
                 over them; restore it (its one line names the newest complete round, e.g. {}), \
                 or distil into a new folder",
                list_rounds(&rounds_there),
                rounds_there.last().map_or("round_0000", String::as_str)
            ),
        ));
    }
    if !config_path.is_file() && !rounds_there.is_empty() {
        return Err(AgentError::Config {
            path: config_path,
            message: format!(
                "is missing, but {} holds rounds ({}): a distillation resumes only under the \
                 settings it started with; restore the file, or distil into a new folder",
                ckpt_root.display(),
                list_rounds(&rounds_there)
            ),
        });
    }
    if config_path.is_file() {
        // Only the number of rounds may change (grow) between sessions.
        let saved = DistillConfig::load(&config_path)?;
        let same = DistillConfig {
            rounds: config.rounds,
            ..saved.clone()
        };
        if same != *config {
            return Err(AgentError::Config {
                path: config_path,
                message: "this folder holds a distillation with other settings (only `rounds` may \
                          change); resume it with its own config or distil into a new folder"
                    .into(),
            });
        }
    }
    robocraft_fsutil::write_atomic(&config_path, text.as_bytes())?;

    // Teacher 0 is the default one; a robot with a teacher of its own uses that.
    let mut teachers: Vec<(PolicyHandle, ObservationConvention)> = Vec::new();
    let mut load_teacher = |dir: &Path, conv: Option<ObservationConvention>| -> Result<usize> {
        let trained = fall_recovery_observation(dir)?;
        let policy = load_policy(dir)?;
        let conv = conv.unwrap_or(trained);
        teachers.push((policy, conv));
        Ok(teachers.len() - 1)
    };
    load_teacher(&config.teacher, config.teacher_observation)?;
    // Per robot: (the teacher of its episodes, the one of those face down).
    let mut teacher_of_robot: Vec<(usize, usize)> = Vec::new();
    for name in &config.robots {
        let any = match config.robot_teachers.get(name) {
            Some(dir) => load_teacher(dir, None)?,
            None => 0,
        };
        let front = match config.front_teachers.get(name) {
            Some(dir) => load_teacher(dir, None)?,
            None => any,
        };
        teacher_of_robot.push((any, front));
    }
    // Which teacher labels an episode, from its reset: its robot's (the
    // pool's draw) and the side it lies on.
    let pitch = robocraft_env::fall_recovery::observation::RPY.start + 1;
    let teacher_of_episode = |obs: &[f32], info: &robocraft_env::Info| {
        let robot = info.get("robot_index").map_or(0, |r| r as usize);
        let (any, front) = teacher_of_robot[robot];
        if obs[pitch] > 0.0 { front } else { any }
    };
    let student_conv = config.env.observation_convention();
    let mut env_config = config.env.clone();
    env_config.observation = Some(student_conv);
    let pool = robots::compile_pool(&config.robots)?;
    let mut envs =
        FallRecoveryEnv::sharing_falls(&pool, &env_config, config.num_envs, &FallCache::new())?;
    let space = envs[0].action_space().clone();
    let obs_dim = envs[0].observation_space().dim();
    // Both buffers checked against the machine before the first round, not
    // when the warm-up comes after hours of rounds.
    let memory = |name: &str, n: u64| limits::check_buffer_memory(name, n, obs_dim, space.dim());
    memory("dataset_size", config.dataset_size as u64)?;
    if config.critic_warmup_steps > 0 {
        memory("critic_warmup_steps", config.critic_warmup_steps.max(1024))?;
    }

    // The student, the dataset and the sampling generator: from the newest
    // round's checkpoint, else fresh.
    let latest = match std::fs::read_to_string(&latest_path) {
        Ok(n) => {
            let name = n.trim();
            if !rounds_there.iter().any(|r| r == name) {
                return Err(AgentError::checkpoint(
                    &latest_path,
                    format!(
                        "names '{name}', which is not a complete round of this folder (rounds: \
                         {}); restore it",
                        list_rounds(&rounds_there)
                    ),
                ));
            }
            Some(ckpt_root.join(name))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(AgentError::io(&latest_path, e)),
    };
    let (mut student, mut dataset, mut state) = match &latest {
        Some(at) => {
            // Sealed: a round's state is resumed only as this program wrote it.
            let state: DistillState = robocraft_fsutil::read_json_sealed(at.join("distill.json"))?;
            let student = checkpoint::load_agent(at, Some(config.student.threads))?;
            let dataset = checkpoint::load_dataset(at, obs_dim, space.dim())?;
            (student, dataset, state)
        }
        None => {
            let mut student = Agent::new(
                config.student.clone(),
                obs_dim,
                space.low.clone(),
                space.high.clone(),
            )?;
            if let Some(init) = &config.init_from {
                checkpoint::load_into(&mut student, init, checkpoint::Restore::Weights)?;
                student.set_lr(config.student.lr);
            } else if config.init_from_teacher
                && checkpoint::load_into(
                    &mut student,
                    &config.teacher,
                    checkpoint::Restore::Weights,
                )
                .is_ok()
            {
                // Same architecture: start from the teacher; the lr is ours.
                student.set_lr(config.student.lr);
            }
            let dataset = ReplayBuffer::new(config.dataset_size, obs_dim, space.dim())?;
            let state = DistillState {
                rounds_done: 0,
                rng: ChaCha8Rng::seed_from_u64(config.seed ^ 0x6461_6767_6572),
                losses: Vec::new(),
            };
            (student, dataset, state)
        }
    };
    student.set_task(Some(TaskRecord::of(&env_config)));

    let mut events = EventWriter::create(dir)?;
    let total = (config.rounds * config.steps_per_round) as u64;
    let bar = crate::run::run_folder::steps_bar(
        total,
        (state.rounds_done * config.steps_per_round) as u64,
        progress,
    )?;
    let names = &config.robots;
    let n_envs = config.num_envs;
    let mut batch = Batch::default();
    let started = Instant::now();

    for round in state.rounds_done..config.rounds {
        let beta = config.beta(round);
        // Each round starts its envs afresh from seeds of its own, so that a
        // resumed round is the round an uninterrupted run would have done.
        let mut round_rng = ChaCha8Rng::seed_from_u64(
            config
                .seed
                .wrapping_mul(1_000_003)
                .wrapping_add(round as u64),
        );
        let mut obs = Vec::with_capacity(n_envs * obs_dim);
        let mut by_teacher = vec![false; n_envs];
        let mut teacher_of_env = vec![0; n_envs];
        for (k, env) in envs.iter_mut().enumerate() {
            let (o, info) = env.reset(Some(round_rng.random()), None)?;
            teacher_of_env[k] = teacher_of_episode(&o, &info);
            obs.extend_from_slice(&o);
            by_teacher[k] = round_rng.random_bool(beta);
        }
        let mut student_tally = Tally {
            episodes: vec![0; names.len()],
            successes: vec![0; names.len()],
        };
        let student_policy = PolicyHandle::from_agent(&student, 0);
        let mut steps = 0;
        while steps < config.steps_per_round {
            let labels = label(&envs, &teachers, &teacher_of_env, space.dim())?;
            let mine = student_policy.actions(&obs, n_envs, true)?;
            let unit = to_unit(&labels, &space.low, &space.high);
            for k in 0..n_envs {
                let o = &obs[k * obs_dim..(k + 1) * obs_dim];
                dataset.push(
                    o,
                    &unit[k * space.dim()..(k + 1) * space.dim()],
                    0.0,
                    o,
                    false,
                )?;
            }
            let mut next = Vec::with_capacity(n_envs * obs_dim);
            for (k, env) in envs.iter_mut().enumerate() {
                let source = if by_teacher[k] { &labels } else { &mine };
                let s = env.step(&source[k * space.dim()..(k + 1) * space.dim()])?;
                if s.terminated || s.truncated {
                    if !by_teacher[k]
                        && let Some(r) = s.info.get("robot_index")
                    {
                        let r = r as usize;
                        student_tally.episodes[r] += 1;
                        student_tally.successes[r] += u32::from(s.info.get("success") == Some(1.0));
                    }
                    let (o, info) = env.reset(Some(round_rng.random()), None)?;
                    teacher_of_env[k] = teacher_of_episode(&o, &info);
                    next.extend_from_slice(&o);
                    by_teacher[k] = round_rng.random_bool(beta);
                } else {
                    next.extend_from_slice(&s.obs);
                }
            }
            obs = next;
            steps += n_envs;
            bar.inc(n_envs as u64);
        }

        let mut loss_sum = 0.0f64;
        for _ in 0..config.updates_per_round {
            dataset.sample(config.batch_size, &mut state.rng, &mut batch);
            loss_sum += f64::from(student.imitate(&batch.obs, &batch.actions, batch.rows)?);
        }
        let loss = (loss_sum / config.updates_per_round.max(1) as f64) as f32;
        state.losses.push(loss);
        state.rounds_done = round + 1;
        let at = state.rounds_done as u64;
        events.add_scalar("distill/imitation_loss", at, loss)?;
        events.add_scalar("distill/beta", at, beta as f32)?;
        events.add_scalar("distill/dataset", at, dataset.len() as f32)?;
        let mut shown = Vec::new();
        for (r, name) in names.iter().enumerate() {
            let n = student_tally.episodes[r];
            if n > 0 {
                let rate = student_tally.successes[r] as f32 / n as f32;
                events.add_scalar(&format!("distill/student_success/{name}"), at, rate)?;
                shown.push(format!("{name} {:.0}%", 100.0 * rate));
            }
        }
        crate::run::tensorboard::ScalarSink::flush(&mut events);
        let line = format!(
            "round {}/{}: imitation loss {loss:.4}, β {beta:.2}, {} states; student get-ups: {}",
            at,
            config.rounds,
            dataset.len(),
            if shown.is_empty() {
                "-".into()
            } else {
                shown.join(", ")
            }
        );
        if progress && !bar.is_hidden() {
            bar.println(&line);
        } else {
            println!("{line} ({:.0} s)", started.elapsed().as_secs_f64());
        }
        save_round(&student, &dataset, &state, &ckpt_root, state.rounds_done)?;
    }
    bar.finish_and_clear();

    // Critic warm-up with the actor frozen, on the student's own episodes.
    if config.critic_warmup_steps > 0 {
        let refit = CriticRefit {
            envs: n_envs,
            seed: config.seed,
            report_every: config.critic_warmup_steps,
            ..CriticRefit::new(config.critic_warmup_steps)
        };
        refit_critics(&mut student, &pool, &env_config, &refit)?;
    }
    let final_dir = dir.join("final");
    checkpoint::save_agent(&student, &final_dir)?;

    let mut eval = Vec::new();
    if config.eval_episodes > 0 {
        let policy = PolicyHandle::from_agent(&student, 0);
        let mut venv =
            VectorEnv::fall_recovery(&pool, &env_config, n_envs.min(config.eval_episodes), 0)?;
        let mut seen = std::collections::HashSet::new();
        for (name, robot) in names.iter().zip(&pool) {
            if !seen.insert(name) {
                continue;
            }
            let summary = crate::run::evaluation::evaluate_on_robot(
                &policy,
                robot.clone(),
                config.eval_episodes,
                config.eval_seed,
                &mut venv,
                &env_config,
            )?;
            eval.push(RobotEval {
                robot: name.clone(),
                summary,
            });
        }
    }
    let summary = DistillSummary {
        first_loss: state.losses.first().copied().unwrap_or(f32::NAN),
        last_loss: state.losses.last().copied().unwrap_or(f32::NAN),
        final_checkpoint: final_dir,
        eval,
    };
    let json =
        serde_json::to_string_pretty(&summary).map_err(|e| AgentError::Other(e.to_string()))?;
    robocraft_fsutil::write_atomic(dir.join("eval.json"), json.as_bytes())?;
    Ok(summary)
}

/// The teachers' deterministic actions for the current state of every env:
/// env k's row from teacher `teacher_of_env[k]`, under that teacher's
/// convention (one batched forward per teacher).
fn label(
    envs: &[FallRecoveryEnv],
    teachers: &[(PolicyHandle, ObservationConvention)],
    of_env: &[usize],
    act_dim: usize,
) -> Result<Vec<f32>> {
    let mut labels = vec![0f32; envs.len() * act_dim];
    for (t, (policy, conv)) in teachers.iter().enumerate() {
        let rows: Vec<usize> = (0..envs.len()).filter(|&k| of_env[k] == t).collect();
        if rows.is_empty() {
            continue;
        }
        let obs: Vec<f32> = rows
            .iter()
            .flat_map(|&k| envs[k].observation_as(*conv).unwrap_or_default())
            .collect();
        let actions = policy.actions(&obs, rows.len(), true)?;
        for (i, &k) in rows.iter().enumerate() {
            labels[k * act_dim..(k + 1) * act_dim]
                .copy_from_slice(&actions[i * act_dim..(i + 1) * act_dim]);
        }
    }
    Ok(labels)
}

/// The complete rounds under `root` (`round_<N>`, sorted; a `.partial`
/// one is not complete).
fn rounds_in(root: &Path) -> Vec<String> {
    let mut rounds: Vec<String> = std::fs::read_dir(root)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| {
            n.strip_prefix("round_")
                .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        })
        .collect();
    rounds.sort();
    rounds
}

/// The rounds for a message: all of a few, else the first and the last.
fn list_rounds(rounds: &[String]) -> String {
    match rounds {
        [] => "none".to_string(),
        [first, .., last] if rounds.len() > 3 => {
            format!("{} rounds, {first} … {last}", rounds.len())
        }
        _ => rounds.join(", "),
    }
}

/// Writes round `round`'s checkpoint beside its place, renames it in, then
/// points `latest` at it and drops the previous round's dataset.
fn save_round(
    student: &Agent,
    dataset: &ReplayBuffer,
    state: &DistillState,
    root: &Path,
    round: usize,
) -> Result<()> {
    let name = format!("round_{round:04}");
    let dir = root.join(&name);
    let tmp = root.join(format!("{name}.partial"));
    let _ = std::fs::remove_dir_all(&tmp);
    checkpoint::save_agent(student, &tmp)?;
    checkpoint::save_dataset(dataset, &tmp)?;
    robocraft_fsutil::write_json_sealed(tmp.join("distill.json"), state)?;
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(&tmp, &dir).map_err(|e| AgentError::io(&dir, e))?;
    let previous = std::fs::read_to_string(root.join("latest")).ok();
    robocraft_fsutil::write_atomic(root.join("latest"), name.as_bytes())?;
    if let Some(prev) = previous
        && prev.trim() != name
    {
        // Older rounds keep the student, not the (large) dataset.
        let _ = std::fs::remove_file(root.join(prev.trim()).join(checkpoint::REPLAY_FILE));
    }
    Ok(())
}
