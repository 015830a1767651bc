//! FRASA's domain randomisation, drawn once per episode.
//!
//! Each episode runs on a private copy of the robot's model whose
//! randomised fields are first restored from the nominal model, then scaled:
//! physics timestep (the control period ratio), floor friction, trunk mass
//! and inertia, trunk centre of mass, servo voltage (scaling every servo's
//! gain, bias and force range), per-joint damping and friction loss. The
//! ±1.5° joint offsets are servo calibration errors: the env adds them to
//! the targets it sends, so the model is not touched for them.

use mujoco_rs::prelude::*;
use rand::Rng;

use super::config::RandomizationConfig;
use crate::robot::CompiledRobot;

/// One draw of the randomised quantities.
#[derive(Clone, Debug, PartialEq)]
pub struct Randomization {
    /// Physics timestep factor.
    pub timestep_ratio: f64,
    /// Floor sliding friction.
    pub floor_friction: f64,
    /// Trunk mass and inertia factor.
    pub trunk_mass: f64,
    /// Trunk centre-of-mass offset (m).
    pub trunk_com: [f64; 3],
    /// Servo voltage over its nominal value.
    pub voltage_ratio: f64,
    /// Damping factor per joint dof (in [`crate::robot::RobotIndices::joint_dofs`] order).
    pub damping: Vec<f64>,
    /// Friction loss factor per joint dof.
    pub frictionloss: Vec<f64>,
    /// Calibration offset per actuator (rad), added to its target.
    pub joint_offsets: Vec<f64>,
}

fn draw<R: Rng>(rng: &mut R, [lo, hi]: [f64; 2]) -> f64 {
    if lo < hi {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

fn sym<R: Rng>(rng: &mut R, half: f64) -> f64 {
    if half > 0.0 {
        rng.random_range(-half..=half)
    } else {
        0.0
    }
}

impl Randomization {
    /// The identity: nominal model, no offsets.
    pub fn nominal(robot: &CompiledRobot) -> Self {
        let ndof = robot.ids.joint_dofs.len();
        Self {
            timestep_ratio: 1.0,
            floor_friction: f64::NAN,
            trunk_mass: 1.0,
            trunk_com: [0.0; 3],
            voltage_ratio: 1.0,
            damping: vec![1.0; ndof],
            frictionloss: vec![1.0; ndof],
            joint_offsets: vec![0.0; robot.model.ffi().nu as usize],
        }
    }

    /// Draws one episode's randomisation (the nominal one if disabled).
    pub fn sample<R: Rng>(
        robot: &CompiledRobot,
        config: &RandomizationConfig,
        rng: &mut R,
    ) -> Self {
        if !config.enabled {
            return Self::nominal(robot);
        }
        let ndof = robot.ids.joint_dofs.len();
        let nu = robot.model.ffi().nu as usize;
        let offset = config.joint_offset_deg.to_radians();
        Self {
            timestep_ratio: draw(rng, config.control_period_ratio),
            floor_friction: draw(rng, config.floor_friction),
            trunk_mass: draw(rng, config.trunk_mass),
            trunk_com: [0; 3].map(|_| sym(rng, config.trunk_com_offset)),
            voltage_ratio: draw(rng, config.voltage) / config.nominal_voltage,
            damping: (0..ndof).map(|_| draw(rng, config.damping)).collect(),
            frictionloss: (0..ndof).map(|_| draw(rng, config.frictionloss)).collect(),
            joint_offsets: (0..nu).map(|_| sym(rng, offset)).collect(),
        }
    }

    /// Writes this draw into `model`, a copy of `robot.model` (every field it
    /// touches is first reset from the nominal model).
    pub fn apply(&self, robot: &CompiledRobot, model: &mut MjModel) {
        let nominal = &robot.model;
        let ids = &robot.ids;
        model.opt_mut().timestep = nominal.opt().timestep * self.timestep_ratio;
        for &g in &ids.floor_geoms {
            let mut f = nominal.geom_friction()[g];
            if self.floor_friction.is_finite() {
                f[0] = self.floor_friction;
            }
            model.geom_friction_mut()[g] = f;
        }
        let b = ids.base_body;
        model.body_mass_mut()[b] = nominal.body_mass()[b] * self.trunk_mass;
        model.body_inertia_mut()[b] = nominal.body_inertia()[b].map(|i| i * self.trunk_mass);
        let ipos = nominal.body_ipos()[b];
        model.body_ipos_mut()[b] = [0, 1, 2].map(|k| ipos[k] + self.trunk_com[k]);
        for a in 0..nominal.ffi().nu as usize {
            // A position servo: force = kp·(ctrl − q) − kv·q̇ = gain·ctrl + bias(q, q̇),
            // and a lower voltage scales all of it, force limits included.
            let v = self.voltage_ratio;
            let gain = nominal.actuator_gainprm()[a];
            let bias = nominal.actuator_biasprm()[a];
            let range = nominal.actuator_forcerange()[a];
            // SAFETY: a < nu; these arrays have one row per actuator.
            unsafe {
                let m = model.ffi_mut();
                *m.actuator_gainprm
                    .add(a * mujoco_rs::mujoco_c::mjNGAIN as usize) = gain[0] * v;
                let bp = m
                    .actuator_biasprm
                    .add(a * mujoco_rs::mujoco_c::mjNBIAS as usize);
                *bp.add(1) = bias[1] * v;
                *bp.add(2) = bias[2] * v;
            }
            model.actuator_forcerange_mut()[a] = [range[0] * v, range[1] * v];
        }
        for (k, &d) in ids.joint_dofs.iter().enumerate() {
            model.dof_damping_mut()[d] = nominal.dof_damping()[d] * self.damping[k];
            model.dof_frictionloss_mut()[d] = nominal.dof_frictionloss()[d] * self.frictionloss[k];
        }
    }
}
