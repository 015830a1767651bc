//! The 27-d observation and the per-substep history behind its delays.
//!
//! Layout (no morphology identifier), in the reference env's order:
//!
//! | index  | content |
//! |--------|---------|
//! | 0..5   | q: left sagittal joint angles, action order (rad) |
//! | 5..10  | q̇: finite difference of q over the last 30 ms of substeps (rad/s) |
//! | 10..15 | the current servo targets (rad) |
//! | 15..18 | trunk roll, pitch, yaw (rad), delayed |
//! | 18..21 | gyro (rad/s) |
//! | 21     | head height above the feet (m), delayed |
//! | 22..27 | a previous action (rad/s) |
//!
//! Two [`ObservationConvention`]s fill it. `Reference` (the default) is
//! what the public reference env's code computes, which is not what it
//! evidently meant (found by replaying the same states in both envs):
//! with a delay of D substeps (50 ms) and a velocity window of W (30 ms),
//! - q̇ is `(q_now − q[W−1 substeps ago]) / (W·dt)`: a (W−1)-substep
//!   difference over W substeps' time, 14/15 of the true mean velocity;
//! - trunk angles and head height are D−1 substeps old;
//! - the gyro is the live reading (the reference's history holds views of
//!   one sensor buffer, so its intended delay never happens);
//! - the head height is −10 whenever the head is below the feet;
//! - the last slot holds the action *before* the one just applied (the
//!   reference builds the observation before it stores the action).
//!
//! `Delayed` is what this project computed before the reference's code was
//! replayed, and what the policies trained before then expect: q̇ over W
//! substeps, trunk angles, gyro and head height all D substeps old (50 ms,
//! a real servo bus's latency: for sim-to-real work), the signed head
//! height, and the action just applied.

use std::f32::consts::PI;
use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::space::BoxSpace;

/// Which sensor delays and conventions fill the observation (see the
/// module docs). A checkpoint records the one it was trained with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationConvention {
    /// What the public reference env's code computes (its published
    /// policies need it); the default.
    #[default]
    Reference,
    /// Every sensor 50 ms old and the action just applied: this project's
    /// convention before the reference was replayed, kept for the policies
    /// trained on it and for sim-to-real work.
    Delayed,
}

impl ObservationConvention {
    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Delayed => "delayed",
        }
    }
}

impl std::fmt::Display for ObservationConvention {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ObservationConvention {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "reference" => Ok(Self::Reference),
            "delayed" => Ok(Self::Delayed),
            other => Err(format!(
                "unknown observation convention {other:?}: expected \"reference\" or \"delayed\""
            )),
        }
    }
}

/// The head height the reference env reports when the head is below the feet.
pub const REFERENCE_HEAD_BELOW_FEET: f32 = -10.0;

/// Observation size.
pub const OBS_DIM: usize = 27;
/// Joint angles.
pub const Q: Range<usize> = 0..5;
/// Joint velocities.
pub const QDOT: Range<usize> = 5..10;
/// Servo targets.
pub const TARGETS: Range<usize> = 10..15;
/// Trunk roll, pitch, yaw (delayed).
pub const RPY: Range<usize> = 15..18;
/// Gyro (delayed).
pub const GYRO: Range<usize> = 18..21;
/// Head height (delayed).
pub const HEAD_HEIGHT: usize = 21;
/// Previous action.
pub const PREV_ACTION: Range<usize> = 22..27;

/// The observation space: trunk angles within ±π (they are `atan2`s),
/// joint angles and their servo targets within one turn, ±2π (servo ranges
/// may pass ±π: bez1's and bez2's shoulder pitch reach −225°), velocities and
/// heights unbounded, previous action within the action bounds.
pub fn observation_space(max_joint_velocity: f32) -> BoxSpace {
    let inf = f32::INFINITY;
    let mut low = vec![-inf; OBS_DIM];
    let mut high = vec![inf; OBS_DIM];
    for i in Q.chain(TARGETS) {
        low[i] = -2.0 * PI;
        high[i] = 2.0 * PI;
    }
    for i in RPY {
        low[i] = -PI;
        high[i] = PI;
    }
    for i in PREV_ACTION {
        low[i] = -max_joint_velocity;
        high[i] = max_joint_velocity;
    }
    BoxSpace::new(low, high)
}

/// What is recorded after every substep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Left sagittal joint angles.
    pub q: [f64; 5],
    /// Trunk roll, pitch, yaw.
    pub rpy: [f64; 3],
    /// Gyro reading.
    pub gyro: [f64; 3],
    /// Head height above the feet.
    pub head_height: f64,
}

/// A ring of the most recent substep samples.
#[derive(Clone, Debug)]
pub struct History {
    samples: Vec<Sample>,
    newest: usize,
}

impl History {
    /// A history holding `capacity` samples, all equal to `first`.
    pub fn new(capacity: usize, first: Sample) -> Self {
        Self {
            samples: vec![first; capacity.max(1)],
            newest: 0,
        }
    }

    /// Records a new sample, dropping the oldest.
    #[inline]
    pub fn push(&mut self, s: Sample) {
        self.newest = (self.newest + 1) % self.samples.len();
        self.samples[self.newest] = s;
    }

    /// The sample `ago` substeps before the newest (clamped to the oldest kept).
    #[inline]
    pub fn ago(&self, ago: usize) -> &Sample {
        let n = self.samples.len();
        let ago = ago.min(n - 1);
        &self.samples[(self.newest + n - ago) % n]
    }

    /// The newest sample.
    pub fn newest(&self) -> &Sample {
        &self.samples[self.newest]
    }
}

/// What the observation is assembled from, besides the history.
#[derive(Clone, Copy, Debug)]
pub struct ObservationInputs<'a> {
    /// The joint angles now.
    pub q_now: &'a [f64; 5],
    /// The current servo targets.
    pub targets: &'a [f64; 5],
    /// The action just applied (zero at reset).
    pub last_action: &'a [f64; 5],
    /// The action applied before it (zero at reset and after one step).
    pub action_before_last: &'a [f64; 5],
    /// The delay of the delayed sensors (substeps).
    pub delay: usize,
    /// The window of the q̇ difference (substeps).
    pub window: usize,
    /// The substep length (s).
    pub dt: f64,
}

/// Assembles the observation under a convention (see the module docs).
pub fn assemble(
    history: &History,
    inputs: &ObservationInputs<'_>,
    convention: ObservationConvention,
) -> Vec<f32> {
    let ObservationInputs {
        q_now,
        targets,
        last_action,
        action_before_last,
        delay,
        window,
        dt,
    } = *inputs;
    let window = window.max(1);
    let reference = convention == ObservationConvention::Reference;
    // The reference keeps `n` samples and reads its oldest, `n - 1` substeps old.
    let (qdot_ago, delayed_ago, gyro_ago, action) = if reference {
        (window - 1, delay.saturating_sub(1), 0, action_before_last)
    } else {
        (window, delay, delay, last_action)
    };
    let mut obs = vec![0f32; OBS_DIM];
    let old = history.ago(qdot_ago);
    let delayed = history.ago(delayed_ago);
    let gyro = history.ago(gyro_ago);
    let span = window as f64 * dt;
    for i in 0..5 {
        obs[Q.start + i] = q_now[i] as f32;
        obs[QDOT.start + i] = ((q_now[i] - old.q[i]) / span) as f32;
        obs[TARGETS.start + i] = targets[i] as f32;
        obs[PREV_ACTION.start + i] = action[i] as f32;
    }
    for i in 0..3 {
        obs[RPY.start + i] = delayed.rpy[i] as f32;
        obs[GYRO.start + i] = gyro.gyro[i] as f32;
    }
    obs[HEAD_HEIGHT] = if reference && delayed.head_height < 0.0 {
        REFERENCE_HEAD_BELOW_FEET
    } else {
        delayed.head_height as f32
    };
    obs
}
