//! Small tasks for testing learners against the [`crate::Env`] trait
//! quickly: the pendulum swing-up on MuJoCo (does it learn?) and a task
//! whose action value is known in closed form (do its critics converge to
//! the right number?).

mod known_value;
mod pendulum;

pub use known_value::{KnownValue, KnownValueConfig};
pub use pendulum::{PENDULUM_MJCF, Pendulum, PendulumConfig};
