//! Initial states: arbitrary falls, generated reproducibly from a seed and
//! cached per robot (per morphology: the key is the model's content hash).
//!
//! A fall is made as the reference env makes it: random targets for the
//! sagittal joints (uniform in each ctrlrange, the same on both sides), the
//! other servos at zero and the shoulder rolls at ∓5°, the trunk pitched
//! uniformly in ±90° and dropped from 0.4 m, then 2 s of simulation with the
//! servos holding those targets. That costs 1000 substeps, so each fall is
//! generated once and kept; a reset from the cache only copies a state.
//!
//! Training may also start a share of its episodes standing (FRASA's
//! `reset_final_p`, [`FallConfig::standing_start_probability`]): the
//! standing pose with the legs crouched by a random amount, settled like a
//! fall. Without those the critic only learns what standing is worth once the
//! policy has got up by chance; with them it sees it from the start. The
//! same starts, their hips folded, tipped back and given a short settle
//! ([`FallConfig::standing_lean_deg`] and its neighbours), begin sitting:
//! midway through a get-up from lying on the back.
//! Evaluation always starts from falls.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mujoco_rs::mujoco_c::mjtWarning;

use super::config::FallConfig;
use crate::error::{EnvError, Result};
use crate::robot::CompiledRobot;

/// A settled fall: the state an episode starts from. Read from files too
/// (`robocraft eval --starts`), so a misspelt key is an error, not a
/// silently ignored field.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettledState {
    /// Positions.
    pub qpos: Vec<f64>,
    /// Velocities.
    pub qvel: Vec<f64>,
    /// The servo targets (one per actuator) the fall settled with.
    pub ctrl: Vec<f64>,
}

/// What an episode starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StartKind {
    /// A random fall.
    Fall,
    /// The standing pose, crouched by a random amount.
    Standing,
}

/// Identifies one initial state: the robot's content hash, the kind of
/// start, the pool's seed, the index in the pool.
pub type FallKey = (String, StartKind, u64, u64);

/// A thread-safe cache of settled falls, shared by the envs of a vector env.
#[derive(Default)]
pub struct FallCache {
    states: Mutex<HashMap<FallKey, Arc<SettledState>>>,
}

impl FallCache {
    /// An empty cache.
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// The fall `index` of the pool `seed` for `robot`, generated on first use.
    pub fn get(
        &self,
        robot: &CompiledRobot,
        config: &FallConfig,
        seed: u64,
        index: u64,
    ) -> Result<Arc<SettledState>> {
        self.get_start(robot, config, StartKind::Fall, seed, index)
    }

    /// Initial state `index` of the pool `seed` of `kind` for `robot`,
    /// generated on first use; an error when its simulation diverges (see
    /// [`generate_fall`]).
    pub fn get_start(
        &self,
        robot: &CompiledRobot,
        config: &FallConfig,
        kind: StartKind,
        seed: u64,
        index: u64,
    ) -> Result<Arc<SettledState>> {
        let key = (robot.hash.clone(), kind, seed, index);
        if let Some(s) = self.states.lock().expect("fall cache lock").get(&key) {
            return Ok(s.clone());
        }
        // Generated outside the lock: another thread may do the same state at
        // the same time, and both get the identical (deterministic) state.
        let state = Arc::new(match kind {
            StartKind::Fall => generate_fall(robot, config, seed, index)?,
            StartKind::Standing => generate_standing(robot, config, seed, index)?,
        });
        Ok(self
            .states
            .lock()
            .expect("fall cache lock")
            .entry(key)
            .or_insert(state)
            .clone())
    }

    /// Number of cached falls.
    pub fn len(&self) -> usize {
        self.states.lock().expect("fall cache lock").len()
    }

    /// Whether the cache is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How many times a fall that diverges is redrawn before it is an error.
pub const FALL_ATTEMPTS: u64 = 16;

/// Generates fall `index` of pool `seed`, reproducibly.
///
/// A fall whose settling diverges (rare: a deep initial interpenetration)
/// is redrawn from the next sub-seed, so the result is still a function of
/// (seed, index); each attempt stops at its first physics step that leaves
/// a NaN or infinite position or velocity, or that MuJoCo flags as
/// diverging. When none of the [`FALL_ATTEMPTS`] comes to rest and at least
/// one diverged, it is an [`EnvError::NonFinite`] naming the robot, its
/// model hash and the step: the model itself cannot be simulated. A fall
/// that stays finite but never comes to rest in any attempt starts from the
/// model's default pose (the env's step checks then flag it).
pub fn generate_fall(
    robot: &CompiledRobot,
    config: &FallConfig,
    seed: u64,
    index: u64,
) -> Result<SettledState> {
    let (mut last_divergence, mut diverged) = (None, 0);
    for attempt in 0..FALL_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(
            seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (attempt << 56),
        );
        match try_fall(robot, config, &mut rng) {
            Ok(Some(s)) => return Ok(s),
            Ok(None) => {}
            Err(d) => {
                diverged += 1;
                last_divergence = Some(d);
            }
        }
    }
    if let Some((step, detail)) = last_divergence {
        return Err(non_finite(
            robot,
            step,
            format!(
                "settling fall {index} of pool {seed} ({diverged} of its {FALL_ATTEMPTS} attempts diverged, none came to rest; the last divergence shown)"
            ),
            detail,
        ));
    }
    // Restless in every attempt but finite: the model's default pose, so
    // the env still runs and flags the instability in its own step checks.
    let data = MjData::new(&robot.model);
    Ok(SettledState {
        qpos: data.qpos().to_vec(),
        qvel: data.qvel().to_vec(),
        ctrl: data.ctrl().to_vec(),
    })
}

/// The error for a simulation of `robot` that diverged at `step`.
pub(crate) fn non_finite(
    robot: &CompiledRobot,
    step: usize,
    during: String,
    detail: String,
) -> EnvError {
    EnvError::NonFinite {
        robot: robot.profile.name.clone(),
        hash: robot.hash.chars().take(12).collect(),
        step,
        during,
        detail,
    }
}

/// Why a state cannot be simulated on: MuJoCo's divergence warnings (it
/// resets the data when it raises them), or a NaN or infinite position or
/// velocity. `None` when the state is sound.
pub(crate) fn divergence<M: ModelType>(data: &MjData<M>) -> Option<String> {
    let w = &data.ffi().warning;
    for (k, what) in [
        (
            mjtWarning::mjWARN_BADQACC,
            "NaN, infinite or huge acceleration",
        ),
        (mjtWarning::mjWARN_BADQVEL, "NaN, infinite or huge velocity"),
        (mjtWarning::mjWARN_BADQPOS, "NaN, infinite or huge position"),
    ] {
        let warning = &w[k as usize];
        if warning.number > 0 {
            return Some(format!(
                "MuJoCo reports a {what} at dof {} (a NaN or infinite value in the model, or a \
                 timestep too long for its stiffness)",
                warning.lastinfo
            ));
        }
    }
    for (name, values) in [("qpos", data.qpos()), ("qvel", data.qvel())] {
        if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Some(format!("{name}[{i}] is {v}"));
        }
    }
    None
}

/// Steps `data` `steps` times, stopping at the first step that diverges:
/// its number (from 1) and what was found.
fn settle_for<M: ModelType>(
    data: &mut MjData<M>,
    steps: usize,
) -> std::result::Result<(), (usize, String)> {
    for step in 1..=steps {
        data.step();
        if let Some(detail) = divergence(data) {
            return Err((step, detail));
        }
    }
    Ok(())
}

/// Generates standing start `index` of pool `seed`, reproducibly: the
/// standing pose (see [`crate::standing`]) crouched by c uniform in
/// `standing_crouch`: the knee bends by 2c, hip and ankle pitch by c the
/// other way (FRASA's perturbation of its target pose), in the direction the
/// knee's control range allows most of (robots differ in which way their
/// knees bend), the hips folded further by `standing_hip_flex`; pitched by
/// a lean uniform in `standing_lean_deg`; then lowered onto the floor and
/// settled for `standing_settle_seconds` (by default `settle_seconds`, with
/// no extra flexion and no lean) with the servos holding it. A deep crouch
/// folded, leant to negative pitch and settled briefly starts sitting:
/// between lying on the back and standing up.
pub fn generate_standing(
    robot: &CompiledRobot,
    config: &FallConfig,
    seed: u64,
    index: u64,
) -> Result<SettledState> {
    let mut rng = ChaCha8Rng::seed_from_u64(
        seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5354_414E_4400_0000,
    );
    let model = &robot.model;
    let ranges = model.actuator_ctrlrange();
    let mut targets = crate::standing::standing_targets(robot);
    let [lo, hi] = config.standing_crouch;
    let knee = robot.ids.left_actuators[3];
    let [klo, khi] = ranges[knee];
    let bend = if khi.abs() >= klo.abs() { 1.0 } else { -1.0 };
    let c = bend * rng.random_range(lo..=hi);
    // Drawn only when set, so that the starts of configs without them stay as they were.
    let draw = |rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]| {
        if lo == 0.0 && hi == 0.0 {
            0.0
        } else {
            rng.random_range(lo..=hi)
        }
    };
    let flex = bend * draw(&mut rng, config.standing_hip_flex);
    // Sagittal order: elbow, shoulder_pitch, hip_pitch, knee, ankle_pitch.
    for (k, delta) in [(2, -c - flex), (3, 2.0 * c), (4, -c)] {
        for a in [robot.ids.left_actuators[k], robot.ids.right_actuators[k]] {
            targets[a] = clip_to_ctrlrange(robot, a, targets[a] + delta);
        }
    }
    let lean = draw(&mut rng, config.standing_lean_deg).to_radians();
    let mut data = crate::standing::pitched_data(robot, &targets, lean);
    let settle = config
        .standing_settle_seconds
        .unwrap_or(config.settle_seconds);
    let steps = (settle / model.opt().timestep).round() as usize;
    if settle_for(&mut data, steps).is_err() {
        // A model that cannot stand still: start from a fall instead (an
        // error if that diverges too).
        return generate_fall(robot, config, seed, index);
    }
    Ok(SettledState {
        qpos: data.qpos().to_vec(),
        qvel: data.qvel().to_vec(),
        ctrl: targets,
    })
}

/// `v` clipped to actuator `a`'s control range, when it has one.
fn clip_to_ctrlrange(robot: &CompiledRobot, a: usize, v: f64) -> f64 {
    let [lo, hi] = robot.model.actuator_ctrlrange()[a];
    if robot.model.actuator_ctrllimited()[a] {
        v.clamp(lo, hi)
    } else {
        v
    }
}

/// Servo targets of a random fall: sagittal pairs uniform in the left
/// actuator's ctrlrange (clipped to the right's), shoulder rolls fixed, the
/// rest zero (clipped to their ranges).
pub fn random_fall_targets<R: Rng>(robot: &CompiledRobot, rng: &mut R) -> Vec<f64> {
    let model = &robot.model;
    let ranges = model.actuator_ctrlrange();
    let clip = |a: usize, v: f64| clip_to_ctrlrange(robot, a, v);
    let mut ctrl: Vec<f64> = (0..model.ffi().nu as usize).map(|a| clip(a, 0.0)).collect();
    for (&l, &r) in robot
        .ids
        .left_actuators
        .iter()
        .zip(&robot.ids.right_actuators)
    {
        let [lo, hi] = ranges[l];
        let t = rng.random_range(lo..=hi);
        ctrl[l] = t;
        ctrl[r] = clip(r, t);
    }
    for &(a, t) in &robot.ids.shoulder_roll {
        ctrl[a] = clip(a, t);
    }
    ctrl
}

/// One attempt at a fall: `Ok(None)` when it stays finite but does not come
/// to rest, `Err((step, what))` when it diverges.
fn try_fall(
    robot: &CompiledRobot,
    config: &FallConfig,
    rng: &mut ChaCha8Rng,
) -> std::result::Result<Option<SettledState>, (usize, String)> {
    let model = &robot.model;
    let ids = &robot.ids;
    let mut data = MjData::new(model);
    let ctrl = random_fall_targets(robot, rng);
    let max = config.trunk_pitch_deg;
    let pitch = match config.negative_pitch_share {
        // Kept as the one draw it always was, so unset settings give the same falls.
        None => rng.random_range(-max..=max),
        Some(share) => {
            let magnitude = rng.random_range(0.0..=max);
            if rng.random::<f64>() < share {
                -magnitude
            } else {
                magnitude
            }
        }
    }
    .to_radians();
    {
        let qpos = data.qpos_mut();
        for (a, q) in ids.actuator_qpos.iter().enumerate() {
            if let Some(q) = q {
                qpos[*q] = ctrl[a];
            }
        }
        let f = ids.free_qpos;
        qpos[f..f + 3].copy_from_slice(&[0.0, 0.0, config.drop_height]);
        qpos[f + 3..f + 7].copy_from_slice(&crate::standing::pitch_quaternion(pitch));
    }
    data.ctrl_mut().copy_from_slice(&ctrl);
    // Lift the robot out of the floor if the drawn pose reaches below it
    // (long-legged robots pitched upright at 0.4 m).
    for _ in 0..8 {
        data.forward();
        let depth = floor_penetration(&data, ids.floor_geoms.as_slice());
        if depth <= 0.0 {
            break;
        }
        data.qpos_mut()[ids.free_qpos + 2] += depth + 0.01;
    }
    if let Some(detail) = divergence(&data) {
        return Err((0, detail));
    }
    let steps = (config.settle_seconds / model.opt().timestep).round() as usize;
    settle_for(&mut data, steps)?;
    let calm = data.qvel().iter().all(|v| v.abs() < 100.0);
    Ok(calm.then(|| SettledState {
        qpos: data.qpos().to_vec(),
        qvel: data.qvel().to_vec(),
        ctrl,
    }))
}

/// Deepest penetration (m, positive) of any geom into a floor geom.
fn floor_penetration<M: ModelType>(data: &MjData<M>, floors: &[usize]) -> f64 {
    let mut depth: f64 = 0.0;
    for i in 0..data.ffi().ncon as usize {
        // SAFETY: i < ncon.
        let c = unsafe { &*data.ffi().contact.add(i) };
        let on_floor = floors
            .iter()
            .any(|&f| c.geom[0] == f as i32 || c.geom[1] == f as i32);
        if on_floor {
            depth = depth.max(-c.dist);
        }
    }
    depth
}
