//! Settings of the fall-recovery task, with the paper's values as defaults.

use serde::{Deserialize, Serialize};

use crate::error::{EnvError, Result};

pub use super::observation::ObservationConvention;

/// The longest episode a config may ask for (s): an hour of simulated time.
pub const MAX_EPISODE_SECONDS: f64 = 3600.0;

/// The longest a fall may settle for (s): a minute of simulated time.
pub const MAX_SETTLE_SECONDS: f64 = 60.0;

/// The highest a fall may start from (m).
pub const MAX_DROP_HEIGHT: f64 = 5.0;

/// Every setting of [`super::FallRecoveryEnv`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallRecoveryConfig {
    /// Control period (s): 20 Hz.
    pub control_dt: f64,
    /// Largest commanded joint velocity (rad/s): the action bound, 2π.
    pub max_joint_velocity: f64,
    /// Truncation: episode length in simulated seconds (paper 10 s; the
    /// reference env used 5 s).
    pub episode_seconds: f64,
    /// Termination when |trunk pitch| exceeds this (degrees).
    pub max_trunk_pitch_deg: f64,
    /// Termination when |gyro pitch rate| exceeds this (rad/s). The paper
    /// prints 25°/s, which would end every get-up; 7.5 rad/s is the reference env's.
    pub max_pitch_rate: f64,
    /// Whether the two termination rules are on.
    pub terminate: bool,
    /// Which convention fills the observation: `"reference"` (what the
    /// public reference env computes) or `"delayed"` (every sensor 50 ms
    /// old); see [`ObservationConvention`]. Unset, a command that loads a
    /// checkpoint (eval, codesign, train's `init_from`) takes the
    /// checkpoint's, and anything else `"reference"`.
    pub observation: Option<ObservationConvention>,
    /// Delay of the trunk orientation, gyro and head height in the observation (s).
    pub observation_delay: f64,
    /// Window of the finite difference giving q̇ (s).
    pub velocity_window: f64,
    /// Get-up success: final head height within this fraction of the standing height.
    pub success_tolerance: f64,
    /// Initial falls.
    pub falls: FallConfig,
    /// Domain randomisation.
    pub randomization: RandomizationConfig,
    /// What a step whose physics diverges does (NaN or infinite state,
    /// MuJoCo's divergence warnings, a joint speed above 10⁴): `"error"`, an
    /// error naming the robot, its model hash and the step; or
    /// `"end_episode"`, end the episode there (truncated, zero reward, the
    /// last sound observation, `info.unstable`) and count it in evaluation
    /// summaries, for studies where some designs are expected to diverge.
    pub on_unstable: OnUnstable,
}

/// What a diverging step does (see [`FallRecoveryConfig::on_unstable`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnUnstable {
    /// Fail with [`crate::EnvError::NonFinite`]: a diverging simulation is a
    /// bad model or setting, and its numbers mean nothing.
    #[default]
    Error,
    /// End the episode and go on.
    EndEpisode,
}

impl Default for FallRecoveryConfig {
    fn default() -> Self {
        Self {
            control_dt: 0.05,
            max_joint_velocity: 2.0 * std::f64::consts::PI,
            episode_seconds: 10.0,
            max_trunk_pitch_deg: 135.0,
            max_pitch_rate: 7.5,
            terminate: true,
            observation: None,
            observation_delay: 0.05,
            velocity_window: 0.03,
            success_tolerance: 0.2,
            falls: FallConfig::default(),
            randomization: RandomizationConfig::default(),
            on_unstable: OnUnstable::default(),
        }
    }
}

/// How initial falls are made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallConfig {
    /// Trunk pitch drawn uniformly in ±this (degrees).
    pub trunk_pitch_deg: f64,
    /// A training curriculum over the side a fall leaves the robot on: when
    /// set, this share of falls is pitched to negative angles and the rest
    /// to positive ones, |pitch| still uniform up to `trunk_pitch_deg`.
    /// Unset (the default, and what evaluation uses), the pitch is uniform
    /// in ±`trunk_pitch_deg`, the same falls as before the setting existed.
    pub negative_pitch_share: Option<f64>,
    /// Height of the trunk when dropped (m).
    pub drop_height: f64,
    /// Simulated time to let the fall settle (s).
    pub settle_seconds: f64,
    /// Training episodes draw their fall from this many seeded falls per
    /// robot, each generated once on demand and then cached.
    pub pool_size: u64,
    /// Seed of the training pool of falls.
    pub seed: u64,
    /// Share of training episodes that start standing instead of fallen
    /// (FRASA's `reset_final_p`, 0.1 there; 0 here unless a training config
    /// sets it). Evaluation, which names its falls, never starts standing.
    pub standing_start_probability: f64,
    /// Crouch of a standing start (rad): the knee bends by 2c and hip and
    /// ankle pitch by c the other way, with c uniform in this range
    /// (positive = the way the knee bends). FRASA's perturbation is
    /// [−0.1, 0.1]; a larger upper bound adds squats, between lying and
    /// standing, to learn the last part of a get-up from.
    #[serde(deserialize_with = "crate::error::exact")]
    pub standing_crouch: [f64; 2],
    /// Pitch of a standing start before it settles (degrees), uniform in
    /// this range, in the sign convention of a fall's trunk pitch (negative
    /// = back). A crouched start leant back by tens of degrees, given a short
    /// `standing_settle_seconds`, starts sitting; with the full settle it
    /// mostly tips over and lies on its back.
    /// `[0, 0]`, the default, keeps standing starts upright.
    #[serde(deserialize_with = "crate::error::exact")]
    pub standing_lean_deg: [f64; 2],
    /// Extra hip flexion of a standing start (rad, positive folds the trunk
    /// over the thighs), uniform in this range. With a crouch and a lean
    /// back it makes a sitting start. `[0, 0]`, the default, adds none.
    #[serde(deserialize_with = "crate::error::exact")]
    pub standing_hip_flex: [f64; 2],
    /// Simulated time a standing start settles for (s); unset, as long as a
    /// fall (`settle_seconds`). A short settle keeps a leant start in the
    /// pose it was placed in, sitting, rather than lying where it tips to.
    pub standing_settle_seconds: Option<f64>,
}

impl Default for FallConfig {
    fn default() -> Self {
        Self {
            trunk_pitch_deg: 90.0,
            negative_pitch_share: None,
            drop_height: 0.4,
            settle_seconds: 2.0,
            pool_size: 1000,
            seed: 0,
            standing_start_probability: 0.0,
            standing_crouch: [-0.1, 0.1],
            standing_lean_deg: [0.0, 0.0],
            standing_hip_flex: [0.0, 0.0],
            standing_settle_seconds: None,
        }
    }
}

/// FRASA's domain randomisation: each part can be switched off or rescaled.
/// A range `[a, b]` draws uniformly; `[1, 1]` (or `enabled = false`) disables it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizationConfig {
    /// Master switch.
    pub enabled: bool,
    /// Control period ratio (scales the physics timestep).
    #[serde(deserialize_with = "crate::error::exact")]
    pub control_period_ratio: [f64; 2],
    /// Floor sliding friction.
    #[serde(deserialize_with = "crate::error::exact")]
    pub floor_friction: [f64; 2],
    /// Trunk mass (and inertia) factor.
    #[serde(deserialize_with = "crate::error::exact")]
    pub trunk_mass: [f64; 2],
    /// Trunk centre-of-mass offset on each axis (m), ±.
    pub trunk_com_offset: f64,
    /// Servo supply voltage (V), scaling gain, bias and force range over `nominal_voltage`.
    #[serde(deserialize_with = "crate::error::exact")]
    pub voltage: [f64; 2],
    /// Nominal servo voltage (V).
    pub nominal_voltage: f64,
    /// Joint damping factor.
    #[serde(deserialize_with = "crate::error::exact")]
    pub damping: [f64; 2],
    /// Joint friction loss factor.
    #[serde(deserialize_with = "crate::error::exact")]
    pub frictionloss: [f64; 2],
    /// Calibration offset of each joint's servo (degrees), ±.
    pub joint_offset_deg: f64,
}

impl Default for RandomizationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            control_period_ratio: [0.98, 1.02],
            floor_friction: [0.25, 1.5],
            trunk_mass: [0.8, 1.2],
            trunk_com_offset: 0.005,
            voltage: [13.8, 16.8],
            nominal_voltage: 15.0,
            damping: [0.8, 1.2],
            frictionloss: [0.8, 1.2],
            joint_offset_deg: 1.5,
        }
    }
}

impl RandomizationConfig {
    /// No randomisation at all.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }
}

impl FallRecoveryConfig {
    /// Number of physics substeps per control step for a model timestep.
    pub fn substeps(&self, timestep: f64) -> usize {
        ((self.control_dt / timestep).round() as usize).max(1)
    }

    /// The observation convention in force: the one set, else the default.
    pub fn observation_convention(&self) -> ObservationConvention {
        self.observation.unwrap_or_default()
    }

    /// Maximum number of control steps in an episode.
    pub fn max_steps(&self) -> usize {
        (self.episode_seconds / self.control_dt).round() as usize
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: f64, allowed: &str| {
            Err(EnvError::InvalidSetting {
                name: name.into(),
                value: value.to_string(),
                allowed: allowed.into(),
            })
        };
        let positive = [
            ("control_dt", self.control_dt),
            ("max_joint_velocity", self.max_joint_velocity),
            ("episode_seconds", self.episode_seconds),
            ("max_trunk_pitch_deg", self.max_trunk_pitch_deg),
            ("max_pitch_rate", self.max_pitch_rate),
            ("falls.settle_seconds", self.falls.settle_seconds),
            (
                "randomization.nominal_voltage",
                self.randomization.nominal_voltage,
            ),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be a positive finite number");
            }
        }
        for (name, v) in [
            ("observation_delay", self.observation_delay),
            ("velocity_window", self.velocity_window),
            ("falls.drop_height", self.falls.drop_height),
            (
                "randomization.trunk_com_offset",
                self.randomization.trunk_com_offset,
            ),
            (
                "randomization.joint_offset_deg",
                self.randomization.joint_offset_deg,
            ),
            (
                "falls.standing_settle_seconds",
                self.falls.standing_settle_seconds.unwrap_or(0.0),
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be a finite number >= 0");
            }
        }
        // Physical bounds: a control period a real servo loop can run at, and
        // episodes short enough to end (1e9 s would loop for ever).
        if !(1e-3..=1.0).contains(&self.control_dt) {
            return bad(
                "control_dt",
                self.control_dt,
                "must be in [0.001, 1] s (20 Hz is 0.05)",
            );
        }
        if self.episode_seconds > MAX_EPISODE_SECONDS {
            return bad(
                "episode_seconds",
                self.episode_seconds,
                &format!("must be at most {MAX_EPISODE_SECONDS} s"),
            );
        }
        if self.episode_seconds < self.control_dt {
            return bad(
                "episode_seconds",
                self.episode_seconds,
                &format!(
                    "must be at least one control period ({} s)",
                    self.control_dt
                ),
            );
        }
        for (name, v) in [
            ("falls.settle_seconds", self.falls.settle_seconds),
            (
                "falls.standing_settle_seconds",
                self.falls.standing_settle_seconds.unwrap_or(0.0),
            ),
        ] {
            if v > MAX_SETTLE_SECONDS {
                return bad(
                    name,
                    v,
                    &format!("must be at most {MAX_SETTLE_SECONDS} s (a fall settles in 2)"),
                );
            }
        }
        if self.falls.drop_height > MAX_DROP_HEIGHT {
            return bad(
                "falls.drop_height",
                self.falls.drop_height,
                &format!("must be at most {MAX_DROP_HEIGHT} m (the paper drops from 0.4)"),
            );
        }
        if !(0.0..=180.0).contains(&self.falls.trunk_pitch_deg) {
            return bad(
                "falls.trunk_pitch_deg",
                self.falls.trunk_pitch_deg,
                "must be in [0, 180]",
            );
        }
        if !(0.0..1.0).contains(&self.success_tolerance) {
            return bad(
                "success_tolerance",
                self.success_tolerance,
                "must be in [0, 1)",
            );
        }
        if !(0.0..=1.0).contains(&self.falls.standing_start_probability) {
            return bad(
                "falls.standing_start_probability",
                self.falls.standing_start_probability,
                "must be in [0, 1]",
            );
        }
        // Ranges [low, high] of the standing starts, each within its bounds.
        for (name, [lo, hi], min, max, unit) in [
            (
                "falls.standing_crouch",
                self.falls.standing_crouch,
                -1.0,
                1.0,
                "rad",
            ),
            (
                "falls.standing_hip_flex",
                self.falls.standing_hip_flex,
                -1.5,
                2.0,
                "rad",
            ),
            (
                "falls.standing_lean_deg",
                self.falls.standing_lean_deg,
                -90.0,
                90.0,
                "degrees",
            ),
        ] {
            if !(lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max) {
                return Err(EnvError::InvalidSetting {
                    name: name.into(),
                    value: format!("[{lo}, {hi}]"),
                    allowed: format!(
                        "a range [low, high] ({unit}) with {min} <= low <= high <= {max}"
                    ),
                });
            }
        }
        if let Some(share) = self.falls.negative_pitch_share
            && !(0.0..=1.0).contains(&share)
        {
            return bad("falls.negative_pitch_share", share, "must be in [0, 1]");
        }
        if self.falls.pool_size == 0 {
            return bad("falls.pool_size", 0.0, "must be at least 1");
        }
        let r = &self.randomization;
        for (name, [lo, hi]) in [
            ("randomization.control_period_ratio", r.control_period_ratio),
            ("randomization.floor_friction", r.floor_friction),
            ("randomization.trunk_mass", r.trunk_mass),
            ("randomization.voltage", r.voltage),
            ("randomization.damping", r.damping),
            ("randomization.frictionloss", r.frictionloss),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(EnvError::InvalidSetting {
                    name: name.into(),
                    value: format!("[{lo}, {hi}]"),
                    allowed: "a range [low, high] with 0 < low <= high".into(),
                });
            }
        }
        Ok(())
    }
}
