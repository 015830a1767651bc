//! Small continuous-control tasks on MuJoCo, built from MJCF strings, for
//! testing learners against the [`crate::Env`] trait quickly.

pub mod pendulum;

pub use pendulum::{Pendulum, PendulumConfig};
