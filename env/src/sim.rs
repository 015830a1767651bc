//! The MuJoCo simulation wrapper: loading and compiling robot models with
//! clear errors, the load-time fixes the public models need, the canonical
//! XML that names a model by content hash, and small frame helpers.
//!
//! Everything that touches MuJoCo's C structures lives here or in
//! [`crate::CompiledRobot`], so that the task code reads as the paper states it.

use std::path::Path;

use mujoco_rs::prelude::*;
use sha2::{Digest, Sha256};

use crate::error::{EnvError, Result};

pub use mujoco_rs::prelude::{MjData, MjModel, MjSpec};

/// Parses an MJCF file into an editable spec (MuJoCo's message on failure).
pub fn load_spec(path: &Path) -> Result<MjSpec> {
    if !path.exists() {
        return Err(EnvError::Mujoco {
            source_name: path.display().to_string(),
            message: "file not found".into(),
        });
    }
    MjSpec::from_xml(path).map_err(|e| EnvError::Mujoco {
        source_name: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Parses MJCF text into an editable spec.
pub fn load_spec_str(xml: &str, source_name: &str) -> Result<MjSpec> {
    MjSpec::from_xml_string(xml).map_err(|e| EnvError::Mujoco {
        source_name: source_name.into(),
        message: e.to_string(),
    })
}

/// Compiles a spec. A mesh MuJoCo rejects as too thin for a volume inertia
/// ("mesh volume is too small: NAME", e.g. NUGUS's foot shell) is switched to
/// `inertia="shell"` (MuJoCo's own advice) and the compile retried.
pub fn compile_spec(spec: &mut MjSpec, source_name: &str) -> Result<MjModel> {
    let mut fixed = Vec::new();
    loop {
        match spec.compile() {
            Ok(model) => return Ok(model),
            Err(e) => {
                let message = e.to_string();
                if let Some(mesh) = thin_mesh_name(&message)
                    && !fixed.contains(&mesh)
                    && let Some(m) = spec.mesh_mut(&mesh)
                {
                    m.set_inertia(mujoco_rs::mujoco_c::mjtMeshInertia::mjMESH_INERTIA_SHELL);
                    fixed.push(mesh);
                    continue;
                }
                return Err(EnvError::Mujoco {
                    source_name: source_name.into(),
                    message,
                });
            }
        }
    }
}

fn thin_mesh_name(message: &str) -> Option<String> {
    let rest = message.split("mesh volume is too small:").nth(1)?;
    let name = rest
        .split_whitespace()
        .next()?
        .trim_matches(|c: char| c == '\'' || c == '"' || c == '.');
    (!name.is_empty()).then(|| name.to_string())
}

/// The shortest physics timestep a model may have (s). Settling a fall
/// simulates 2 s, so 1e-5 s is 200 000 steps (seconds of work); the bundled
/// robots run at 0.002 s. Below this a fall or an episode would take hours.
pub const MIN_TIMESTEP: f64 = 1e-5;
/// The longest physics timestep a model may have (s): position servos and
/// contacts of a kid-size humanoid need milliseconds; 0.1 s is already two
/// control periods of the paper's 20 Hz loop. The env also requires the
/// timestep to be at most its control period.
pub const MAX_TIMESTEP: f64 = 0.1;

/// Checks a compiled model for values no simulation can run with, naming
/// the element, the field, the value and what is allowed: the timestep in
/// [[`MIN_TIMESTEP`], [`MAX_TIMESTEP`]], finite gravity, body positions,
/// orientations, masses and inertias (masses and inertias also >= 0), joint
/// ranges, stiffness, damping, armature and friction loss (>= 0), geom
/// sizes, positions and frictions, servo gains, biases and ranges; no
/// inverted joint, control or force range.
pub fn check_model(model: &MjModel, source_name: &str) -> Result<()> {
    let bad = |message: String| EnvError::Model {
        source_name: source_name.into(),
        message,
    };
    let timestep = model.opt().timestep;
    if !(timestep.is_finite() && (MIN_TIMESTEP..=MAX_TIMESTEP).contains(&timestep)) {
        return Err(bad(format!(
            "<option timestep> = {timestep} s must be in [{MIN_TIMESTEP}, {MAX_TIMESTEP}] s \
             (MuJoCo's default and the bundled robots' is 0.002)"
        )));
    }
    if let Some(g) = model.opt().gravity.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!(
            "<option gravity> holds {g}: gravity must be finite"
        )));
    }
    let name = |obj: MjtObjBase, kind: &str, id: usize| match model.id_to_name(obj, id) {
        Some(n) if !n.is_empty() => format!("{kind} '{n}'"),
        _ => format!("{kind} {id} (unnamed)"),
    };
    let finite = |values: &[f64]| values.iter().copied().find(|v| !v.is_finite());
    // (element kind, object type, field, values of each element, whether it must be >= 0)
    type Rows<'a> = Vec<(&'a str, MjtObjBase, &'a str, Vec<&'a [f64]>, bool)>;
    let rows: Rows = vec![
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "pos",
            model.body_pos().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "quat",
            model.body_quat().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "inertial pos",
            model.body_ipos().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "inertial quat",
            model.body_iquat().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "mass",
            model.body_mass().iter().map(std::slice::from_ref).collect(),
            true,
        ),
        (
            "body",
            MjtObjBase::mjOBJ_BODY,
            "diaginertia",
            model.body_inertia().iter().map(|v| &v[..]).collect(),
            true,
        ),
        (
            "joint",
            MjtObjBase::mjOBJ_JOINT,
            "range",
            model.jnt_range().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "joint",
            MjtObjBase::mjOBJ_JOINT,
            "stiffness",
            model
                .jnt_stiffness()
                .iter()
                .map(std::slice::from_ref)
                .collect(),
            true,
        ),
        (
            "geom",
            MjtObjBase::mjOBJ_GEOM,
            "size",
            model.geom_size().iter().map(|v| &v[..]).collect(),
            true,
        ),
        (
            "geom",
            MjtObjBase::mjOBJ_GEOM,
            "pos",
            model.geom_pos().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "geom",
            MjtObjBase::mjOBJ_GEOM,
            "quat",
            model.geom_quat().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "geom",
            MjtObjBase::mjOBJ_GEOM,
            "friction",
            model.geom_friction().iter().map(|v| &v[..]).collect(),
            true,
        ),
        (
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "gainprm",
            model.actuator_gainprm().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "biasprm",
            model.actuator_biasprm().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "ctrlrange",
            model.actuator_ctrlrange().iter().map(|v| &v[..]).collect(),
            false,
        ),
        (
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "forcerange",
            model.actuator_forcerange().iter().map(|v| &v[..]).collect(),
            false,
        ),
    ];
    for (kind, obj, field, values, non_negative) in rows {
        for (id, v) in values.iter().enumerate() {
            if let Some(x) = finite(v) {
                return Err(bad(format!(
                    "{} has {field} {v:?}: {x} is not a finite number",
                    name(obj, kind, id)
                )));
            }
            if non_negative && let Some(x) = v.iter().find(|x| **x < 0.0) {
                return Err(bad(format!(
                    "{} has {field} {v:?}: {x} is negative (must be >= 0)",
                    name(obj, kind, id)
                )));
            }
        }
    }
    // Joint dof properties, named by their joint.
    let dof_joint = model.dof_jntid();
    for (field, values) in [
        ("damping", model.dof_damping()),
        ("armature", model.dof_armature()),
        ("frictionloss", model.dof_frictionloss()),
    ] {
        for (d, &x) in values.iter().enumerate() {
            if !(x.is_finite() && x >= 0.0) {
                let j = dof_joint[d].max(0) as usize;
                return Err(bad(format!(
                    "{} has {field} {x}: it must be a finite number >= 0",
                    name(MjtObjBase::mjOBJ_JOINT, "joint", j)
                )));
            }
        }
    }
    // MuJoCo takes a range written high-to-low as "no range" (the joint or
    // servo silently becomes unlimited), so any inverted range is refused.
    let inverted = |kind: &str, obj, field: &str, ranges: &[[f64; 2]]| {
        ranges
            .iter()
            .enumerate()
            .find(|(_, [lo, hi])| lo > hi)
            .map(|(i, [lo, hi])| {
                bad(format!(
                    "{} has {field} [{lo}, {hi}]: the lower bound is above the upper one, which \
                     MuJoCo would silently take as no limit (write it as [{hi}, {lo}])",
                    name(obj, kind, i)
                ))
            })
    };
    if let Some(e) = [
        inverted("joint", MjtObjBase::mjOBJ_JOINT, "range", model.jnt_range()),
        inverted(
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "ctrlrange",
            model.actuator_ctrlrange(),
        ),
        inverted(
            "actuator",
            MjtObjBase::mjOBJ_ACTUATOR,
            "forcerange",
            model.actuator_forcerange(),
        ),
    ]
    .into_iter()
    .flatten()
    .next()
    {
        return Err(e);
    }
    Ok(())
}

/// Whether the spec's world body already holds a plane (a floor).
pub fn has_floor(spec: &MjSpec) -> bool {
    spec.geom_iter()
        .any(|g| g.type_() == MjtGeomBase::mjGEOM_PLANE)
}

/// Adds a floor plane named `floor` (and a light) to a spec that has none:
/// the bundled robot files hold the robot alone.
pub fn add_floor(spec: &mut MjSpec) {
    let world = spec.world_body_mut();
    let floor = world.add_geom();
    floor.set_type(MjtGeomBase::mjGEOM_PLANE);
    *floor.size_mut() = [0.0, 0.0, 0.05];
    let _ = floor.set_name("floor");
    let light = world.add_light();
    *light.pos_mut() = [0.0, 0.0, 3.5];
}

/// Smallest arena (bytes) a robot model gets. MuJoCo sizes the arena from
/// the model when `<size memory>` is unset, and a humanoid lying on the floor
/// in a tangle can need more contacts than that estimate allows; running out
/// is a fatal MuJoCo error, so every robot gets at least this much.
pub const MIN_ARENA_BYTES: u64 = 64 << 20;

/// Raises the spec's arena to [`MIN_ARENA_BYTES`] unless it asks for more.
pub fn ensure_arena(spec: &mut MjSpec) {
    if (spec.memory() as i128) < MIN_ARENA_BYTES as i128 {
        spec.set_memory(MIN_ARENA_BYTES as _);
    }
}

/// MuJoCo's own XML of a compiled spec: the canonical text of a model.
pub fn canonical_xml(spec: &MjSpec) -> Result<String> {
    let mut size = 1 << 20;
    loop {
        match spec.save_xml_string(size) {
            Ok(s) => return Ok(s),
            Err(MjEditError::XmlBufferTooSmall { required_size }) => size = required_size + 1,
            Err(e) => {
                return Err(EnvError::Other(format!(
                    "MuJoCo could not write the model's XML: {e}"
                )));
            }
        }
    }
}

/// SHA-256 of `text`, as lowercase hex: the name of a model file.
pub fn content_hash(text: &str) -> String {
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Rotation matrix (row-major, `v_parent = R v_local`) of a MuJoCo
/// quaternion (w, x, y, z), normalised first; the zero quaternion gives the identity.
pub fn quat_to_mat(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = if n > 0.0 {
        q.map(|c| c / n)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Roll, pitch and yaw of a rotation matrix (row-major, MuJoCo's `xmat`), as
/// the reference env defines them: `pitch = −atan2(R[6], R[8])`,
/// `roll = atan2(R[7], R[8])`, `yaw = atan2(R[3], R[0])`.
#[inline]
pub fn trunk_rpy(r: &[f64; 9]) -> [f64; 3] {
    [r[7].atan2(r[8]), -r[6].atan2(r[8]), r[3].atan2(r[0])]
}
