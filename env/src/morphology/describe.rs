//! A design space in words: what each parameter edits in the model (the
//! [`Parameter::edits`] text, with the element counts and current values it
//! changes) and the table `robocraft space` prints.

use std::collections::HashSet;

use mujoco_rs::prelude::*;

use super::groups::{JointGroupInfo, LinkGroupInfo, ModelNames};
use super::parameter::{Parameter, ParameterKind};
use crate::profile::RobotProfile;

/// The table of a design space: a header (robot, model file, counts) and one
/// line per parameter with its bounds and what it edits.
pub(super) fn table(
    profile: &RobotProfile,
    parameters: &[Parameter],
    link_groups: usize,
    joint_groups: usize,
) -> String {
    let mut out = format!(
        "design space of '{}' ({}): {} parameters, {} link groups, {} joint groups; initial design = all 1\n",
        profile.name,
        profile.mjcf_path().display(),
        parameters.len(),
        link_groups,
        joint_groups
    );
    out.push_str("size axes are the world axes of the rest pose (X forward, Y left, Z up)\n\n");
    let width = parameters
        .iter()
        .map(|p| p.name.len())
        .max()
        .unwrap_or(4)
        .max(9);
    out.push_str(&format!(
        "{:width$}  {:>6}  {:>6}  {}\n",
        "parameter", "low", "high", "edits"
    ));
    for p in parameters {
        out.push_str(&format!(
            "{:width$}  {:>6.3}  {:>6.3}  {}\n",
            p.name, p.low, p.high, p.edits
        ));
    }
    out
}

/// Items as a comma-separated list.
fn list(items: &[String]) -> String {
    items.join(", ")
}

/// What the parameter `kind` of link group `g` edits, in words.
pub(super) fn describe_link(
    model: &MjModel,
    names: &ModelNames,
    g: &LinkGroupInfo,
    kind: ParameterKind,
) -> String {
    let owned: HashSet<usize> = g
        .bodies
        .iter()
        .chain(&g.folded)
        .filter_map(|b| names.bodies.iter().position(|n| n == b))
        .collect();
    let bodies = if g.folded.is_empty() {
        format!("bodies {}", list(&g.bodies))
    } else {
        format!("bodies {} (+ welded {})", list(&g.bodies), list(&g.folded))
    };
    let mass: f64 = owned.iter().map(|&b| model.body_mass()[b]).sum();
    match kind {
        ParameterKind::Mass => format!(
            "mass of {bodies} (now {mass:.4} kg in all): <inertial> mass and inertia, or geom density"
        ),
        _ => {
            let axis = match kind {
                ParameterKind::ScaleX => "X",
                ParameterKind::ScaleY => "Y",
                _ => "Z",
            };
            let ngeom = model.ffi().ngeom as usize;
            let geoms: Vec<usize> = (0..ngeom)
                .filter(|&i| owned.contains(&(model.geom_bodyid()[i] as usize)))
                .collect();
            let meshes = geoms
                .iter()
                .filter(|&&i| model.geom_type()[i] == MjtGeomBase::mjGEOM_MESH)
                .count();
            let sites = (0..model.ffi().nsite as usize)
                .filter(|&i| owned.contains(&(model.site_bodyid()[i] as usize)))
                .count();
            let children = (1..model.ffi().nbody as usize)
                .filter(|&b| {
                    !owned.contains(&b) && owned.contains(&(model.body_parentid()[b] as usize))
                })
                .count();
            let joints = (0..model.ffi().njnt as usize)
                .filter(|&j| owned.contains(&(model.jnt_bodyid()[j] as usize)))
                .count();
            format!(
                "{axis} size of {bodies}: {} geoms ({} primitive sizes, {meshes} mesh scales), {sites} sites, {joints} \
                 joint anchors, {children} child attachments, inertia",
                geoms.len(),
                geoms.len() - meshes
            )
        }
    }
}

/// What the parameter `kind` of joint group `g` edits, in words.
pub(super) fn describe_joint(
    model: &MjModel,
    _names: &ModelNames,
    g: &JointGroupInfo,
    kind: ParameterKind,
) -> String {
    let joints: Vec<usize> = g
        .joints
        .iter()
        .filter_map(|j| model.name_to_id(MjtObjBase::mjOBJ_JOINT, j))
        .collect();
    match kind {
        ParameterKind::Stiffness => {
            let kps: Vec<String> = g
                .servos
                .iter()
                .filter_map(|s| model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, s))
                .map(|a| format!("{}", model.actuator_gainprm()[a][0]))
                .collect();
            if g.servos.is_empty() {
                format!(
                    "stiffness of joints {} (no position servo drives them: passive stiffness only)",
                    list(&g.joints)
                )
            } else {
                format!(
                    "kp of position servos {} (gainprm[0] = kp, biasprm[1] = -kp; now {})",
                    list(&g.servos),
                    kps.join(", ")
                )
            }
        }
        _ => {
            let damping: Vec<String> = joints
                .iter()
                .map(|&j| {
                    let dof = model.jnt_dofadr()[j];
                    if dof >= 0 {
                        format!("{}", model.dof_damping()[dof as usize])
                    } else {
                        "-".into()
                    }
                })
                .collect();
            format!(
                "damping of joints {} (now {})",
                list(&g.joints),
                damping.join(", ")
            )
        }
    }
}
