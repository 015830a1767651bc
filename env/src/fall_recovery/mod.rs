//! The paper's fall-recovery task on any humanoid with a [`RobotProfile`].
//!
//! [`FallRecoveryEnv`] runs at 20 Hz over MuJoCo's 2 ms physics: each
//! 5-d action (joint velocities for `elbow, shoulder_pitch, hip_pitch, knee,
//! ankle_pitch`, the same on both sides) is integrated into position targets,
//! clipped to ±(v_max·dt) around the current target and to the servo's
//! ctrlrange, and interpolated linearly over the 25 substeps while MuJoCo's
//! position servos track it. Episodes start from a cached random fall
//! (`falls.rs`) with FRASA's domain randomisation (`randomization.rs`); the
//! observation is assembled in [`observation`], the reward in [`reward`].
//!
//! An env holds a *pool* of robots (several designs, or the morphologies of a
//! priority buffer) and runs each episode on one of them, drawn by its seeded
//! generator or chosen through [`FallResetOptions`].
//!
//! The reset's [`Info`] and an episode's last step's say how it began:
//! `standing_start` (1 or 0) and, when the pool drew the robot, its position
//! there as `robot_index`. Besides the reward terms, every step's holds
//! `head_height` and `trunk_pitch`, and the last one adds `success` (1 or 0:
//! the head ends within the success tolerance of the standing height) and
//! `head_ratio` (final over standing head height).
//!
//! [`RobotProfile`]: crate::profile::RobotProfile

mod config;
mod evaluation;
mod falls;
pub mod observation;
mod randomization;
pub mod reward;

use std::sync::Arc;

use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use config::{
    FallConfig, FallRecoveryConfig, MAX_DROP_HEIGHT, MAX_EPISODE_SECONDS, MAX_SETTLE_SECONDS,
    OnUnstable, RandomizationConfig,
};
pub use evaluation::{
    EpisodeRecord, EvalSummary, episodes_batched, evaluate, evaluate_batched, evaluation_episode,
    run_episode,
};
pub use falls::{FALL_ATTEMPTS, FallCache, FallKey, SettledState, StartKind, generate_fall};
pub use observation::ObservationConvention;
pub use randomization::Randomization;
pub use reward::{RewardInputs, RewardTerms};

use crate::core::{Env, Info, Step};
use crate::error::{EnvError, Result};
use crate::robot::CompiledRobot;
use crate::sim::trunk_rpy;
use crate::space::BoxSpace;
use crate::vector::{VectorEnv, resolve_threads};
use observation::{History, Sample};

/// Which fall an episode starts from: index `index` of the pool seeded `seed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FallId {
    /// Seed of the pool of falls.
    pub seed: u64,
    /// Index in that pool.
    pub index: u64,
}

/// Extra arguments of [`FallRecoveryEnv::reset`].
#[derive(Clone, Debug, Default)]
pub struct FallResetOptions {
    /// Run the episode on this robot (e.g. a morphology) instead of one drawn from the pool.
    pub robot: Option<Arc<CompiledRobot>>,
    /// Start from this fall instead of a random one of the training pool.
    pub fall: Option<FallId>,
    /// Start from exactly this state (positions, velocities, servo targets
    /// of every actuator), e.g. one recorded in another simulator; takes
    /// precedence over `fall`. Its lengths must match the robot's model.
    pub start: Option<Arc<SettledState>>,
}

impl FallResetOptions {
    /// Options that run the next episode on `robot` (e.g. a morphology from
    /// a [`crate::morphology::MorphologyCache`]), optionally from a given
    /// fall: `env.reset(seed, Some(&FallResetOptions::on(cache.get_or_compile(&point)?, None)))`.
    pub fn on(robot: Arc<CompiledRobot>, fall: Option<FallId>) -> Self {
        FallResetOptions {
            robot: Some(robot),
            fall,
            start: None,
        }
    }
}

/// The simulation of the current episode: a private model copy (domain
/// randomisation edits it) and its data.
struct Episode {
    robot: Arc<CompiledRobot>,
    data: MjData<Box<MjModel>>,
    /// Servo targets of the sagittal joints (left side; the right follows).
    targets: [f64; 5],
    previous_action: [f64; 5],
    /// The action before `previous_action` (the reference convention's slot).
    action_before_previous: [f64; 5],
    /// Calibration offset of every actuator, added to what it is sent.
    offsets: Vec<f64>,
    history: History,
    substeps: usize,
    delay: usize,
    window: usize,
    steps: usize,
    finished: bool,
    /// Position of the robot in the pool, when the pool drew it (reported
    /// at the episode's end so training logs can tell the designs apart).
    pool_index: Option<usize>,
    /// Whether the episode started standing rather than fallen.
    standing_start: bool,
}

/// The fall-recovery environment (see the module docs).
pub struct FallRecoveryEnv {
    config: FallRecoveryConfig,
    pool: Vec<Arc<CompiledRobot>>,
    falls: Arc<FallCache>,
    rng: ChaCha8Rng,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    episode: Option<Episode>,
    /// Model copies and data of recently used robots, by hash.
    spare: Vec<(String, MjData<Box<MjModel>>)>,
}

/// A robot's physics timestep must fit in the control period: a longer one
/// would run less than one physics step per action.
fn check_timestep(robot: &CompiledRobot, config: &FallRecoveryConfig) -> Result<()> {
    let timestep = robot.model.opt().timestep;
    if timestep > config.control_dt {
        return Err(EnvError::Model {
            source_name: robot.profile.mjcf_path().display().to_string(),
            message: format!(
                "<option timestep> = {timestep} s of robot {} is longer than the control period \
                 control_dt = {} s: the timestep must be at most the control period \
                 (the bundled robots run 25 steps of 0.002 s per 0.05 s period)",
                robot.profile.name, config.control_dt
            ),
        });
    }
    Ok(())
}

/// How many robots' model copies an env keeps besides the current one (the
/// seven designs of multi-design training fit).
const SPARE_MODELS: usize = 8;

impl FallRecoveryEnv {
    /// An env over a pool of compiled robots.
    pub fn new(pool: Vec<Arc<CompiledRobot>>, config: FallRecoveryConfig) -> Result<Self> {
        config.validate()?;
        if pool.is_empty() {
            return Err(EnvError::Other(
                "a fall-recovery env needs at least one robot".into(),
            ));
        }
        for robot in &pool {
            check_timestep(robot, &config)?;
        }
        let v = config.max_joint_velocity as f32;
        Ok(Self {
            observation_space: observation::observation_space(v),
            action_space: BoxSpace::uniform(5, -v, v),
            config,
            pool,
            falls: FallCache::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            episode: None,
            spare: Vec::new(),
        })
    }

    /// An env over robots given by name (see [`crate::robots::resolve`]).
    pub fn from_names<S: AsRef<str>>(names: &[S], config: FallRecoveryConfig) -> Result<Self> {
        Self::new(crate::robots::compile_pool(names)?, config)
    }

    /// `n` envs over `pool`, all drawing their falls from `falls`, so that
    /// a fall one of them settles serves the others.
    pub fn sharing_falls(
        pool: &[Arc<CompiledRobot>],
        config: &FallRecoveryConfig,
        n: usize,
        falls: &Arc<FallCache>,
    ) -> Result<Vec<Self>> {
        (0..n)
            .map(|_| Ok(Self::new(pool.to_vec(), config.clone())?.with_fall_cache(falls.clone())))
            .collect()
    }

    /// Shares a fall cache (the vector env gives all its envs one).
    pub fn with_fall_cache(mut self, cache: Arc<FallCache>) -> Self {
        self.falls = cache;
        self
    }

    /// The fall cache.
    pub fn fall_cache(&self) -> &Arc<FallCache> {
        &self.falls
    }

    /// The settings.
    pub fn config(&self) -> &FallRecoveryConfig {
        &self.config
    }

    /// The robots episodes are drawn from.
    pub fn pool(&self) -> &[Arc<CompiledRobot>] {
        &self.pool
    }

    /// Replaces the pool (e.g. with a new priority buffer's morphologies).
    pub fn set_pool(&mut self, pool: Vec<Arc<CompiledRobot>>) -> Result<()> {
        if pool.is_empty() {
            return Err(EnvError::Other(
                "a fall-recovery env needs at least one robot".into(),
            ));
        }
        for robot in &pool {
            check_timestep(robot, &self.config)?;
        }
        self.pool = pool;
        Ok(())
    }

    /// The robot of the current episode.
    pub fn current_robot(&self) -> Option<&Arc<CompiledRobot>> {
        self.episode.as_ref().map(|e| &e.robot)
    }

    /// MuJoCo data of the current episode (for inspection and tests).
    pub fn data(&self) -> Option<&MjData<Box<MjModel>>> {
        self.episode.as_ref().map(|e| &e.data)
    }

    /// Mutable MuJoCo data of the current episode, for tests and tools that
    /// construct a state mid-episode (call `forward()` after editing it).
    pub fn data_mut(&mut self) -> Option<&mut MjData<Box<MjModel>>> {
        self.episode.as_mut().map(|e| &mut e.data)
    }

    /// The current episode's observation under `convention`, which may be
    /// another than the env's own (distillation labels states for a
    /// teacher trained on another convention). `None` before a reset.
    pub fn observation_as(&self, convention: ObservationConvention) -> Option<Vec<f32>> {
        self.episode.as_ref().map(|e| Self::observe(e, convention))
    }

    /// The current sagittal servo targets.
    pub fn targets(&self) -> Option<[f64; 5]> {
        self.episode.as_ref().map(|e| e.targets)
    }

    fn sample(robot: &CompiledRobot, data: &MjData<Box<MjModel>>) -> Sample {
        let ids = &robot.ids;
        let qpos = data.qpos();
        let site_xpos = data.site_xpos();
        let xmat = &data.site_xmat()[ids.trunk_site];
        let sd = data.sensordata();
        let g = ids.gyro_adr;
        let feet = 0.5 * (site_xpos[ids.foot_sites[0]][2] + site_xpos[ids.foot_sites[1]][2]);
        Sample {
            q: ids.left_qpos.map(|a| qpos[a]),
            rpy: trunk_rpy(xmat),
            gyro: [sd[g], sd[g + 1], sd[g + 2]],
            head_height: site_xpos[ids.camera_site][2] - feet,
        }
    }

    fn observe(e: &Episode, convention: ObservationConvention) -> Vec<f32> {
        let q = e.robot.ids.left_qpos.map(|a| e.data.qpos()[a]);
        let inputs = observation::ObservationInputs {
            q_now: &q,
            targets: &e.targets,
            last_action: &e.previous_action,
            action_before_last: &e.action_before_previous,
            delay: e.delay,
            window: e.window,
            dt: e.data.model().opt().timestep,
        };
        observation::assemble(&e.history, &inputs, convention)
    }

    /// Why the state cannot be simulated on (see [`falls::divergence`]),
    /// counting a joint speed above 10⁴ as diverged: no servo-driven joint
    /// gets there, and MuJoCo warns only much later.
    fn divergence(data: &MjData<Box<MjModel>>) -> Option<String> {
        falls::divergence(data).or_else(|| {
            let (i, v) = data
                .qvel()
                .iter()
                .enumerate()
                .find(|(_, v)| v.abs() > 1e4)?;
            Some(format!("qvel[{i}] is {v:.3e}, above 1e4"))
        })
    }

    fn head_success(&self, head_height: f64, robot: &CompiledRobot) -> bool {
        let standing = robot.profile.standing_head_height;
        (head_height - standing).abs() <= self.config.success_tolerance * standing
    }

    /// How an episode began, for its reset's and its last step's info:
    /// `standing_start` (1 or 0) and, when the pool drew the robot, its
    /// position `robot_index`.
    fn describe_episode(e: &Episode, info: &mut Info) {
        let standing = if e.standing_start { 1.0 } else { 0.0 };
        info.scalars.insert("standing_start", standing);
        if let Some(k) = e.pool_index {
            info.scalars.insert("robot_index", k as f64);
        }
    }
}

impl Env for FallRecoveryEnv {
    type Options = FallResetOptions;

    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(
        &mut self,
        seed: Option<u64>,
        options: Option<&FallResetOptions>,
    ) -> Result<(Vec<f32>, Info)> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let options = options.cloned().unwrap_or_default();
        let options_robot = options.robot.is_some();
        // Always draw the robot and the fall, so the generator's stream does
        // not depend on which options were given.
        let drawn_robot = self.rng.random_range(0..self.pool.len());
        let drawn_fall = self.rng.random_range(0..self.config.falls.pool_size);
        // Drawn only when standing starts are on, so that the stream of a
        // run without them is what it always was.
        let p_standing = self.config.falls.standing_start_probability;
        let drawn_standing = p_standing > 0.0 && self.rng.random_bool(p_standing);
        let pool_index = options.robot.is_none().then_some(drawn_robot);
        let robot = options
            .robot
            .unwrap_or_else(|| self.pool[drawn_robot].clone());
        let kind = if drawn_standing && options.fall.is_none() {
            StartKind::Standing
        } else {
            StartKind::Fall
        };
        let fall = options.fall.unwrap_or(FallId {
            seed: self.config.falls.seed,
            index: drawn_fall,
        });
        let state = match options.start {
            Some(state) => {
                let m = &robot.model;
                let want = [
                    ("qpos", state.qpos.len(), m.ffi().nq as usize),
                    ("qvel", state.qvel.len(), m.ffi().nv as usize),
                    ("ctrl", state.ctrl.len(), m.ffi().nu as usize),
                ];
                for (name, got, need) in want {
                    if got != need {
                        return Err(EnvError::Other(format!(
                            "the start state's {name} has {got} values but robot {} has {need}",
                            robot.profile.name
                        )));
                    }
                }
                if let Some(v) = state
                    .qpos
                    .iter()
                    .chain(&state.qvel)
                    .chain(&state.ctrl)
                    .find(|v| !v.is_finite())
                {
                    return Err(EnvError::Other(format!(
                        "the start state holds a non-finite value ({v}) for robot {}",
                        robot.profile.name
                    )));
                }
                state
            }
            None => {
                self.falls
                    .get_start(&robot, &self.config.falls, kind, fall.seed, fall.index)?
            }
        };
        if options_robot {
            check_timestep(&robot, &self.config)?;
        }
        let randomization =
            Randomization::sample(&robot, &self.config.randomization, &mut self.rng);

        // Reuse the model copy while the robot stays the same: only the
        // randomised fields change between episodes.
        // Keep the model copies of recent robots: a pool of several designs
        // switches robot at most resets, and a copy costs milliseconds.
        if let Some(e) = self.episode.take() {
            self.spare.retain(|(h, _)| *h != e.robot.hash);
            self.spare.push((e.robot.hash.clone(), e.data));
            if self.spare.len() > SPARE_MODELS {
                self.spare.remove(0);
            }
        }
        let mut data = match self.spare.iter().position(|(h, _)| *h == robot.hash) {
            Some(k) => self.spare.remove(k).1,
            None => MjData::new(Box::new(robot.model.clone())),
        };
        // SAFETY: `apply` only rewrites parameter values (timestep, friction,
        // masses, gains, damping); no size or address table changes.
        randomization.apply(&robot, unsafe { data.model_mut() });
        data.reset();
        data.qpos_mut().copy_from_slice(&state.qpos);
        data.qvel_mut().copy_from_slice(&state.qvel);
        let offsets = randomization.joint_offsets.clone();
        let ctrl: Vec<f64> = state
            .ctrl
            .iter()
            .zip(&offsets)
            .map(|(c, o)| c + o)
            .collect();
        data.ctrl_mut().copy_from_slice(&ctrl);
        data.forward();

        let timestep = data.model().opt().timestep;
        let substeps = self.config.substeps(robot.model.opt().timestep);
        let delay = (self.config.observation_delay / timestep).round() as usize;
        let window = ((self.config.velocity_window / timestep).round() as usize).max(1);
        let first = Self::sample(&robot, &data);
        let episode = Episode {
            targets: robot.ids.left_actuators.map(|a| state.ctrl[a]),
            previous_action: [0.0; 5],
            action_before_previous: [0.0; 5],
            offsets,
            history: History::new(delay.max(window) + 1, first),
            substeps,
            delay,
            window,
            steps: 0,
            finished: false,
            pool_index,
            standing_start: kind == StartKind::Standing,
            robot,
            data,
        };
        let obs = Self::observe(&episode, self.config.observation_convention());
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(falls::non_finite(
                &episode.robot,
                0,
                format!("the reset to fall {} of pool {}", fall.index, fall.seed),
                format!("observation component {i} is {}", obs[i]),
            ));
        }
        let mut info = Info::default();
        info.scalars.insert("head_height", first.head_height);
        info.scalars.insert("fall_index", fall.index as f64);
        Self::describe_episode(&episode, &mut info);
        self.episode = Some(episode);
        Ok((obs, info))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.action_space.validate_action(action)?;
        let vmax = self.config.max_joint_velocity;
        let dt = self.config.control_dt;
        let e = self
            .episode
            .as_mut()
            .ok_or_else(|| EnvError::State("step called before reset".into()))?;
        if e.finished {
            return Err(EnvError::State(
                "step called after the episode ended: call reset first".into(),
            ));
        }
        let a: [f64; 5] = std::array::from_fn(|i| (action[i] as f64).clamp(-vmax, vmax));
        let ids = &e.robot.ids;
        let ranges = e.robot.model.actuator_ctrlrange();
        let start = e.targets;
        let goal: [f64; 5] = std::array::from_fn(|i| {
            let [lo, hi] = ranges[ids.left_actuators[i]];
            (start[i] + a[i] * dt)
                .clamp(start[i] - vmax * dt, start[i] + vmax * dt)
                .clamp(lo, hi)
        });

        let n = e.substeps;
        let mut unstable = None;
        for k in 1..=n {
            let alpha = k as f64 / n as f64;
            {
                let ctrl = e.data.ctrl_mut();
                for i in 0..5 {
                    let t = start[i] + (goal[i] - start[i]) * alpha;
                    let (l, r) = (ids.left_actuators[i], ids.right_actuators[i]);
                    let [rlo, rhi] = ranges[r];
                    ctrl[l] = t + e.offsets[l];
                    ctrl[r] = t.clamp(rlo, rhi) + e.offsets[r];
                }
            }
            e.data.step();
            if let Some(detail) = Self::divergence(&e.data) {
                unstable = Some((k, detail));
                break;
            }
            e.history.push(Self::sample(&e.robot, &e.data));
        }
        e.targets = goal;
        e.steps += 1;
        let mut info = Info::default();
        if let Some((k, detail)) = unstable {
            if self.config.on_unstable == OnUnstable::Error {
                e.finished = true;
                return Err(falls::non_finite(
                    &e.robot,
                    (e.steps - 1) * n + k,
                    format!("an episode (control step {})", e.steps),
                    format!(
                        "{detail}. Check the model and its design parameters; to end such \
                         episodes instead, set [env] on_unstable = \"end_episode\" (a co-design \
                         run takes that change on --resume)"
                    ),
                ));
            }
            // The state is garbage: end the episode with zero reward and the
            // last good observation; the next reset starts from a clean state.
            e.finished = true;
            info.unstable = true;
            info.scalars.insert("success", 0.0);
            Self::describe_episode(e, &mut info);
            let obs = Self::observe(e, self.config.observation_convention());
            let obs = obs
                .into_iter()
                .map(|v| if v.is_finite() { v } else { 0.0 })
                .collect();
            return Ok(Step {
                obs,
                reward: 0.0,
                terminated: false,
                truncated: true,
                info,
            });
        }

        let now = *e.history.newest();
        let pitch = now.rpy[1];
        let pitch_rate = e.data.sensordata()[ids.gyro_adr + 1];
        let terms = reward::reward_terms(&RewardInputs {
            head_height: now.head_height,
            trunk_pitch: pitch,
            action: a,
            previous_action: e.previous_action,
            self_collision_force: reward::self_collision_force(&e.data),
        });
        e.action_before_previous = e.previous_action;
        e.previous_action = a;
        let obs = Self::observe(e, self.config.observation_convention());
        let terminated = self.config.terminate
            && (pitch.abs() > self.config.max_trunk_pitch_deg.to_radians()
                || pitch_rate.abs() > self.config.max_pitch_rate);
        let truncated = !terminated && e.steps >= self.config.max_steps();
        e.finished = terminated || truncated;
        for (k, v) in RewardTerms::KEYS.iter().zip(terms.values()) {
            info.scalars.insert(k, v);
        }
        info.scalars.insert("head_height", now.head_height);
        info.scalars.insert("trunk_pitch", pitch);
        if e.finished {
            Self::describe_episode(e, &mut info);
            let robot = e.robot.clone();
            let success = self.head_success(now.head_height, &robot);
            info.scalars
                .insert("success", if success { 1.0 } else { 0.0 });
            info.scalars.insert(
                "head_ratio",
                now.head_height / robot.profile.standing_head_height,
            );
        }
        Ok(Step {
            obs,
            reward: terms.total(),
            terminated,
            truncated,
            info,
        })
    }
}

impl VectorEnv<FallRecoveryEnv> {
    /// A vector env of `n` fall-recovery envs over `pool` sharing one new
    /// fall cache, stepped on `threads` worker threads (0: as many as
    /// [`resolve_threads`] gives, at most one per env). Training,
    /// distillation, evaluation and the bindings all build theirs here.
    pub fn fall_recovery(
        pool: &[Arc<CompiledRobot>],
        config: &FallRecoveryConfig,
        n: usize,
        threads: usize,
    ) -> Result<Self> {
        let envs = FallRecoveryEnv::sharing_falls(pool, config, n, &FallCache::new())?;
        let threads = if threads == 0 {
            resolve_threads(0).min(n)
        } else {
            threads
        };
        VectorEnv::new(envs, threads)
    }
}
