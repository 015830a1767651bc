//! The classic pendulum swing-up (Gymnasium's `Pendulum-v1`) on MuJoCo.
//!
//! A uniform rod of length 1 m and mass 1 kg hangs from a hinge (gravity
//! 10 m/s²), so that `θ̈ = 15 sin θ + 3 u` as in Gymnasium; `θ = 0` is
//! upright. The action is the motor torque `u ∈ [−2, 2]` N·m, held for one
//! 50 ms control step (5 RK4 steps of 10 ms); the angular velocity is
//! clipped to ±8 rad/s after each physics step. Observation
//! `[cos θ, sin θ, θ̇]`; reward `−(θ² + 0.1 θ̇² + 0.001 u²)` with θ wrapped
//! to [−π, π]; episodes start at `θ ~ U(−π, π)`, `θ̇ ~ U(−1, 1)` and are
//! truncated after 200 steps (never terminated). A random policy scores
//! about −1200 per episode, a good swing-up about −150.

use mujoco_rs::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::core::{Env, Info, Step};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;

/// The model: a rod hinged at the origin, pointing up at `θ = 0`, and a
/// torque motor. Its inertia about the hinge is m l² / 3 = 1/3.
pub const PENDULUM_MJCF: &str = r#"
<mujoco model="pendulum">
  <option timestep="0.01" gravity="0 0 -10" integrator="RK4"/>
  <worldbody>
    <body name="pole">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0.5" mass="1" diaginertia="0.0833333 0.0833333 0.0001"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 1" size="0.02" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
"#;

/// Settings of the pendulum task (Gymnasium's values as defaults).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PendulumConfig {
    /// Episode length in control steps.
    pub max_steps: usize,
    /// Largest torque (N·m): the action bound.
    pub max_torque: f32,
    /// Angular velocity clip (rad/s).
    pub max_speed: f64,
    /// Control period (s).
    pub control_dt: f64,
}

impl Default for PendulumConfig {
    fn default() -> Self {
        Self {
            max_steps: 200,
            max_torque: 2.0,
            max_speed: 8.0,
            control_dt: 0.05,
        }
    }
}

/// The pendulum swing-up env (see the module docs).
pub struct Pendulum {
    config: PendulumConfig,
    data: MjData<Box<MjModel>>,
    substeps: usize,
    rng: ChaCha8Rng,
    steps: usize,
    started: bool,
    observation_space: BoxSpace,
    action_space: BoxSpace,
}

fn wrap_angle(x: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    (x + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

impl Pendulum {
    /// The task with Gymnasium's settings.
    pub fn new() -> Result<Self> {
        Self::with_config(PendulumConfig::default())
    }

    /// The task with the given settings.
    pub fn with_config(config: PendulumConfig) -> Result<Self> {
        if config.max_steps == 0 {
            return Err(EnvError::InvalidSetting {
                name: "max_steps".into(),
                value: "0".into(),
                allowed: "must be at least 1".into(),
            });
        }
        for (name, v) in [
            ("max_torque", config.max_torque as f64),
            ("max_speed", config.max_speed),
            ("control_dt", config.control_dt),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EnvError::InvalidSetting {
                    name: name.into(),
                    value: v.to_string(),
                    allowed: "must be a positive finite number".into(),
                });
            }
        }
        let model = MjModel::from_xml_string(PENDULUM_MJCF).map_err(|e| EnvError::Mujoco {
            source_name: "the pendulum MJCF".into(),
            message: e.to_string(),
        })?;
        let substeps = ((config.control_dt / model.opt().timestep).round() as usize).max(1);
        let s = config.max_speed as f32;
        Ok(Self {
            observation_space: BoxSpace::new(vec![-1.0, -1.0, -s], vec![1.0, 1.0, s]),
            action_space: BoxSpace::uniform(1, -config.max_torque, config.max_torque),
            data: MjData::new(Box::new(model)),
            substeps,
            rng: ChaCha8Rng::seed_from_u64(0),
            steps: 0,
            started: false,
            config,
        })
    }

    /// The hinge angle (0 = upright) and angular velocity.
    pub fn state(&self) -> (f64, f64) {
        (self.data.qpos()[0], self.data.qvel()[0])
    }

    fn observe(&self) -> Vec<f32> {
        let (th, thdot) = self.state();
        vec![th.cos() as f32, th.sin() as f32, thdot as f32]
    }
}

impl Env for Pendulum {
    type Options = ();

    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>, _options: Option<&()>) -> Result<(Vec<f32>, Info)> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.data.reset();
        let th = self
            .rng
            .random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let thdot = self.rng.random_range(-1.0..1.0);
        self.data.qpos_mut()[0] = th;
        self.data.qvel_mut()[0] = thdot;
        self.data.forward();
        self.steps = 0;
        self.started = true;
        Ok((self.observe(), Info::default()))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.action_space.validate_action(action)?;
        if !self.started {
            return Err(EnvError::State(
                "step called before reset, or after the episode ended".into(),
            ));
        }
        let u = action[0].clamp(-self.config.max_torque, self.config.max_torque) as f64;
        let (th, thdot) = self.state();
        let reward = -(wrap_angle(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u);
        self.data.ctrl_mut()[0] = u;
        let vmax = self.config.max_speed;
        for _ in 0..self.substeps {
            self.data.step();
            let v = &mut self.data.qvel_mut()[0];
            *v = v.clamp(-vmax, vmax);
        }
        self.steps += 1;
        let truncated = self.steps >= self.config.max_steps;
        if truncated {
            self.started = false;
        }
        let mut info = Info::default();
        info.scalars
            .insert("angle", wrap_angle(self.data.qpos()[0]));
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated: false,
            truncated,
            info,
        })
    }
}
