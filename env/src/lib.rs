//! # robocraft-env
//!
//! The simulation side of RoboCraft: a Gymnasium-style [`Env`] trait with
//! [`BoxSpace`]s, the MuJoCo wrapper ([`sim`], [`CompiledRobot`]), the paper's
//! fall-recovery task ([`fall_recovery::FallRecoveryEnv`]), robot profiles
//! ([`profile`]) and where robots are found ([`robots`]), and a threaded
//! [`vector::VectorEnv`].
//!
//! Where things are:
//! - the reward: [`fall_recovery::reward`];
//! - the observation layout: [`fall_recovery::observation`];
//! - the initial falls and their cache: `fall_recovery/falls.rs` ([`fall_recovery::FallCache`]);
//! - domain randomisation: `fall_recovery/randomization.rs` ([`fall_recovery::Randomization`]);
//! - the design space, morphologies and their store: [`morphology`];
//! - the standing pose a robot is checked in and falls start from: [`standing`].

mod core;
pub mod error;
pub mod fall_recovery;
pub mod import;
pub mod morphology;
pub mod profile;
mod robot;
pub mod robots;
pub mod sim;
mod space;
pub mod standing;
pub mod tasks;
pub mod vector;

pub use crate::core::{Env, Info, Policy, Step};
pub use error::{EnvError, Result};
pub use profile::RobotProfile;
pub use robot::{CompiledRobot, RobotIndices};
pub use space::BoxSpace;

/// The MuJoCo bindings, for users who need the raw model or data.
pub use mujoco_rs;
