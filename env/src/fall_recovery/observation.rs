//! The 27-d observation and the per-substep history behind its delays.
//!
//! Layout (no morphology identifier), in the reference env's order:
//!
//! | index  | content |
//! |--------|---------|
//! | 0..5   | q: left sagittal joint angles, action order (rad) |
//! | 5..10  | q̇: finite difference of q over the last 30 ms of substeps (rad/s) |
//! | 10..15 | the current servo targets (rad) |
//! | 15..18 | trunk roll, pitch, yaw, 50 ms old (rad) |
//! | 18..21 | gyro, 50 ms old (rad/s) |
//! | 21     | head height above the feet, 50 ms old (m) |
//! | 22..27 | the previous action (rad/s) |

use std::f32::consts::PI;
use std::ops::Range;

use crate::space::BoxSpace;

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

/// The observation space: angles within ±π, velocities and heights unbounded,
/// previous action within the action bounds.
pub fn observation_space(max_joint_velocity: f32) -> BoxSpace {
    let inf = f32::INFINITY;
    let mut low = vec![-inf; OBS_DIM];
    let mut high = vec![inf; OBS_DIM];
    for i in Q.chain(TARGETS).chain(RPY) {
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

/// Assembles the observation.
///
/// `delay` and `window` are in substeps; `dt` is the substep length.
pub fn assemble(
    history: &History,
    q_now: &[f64; 5],
    targets: &[f64; 5],
    previous_action: &[f64; 5],
    delay: usize,
    window: usize,
    dt: f64,
) -> Vec<f32> {
    let mut obs = vec![0f32; OBS_DIM];
    let old = history.ago(window);
    let delayed = history.ago(delay);
    let span = window.max(1) as f64 * dt;
    for i in 0..5 {
        obs[Q.start + i] = q_now[i] as f32;
        obs[QDOT.start + i] = ((q_now[i] - old.q[i]) / span) as f32;
        obs[TARGETS.start + i] = targets[i] as f32;
        obs[PREV_ACTION.start + i] = previous_action[i] as f32;
    }
    for i in 0..3 {
        obs[RPY.start + i] = delayed.rpy[i] as f32;
        obs[GYRO.start + i] = delayed.gyro[i] as f32;
    }
    obs[HEAD_HEIGHT] = delayed.head_height as f32;
    obs
}
