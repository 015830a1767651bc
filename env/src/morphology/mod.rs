//! The design space: morphology parameters applied to any humanoid MJCF.
//!
//! The morphology side of co-design (paper Section IV-B, Table I). A robot's
//! [`DesignSpace`] has, for each link group, size scales along X, Y and Z and
//! a mass scale, and for each joint group a servo-stiffness and a damping
//! scale; a left link and its right twin share one group. A *design point*
//! is one value per parameter (scale factors: the initial design is all
//! ones, the centre of the box); searchers see the box as `[0, 1]^d`.
//!
//! - `design_space.rs`: the [`DesignSpace`] type: its parameters and bounds,
//!   points and their normalised view;
//! - `parameter`: what one parameter scales ([`ParameterKind`]) and its
//!   record ([`Parameter`]);
//! - `groups`: the link and joint groups, from the profile or derived from
//!   the actuated joints ([`LinkGroupInfo`], [`JointGroupInfo`]);
//! - `describe`: what each parameter edits, in words, and the table
//!   `robocraft space` prints;
//! - `compile`: a point made into a [`CompiledRobot`] and its canonical XML
//!   (a [`Morphology`]);
//! - `apply.rs`: how a point edits the model through MuJoCo's own editor
//!   (`MjSpec`): primitive sizes or mesh scales, attachment points of child
//!   links, inertia following mass and size, servo gains and damping;
//! - `store.rs`: a folder keeping each morphology's canonical MJCF once, named
//!   by its SHA-256;
//! - `cache.rs`: compiled morphologies by point and by hash, thread-safe.
//!
//! Morphology-parameterised reset: the fall-recovery env already runs an
//! episode on any robot given in [`FallResetOptions::robot`], reuses its model
//! copy while the robot's hash is unchanged, and keys its fall cache by that
//! hash. A morphology is therefore passed as a compiled robot from the cache,
//! so the env stays independent of design spaces and a vector env's workers
//! can share one cache:
//!
//! ```no_run
//! # use robocraft_env::{Env, robots};
//! # use robocraft_env::fall_recovery::{FallRecoveryEnv, FallRecoveryConfig, FallResetOptions};
//! # use robocraft_env::morphology::MorphologyCache;
//! # fn main() -> robocraft_env::Result<()> {
//! let robot = robots::compile("uhg:sigmaban")?;
//! let cache = MorphologyCache::for_robot(robot.clone())?;
//! let point = cache.space().point_from(&[("knee.scale_z", 1.1)])?;
//! let mut env = FallRecoveryEnv::new(vec![robot], FallRecoveryConfig::default())?;
//! let (obs, _) = env.reset(Some(0), Some(&FallResetOptions::on(cache.get_or_compile(&point)?, None)))?;
//! # let _ = obs; Ok(()) }
//! ```
//!
//! [`CompiledRobot`]: crate::robot::CompiledRobot
//! [`FallResetOptions::robot`]: crate::fall_recovery::FallResetOptions

mod apply;
mod cache;
mod compile;
mod describe;
mod design_space;
mod groups;
mod parameter;
mod store;

pub use cache::{CacheStats, MorphologyCache};
pub use design_space::DesignSpace;
pub use groups::{JointGroupInfo, LinkGroupInfo};
pub use parameter::{Parameter, ParameterKind};
pub use store::{Morphology, MorphologyStore};
