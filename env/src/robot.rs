//! A compiled robot: its profile, its MuJoCo model, the content hash that
//! names it, and the indices the env reads every step, resolved once.
//!
//! [`CompiledRobot::from_profile`] loads the MJCF a profile names (adding a
//! floor when the file is the robot alone, applying the mesh-inertia fix the
//! public NUGUS model needs) and checks that every site, sensor and actuator
//! the profile names exists, with an error naming the missing one.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::sim;

/// Indices into the model, resolved from the profile's names.
#[derive(Clone, Debug)]
pub struct RobotIndices {
    /// Site giving trunk orientation.
    pub trunk_site: usize,
    /// Head (camera) site.
    pub camera_site: usize,
    /// Foot sites (left, right).
    pub foot_sites: [usize; 2],
    /// Start of the gyro's 3 values in `sensordata`.
    pub gyro_adr: usize,
    /// Left sagittal actuators, in action order.
    pub left_actuators: [usize; 5],
    /// Right sagittal actuators, in action order.
    pub right_actuators: [usize; 5],
    /// `qpos` address of each left sagittal joint (the observation's q).
    pub left_qpos: [usize; 5],
    /// Shoulder roll actuators with their fixed targets.
    pub shoulder_roll: Vec<(usize, f64)>,
    /// `qpos` address of the free joint (7 values: position, quaternion).
    pub free_qpos: usize,
    /// `qvel` address of the free joint (6 values).
    pub free_dof: usize,
    /// The floating base body (the trunk).
    pub base_body: usize,
    /// The floor geom(s): planes of the world body.
    pub floor_geoms: Vec<usize>,
    /// `qpos` address of the joint each actuator drives (`None` if not a joint actuator).
    pub actuator_qpos: Vec<Option<usize>>,
    /// Every joint dof of the robot except the free joint's.
    pub joint_dofs: Vec<usize>,
}

/// A robot (an initial design or a morphology of one), compiled and ready to simulate.
pub struct CompiledRobot {
    /// The profile it was built from.
    pub profile: Arc<RobotProfile>,
    /// The compiled model (nominal: no domain randomisation applied).
    pub model: MjModel,
    /// SHA-256 of MuJoCo's canonical XML of the model.
    pub hash: String,
    /// Resolved indices.
    pub ids: RobotIndices,
}

impl std::fmt::Debug for CompiledRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CompiledRobot")
            .field("name", &self.profile.name)
            .field("hash", &self.hash)
            .finish_non_exhaustive()
    }
}

impl CompiledRobot {
    /// Loads and compiles the profile's MJCF.
    pub fn from_profile(profile: Arc<RobotProfile>) -> Result<Arc<Self>> {
        let path = profile.mjcf_path();
        let mut spec = sim::load_spec(&path)?;
        Self::from_spec(profile, &mut spec, &path.display().to_string())
    }

    /// Compiles an (edited) spec of the profile's robot: the design space
    /// uses this for morphologies.
    pub fn from_spec(
        profile: Arc<RobotProfile>,
        spec: &mut MjSpec,
        source_name: &str,
    ) -> Result<Arc<Self>> {
        profile.check()?;
        if !sim::has_floor(spec) {
            sim::add_floor(spec);
        }
        sim::ensure_arena(spec);
        let model = sim::compile_spec(spec, source_name)?;
        sim::check_model(&model, source_name)?;
        let xml = sim::canonical_xml(spec)?;
        let hash = sim::content_hash(&xml);
        let ids = resolve(&profile, &model, source_name)?;
        Ok(Arc::new(Self {
            profile,
            model,
            hash,
            ids,
        }))
    }

    /// Total mass of the robot (kg).
    pub fn mass(&self) -> f64 {
        self.model.body_mass().iter().sum()
    }
}

fn resolve(profile: &RobotProfile, model: &MjModel, source_name: &str) -> Result<RobotIndices> {
    // The most basic requirement first: a model without a floating base is
    // not a humanoid that can fall, whatever its names.
    if !(0..model.ffi().njnt as usize).any(|j| model.jnt_type()[j] == MjtJoint::mjJNT_FREE) {
        return Err(EnvError::Mujoco {
            source_name: source_name.into(),
            message: format!(
                "the model has no free joint: a robot for fall recovery needs a floating base \
                 (<freejoint name=\"{}\"/> in its root body; the profile's field 'free_joint' names it)",
                profile.free_joint
            ),
        });
    }
    let missing = |kind: &'static str, name: &str, field: &str| EnvError::MissingElement {
        profile: profile.name.clone(),
        kind,
        name: name.into(),
        field: field.into(),
        model: source_name.into(),
    };
    let find = |obj: MjtObjBase, kind: &'static str, name: &str, field: &str| {
        model
            .name_to_id(obj, name)
            .ok_or_else(|| missing(kind, name, field))
    };
    let site = |name: &str, field: &str| find(MjtObjBase::mjOBJ_SITE, "site", name, field);
    let trunk_site = site(&profile.sites.trunk, "sites.trunk")?;
    let camera_site = site(&profile.sites.camera, "sites.camera")?;
    let foot_sites = [
        site(&profile.sites.left_foot, "sites.left_foot")?,
        site(&profile.sites.right_foot, "sites.right_foot")?,
    ];
    let gyro = find(
        MjtObjBase::mjOBJ_SENSOR,
        "sensor",
        &profile.sensors.gyro,
        "sensors.gyro",
    )?;
    let gyro_dim = model.sensor_dim()[gyro];
    let gyro_type = model.sensor_type()[gyro];
    if gyro_dim != 3 || gyro_type != MjtSensor::mjSENS_GYRO {
        return Err(EnvError::Profile {
            path: profile.file_path(),
            message: format!(
                "sensor '{}' named in field 'sensors.gyro' is a {gyro_type:?} of {gyro_dim} values in \
                 model {source_name}: it must be a 3-axis gyro (<gyro site=\"...\"/>, mjSENS_GYRO)",
                profile.sensors.gyro
            ),
        });
    }
    let gyro_adr = model.sensor_adr()[gyro] as usize;

    let actuator_qpos: Vec<Option<usize>> = (0..model.ffi().nu as usize)
        .map(|a| {
            let [jnt, _] = model.actuator_trnid()[a];
            (model.actuator_trntype()[a] == MjtTrn::mjTRN_JOINT && jnt >= 0)
                .then(|| model.jnt_qposadr()[jnt as usize] as usize)
        })
        .collect();
    let actuator = |name: &str, field: String| -> Result<usize> {
        let id = find(MjtObjBase::mjOBJ_ACTUATOR, "actuator", name, &field)?;
        if actuator_qpos[id].is_none() {
            return Err(EnvError::Profile {
                path: profile.file_path(),
                message: format!("actuator '{name}' in field '{field}' does not drive a joint"),
            });
        }
        Ok(id)
    };
    let mut left_actuators = [0; 5];
    let mut right_actuators = [0; 5];
    for i in 0..5 {
        left_actuators[i] = actuator(&profile.actuators.left[i], format!("actuators.left[{i}]"))?;
        right_actuators[i] =
            actuator(&profile.actuators.right[i], format!("actuators.right[{i}]"))?;
    }
    let left_qpos = left_actuators.map(|a| actuator_qpos[a].expect("checked above"));
    // Shoulder roll actuators are optional: a robot without them keeps the
    // default names and skips them; names the profile sets must exist.
    let defaults = crate::profile::ActuatorNames::default().shoulder_roll;
    let optional = profile.actuators.shoulder_roll == defaults;
    let mut shoulder_roll = Vec::new();
    for (i, (name, &t)) in profile
        .actuators
        .shoulder_roll
        .iter()
        .zip(&profile.actuators.shoulder_roll_targets)
        .enumerate()
    {
        match model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name) {
            Some(id) => shoulder_roll.push((id, t)),
            None if optional => {}
            None => {
                return Err(missing(
                    "actuator",
                    name,
                    &format!("actuators.shoulder_roll[{i}]"),
                ));
            }
        }
    }

    let free = find(
        MjtObjBase::mjOBJ_JOINT,
        "joint",
        &profile.free_joint,
        "free_joint",
    )?;
    if model.jnt_type()[free] != MjtJoint::mjJNT_FREE {
        return Err(EnvError::Profile {
            path: profile.file_path(),
            message: format!(
                "joint '{}' in field 'free_joint' is not a free joint: the robot needs a floating base",
                profile.free_joint
            ),
        });
    }
    let free_qpos = model.jnt_qposadr()[free] as usize;
    let free_dof = model.jnt_dofadr()[free] as usize;
    let base_body = model.jnt_bodyid()[free] as usize;
    let floor_geoms = (0..model.ffi().ngeom as usize)
        .filter(|&g| {
            model.geom_bodyid()[g] == 0 && model.geom_type()[g] == MjtGeomBase::mjGEOM_PLANE
        })
        .collect();
    let joint_dofs = (0..model.ffi().nv as usize)
        .filter(|&d| !(free_dof..free_dof + 6).contains(&d))
        .collect();
    Ok(RobotIndices {
        trunk_site,
        camera_site,
        foot_sites,
        gyro_adr,
        left_actuators,
        right_actuators,
        left_qpos,
        shoulder_roll,
        free_qpos,
        free_dof,
        base_body,
        floor_geoms,
        actuator_qpos,
        joint_dofs,
    })
}
