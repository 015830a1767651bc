//! Small continuous-control tasks on MuJoCo, built from MJCF strings, for
//! testing learners against the [`crate::Env`] trait quickly.

mod pendulum;

pub use pendulum::{PENDULUM_MJCF, Pendulum, PendulumConfig};
