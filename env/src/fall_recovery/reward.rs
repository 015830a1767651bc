//! The fall-recovery reward: the unweighted sum of the paper's five terms.
//!
//! - `R_up = exp(−10 (h − 1.0)²)`, h the head height above the feet in metres
//!   (not normalised by the robot's height: this is why co-design grows taller robots);
//! - `R_pitch = [h > 0.4] · exp(−10 θ_pitch²)`;
//! - `R_vel = 0.1 · exp(−‖a_t‖)`, a_t the commanded joint velocities;
//! - `R_var = 0.05 · exp(−‖a_t − a_{t−1}‖)`;
//! - `R_collision = 0.1 · exp(−F_self)`, F_self the summed norm of the contact
//!   forces between two robot geoms (floor contacts excluded).
//!
//! Each step is at most 2.25.

use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

/// What the reward reads from the state after a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardInputs {
    /// Head height above the mean foot height (m).
    pub head_height: f64,
    /// Trunk pitch (rad).
    pub trunk_pitch: f64,
    /// The action applied (rad/s, after clipping).
    pub action: [f64; 5],
    /// The previous action.
    pub previous_action: [f64; 5],
    /// Summed norm of self-contact forces (N).
    pub self_collision_force: f64,
}

/// The five terms, kept apart for the info breakdown.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RewardTerms {
    /// Upright term.
    pub up: f64,
    /// Trunk alignment term.
    pub pitch: f64,
    /// Joint velocity term.
    pub vel: f64,
    /// Action variation term.
    pub var: f64,
    /// Self-collision term.
    pub collision: f64,
}

impl RewardTerms {
    /// Names of the terms in the info breakdown, in field order.
    pub const KEYS: [&'static str; 5] = [
        "reward/up",
        "reward/pitch",
        "reward/vel",
        "reward/var",
        "reward/collision",
    ];

    /// The reward: the unweighted sum.
    pub fn total(&self) -> f64 {
        self.up + self.pitch + self.vel + self.var + self.collision
    }

    /// The terms in [`Self::KEYS`] order.
    pub fn values(&self) -> [f64; 5] {
        [self.up, self.pitch, self.vel, self.var, self.collision]
    }
}

fn norm(v: impl Iterator<Item = f64>) -> f64 {
    v.map(|x| x * x).sum::<f64>().sqrt()
}

/// Computes the five terms.
pub fn reward_terms(x: &RewardInputs) -> RewardTerms {
    let h = x.head_height;
    RewardTerms {
        up: (-10.0 * (h - 1.0).powi(2)).exp(),
        pitch: if h > 0.4 {
            (-10.0 * x.trunk_pitch.powi(2)).exp()
        } else {
            0.0
        },
        vel: 0.1 * (-norm(x.action.iter().copied())).exp(),
        var: 0.05 * (-norm(x.action.iter().zip(&x.previous_action).map(|(a, b)| a - b))).exp(),
        collision: 0.1 * (-x.self_collision_force).exp(),
    }
}

/// F_self: the sum over contacts between two robot geoms (neither on the
/// world body) of the norm of the contact force's normal and tangential parts.
pub fn self_collision_force<M: ModelType>(data: &MjData<M>) -> f64 {
    let model: &MjModel = data.model();
    let geom_body = model.geom_bodyid();
    let ncon = data.ffi().ncon as usize;
    let mut total = 0.0;
    for i in 0..ncon {
        // SAFETY: i < ncon, the number of valid entries of the contact array.
        let c = unsafe { &*data.ffi().contact.add(i) };
        if c.geom[0] < 0 || c.geom[1] < 0 {
            continue;
        }
        let (b1, b2) = (geom_body[c.geom[0] as usize], geom_body[c.geom[1] as usize]);
        if b1 == 0 || b2 == 0 {
            continue;
        }
        let f = data.contact_force(i);
        total += norm(f[..3].iter().copied());
    }
    total
}
