//! The link and joint groups of a design space: which bodies and joints
//! share parameters.
//!
//! Groups come from the profile (`link_groups`, `joint_groups`); a profile
//! that lists none gets them derived from the actuated joints:
//! - link group `torso`: the floating base body (the body of the free joint);
//! - for every actuated pair `left_<j>` / `right_<j>`: link group `<j>` = the
//!   two bodies those joints move (a left link and its right twin share
//!   parameters), and joint group `<j>` = the two joints;
//! - an actuated joint without a twin (e.g. `head_yaw`) makes a group of its
//!   own, named after it;
//! - a body moved by two actuated joints belongs to the first group that
//!   claims it (in actuator order); a body without joints folds into the
//!   link of its parent.
//!
//! A joint group's stiffness is the kp of the position servos driving its
//! joints; [`JointGroupInfo::servos`] lists them.

use std::collections::{HashMap, HashSet};

use mujoco_rs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;

/// A group of links scaled together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkGroupInfo {
    /// Group name.
    pub name: String,
    /// The bodies the group names (one, or a left body and its right twin).
    pub bodies: Vec<String>,
    /// Bodies without joints welded to those, which follow them.
    pub folded: Vec<String>,
}

/// A group of joints whose servo stiffness and damping scale together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointGroupInfo {
    /// Group name.
    pub name: String,
    /// The joints.
    pub joints: Vec<String>,
    /// The position servos driving them (their kp is the stiffness).
    pub servos: Vec<String>,
}

/// The link groups of `profile`'s model `model`: those the profile lists, or,
/// if it lists none, derived from the actuated joints (see the module docs).
pub(super) fn link_groups(
    profile: &RobotProfile,
    model: &MjModel,
    names: &ModelNames,
) -> Result<Vec<LinkGroupInfo>> {
    if profile.link_groups.is_empty() {
        derive_link_groups(profile, model, names)
    } else {
        listed_link_groups(profile, model, names)
    }
}

/// The joint groups of `profile`'s model `model` (listed or derived, as for
/// [`link_groups`]), each with the position servos that drive it.
pub(super) fn joint_groups(
    profile: &RobotProfile,
    model: &MjModel,
    names: &ModelNames,
) -> Result<Vec<JointGroupInfo>> {
    let joint_groups = if profile.joint_groups.is_empty() {
        derive_joint_groups(model, names)
    } else {
        listed_joint_groups(profile, model, names)?
    };
    Ok(joint_groups
        .into_iter()
        .map(|(name, joints)| {
            let servos = servos_of(model, names, &joints);
            JointGroupInfo {
                name,
                joints,
                servos,
            }
        })
        .collect())
}

/// An error in the profile of a robot, naming the profile's file.
pub(super) fn profile_error(profile: &RobotProfile, message: String) -> EnvError {
    EnvError::Profile {
        path: profile.file_path(),
        message: format!("robot '{}': {message}", profile.name),
    }
}

/// The names of a model's bodies and joints, by id (`""` for an unnamed one).
pub(super) struct ModelNames {
    /// Body names, by body id (0: the world).
    pub(super) bodies: Vec<String>,
    /// Joint names, by joint id.
    pub(super) joints: Vec<String>,
}

impl ModelNames {
    /// The names of `model`'s bodies and joints.
    pub(super) fn of(model: &MjModel) -> Self {
        let name = |obj, i| model.id_to_name(obj, i).unwrap_or("").to_string();
        Self {
            bodies: (0..model.ffi().nbody as usize)
                .map(|i| name(MjtObjBase::mjOBJ_BODY, i))
                .collect(),
            joints: (0..model.ffi().njnt as usize)
                .map(|i| name(MjtObjBase::mjOBJ_JOINT, i))
                .collect(),
        }
    }
}

/// Actuated joints (joint transmissions), in actuator order, without repeats.
fn actuated_joints(model: &MjModel) -> Vec<usize> {
    let mut seen = HashSet::new();
    let mut out = Vec::new();
    for a in 0..model.ffi().nu as usize {
        if matches!(
            model.actuator_trntype()[a],
            MjtTrn::mjTRN_JOINT | MjtTrn::mjTRN_JOINTINPARENT
        ) {
            let j = model.actuator_trnid()[a][0];
            if j >= 0 && seen.insert(j as usize) {
                out.push(j as usize);
            }
        }
    }
    out
}

/// Pairs `left_<j>` / `right_<j>` of the given joints into groups `<j>`;
/// a joint without a twin is a group of its own.
fn pair_joints(joints: &[usize], names: &ModelNames) -> Vec<(String, Vec<usize>)> {
    let by_name: HashMap<&str, usize> = joints
        .iter()
        .map(|&j| (names.joints[j].as_str(), j))
        .collect();
    let mut groups = Vec::new();
    let mut done = HashSet::new();
    for &j in joints {
        if done.contains(&j) {
            continue;
        }
        let name = names.joints[j].as_str();
        let twin = if let Some(rest) = name.strip_prefix("left_") {
            by_name
                .get(format!("right_{rest}").as_str())
                .map(|&t| (rest, j, t))
        } else if let Some(rest) = name.strip_prefix("right_") {
            by_name
                .get(format!("left_{rest}").as_str())
                .map(|&t| (rest, t, j))
        } else {
            None
        };
        match twin {
            Some((rest, l, r)) => {
                done.insert(l);
                done.insert(r);
                groups.push((rest.to_string(), vec![l, r]));
            }
            None => {
                done.insert(j);
                groups.push((name.to_string(), vec![j]));
            }
        }
    }
    groups
}

fn base_body(profile: &RobotProfile, model: &MjModel) -> Result<usize> {
    let j = model
        .name_to_id(MjtObjBase::mjOBJ_JOINT, &profile.free_joint)
        .ok_or_else(|| EnvError::MissingElement {
            profile: profile.name.clone(),
            kind: "joint",
            name: profile.free_joint.clone(),
            field: "free_joint".into(),
            model: profile.mjcf_path().display().to_string(),
        })?;
    Ok(model.jnt_bodyid()[j] as usize)
}

fn derive_link_groups(
    profile: &RobotProfile,
    model: &MjModel,
    names: &ModelNames,
) -> Result<Vec<LinkGroupInfo>> {
    let base = base_body(profile, model)?;
    let mut claimed = HashSet::from([base]);
    let mut groups = vec![(base, "torso".to_string(), vec![base])];
    for (name, joints) in pair_joints(&actuated_joints(model), names) {
        let bodies: Vec<usize> = joints
            .iter()
            .map(|&j| model.jnt_bodyid()[j] as usize)
            .filter(|&b| claimed.insert(b))
            .collect();
        if bodies.is_empty() {
            continue;
        }
        if let Some(&b) = bodies.iter().find(|&&b| names.bodies[b].is_empty()) {
            return Err(profile_error(
                profile,
                format!(
                    "the body moved by joint '{}' has no name, so the design space cannot name it: name the body \
                     in the MJCF or list 'link_groups' in the profile (body id {b})",
                    names.joints[joints[0]]
                ),
            ));
        }
        groups.push((bodies[0], name, bodies));
    }
    // Tree order (torso first) reads better than actuator order.
    groups.sort_by_key(|(first, _, _)| *first);
    let named: Vec<(String, Vec<usize>)> = groups.into_iter().map(|(_, n, b)| (n, b)).collect();
    Ok(with_folded(model, names, named))
}

fn listed_link_groups(
    profile: &RobotProfile,
    model: &MjModel,
    names: &ModelNames,
) -> Result<Vec<LinkGroupInfo>> {
    let mut owner: HashMap<usize, String> = HashMap::new();
    let mut groups = Vec::new();
    for (i, g) in profile.link_groups.iter().enumerate() {
        check_listed_group(
            profile,
            ("link_groups", i, "bodies"),
            &g.name,
            g.bodies.len(),
        )?;
        let mut bodies = Vec::new();
        for (k, b) in g.bodies.iter().enumerate() {
            let id = model.name_to_id(MjtObjBase::mjOBJ_BODY, b).ok_or_else(|| {
                EnvError::MissingElement {
                    profile: profile.name.clone(),
                    kind: "body",
                    name: b.clone(),
                    field: format!("link_groups[{i}].bodies[{k}]"),
                    model: profile.mjcf_path().display().to_string(),
                }
            })?;
            if id == 0 {
                return Err(profile_error(
                    profile,
                    format!("field 'link_groups[{i}].bodies[{k}]' names the world body"),
                ));
            }
            if let Some(other) = owner.insert(id, g.name.clone()) {
                return Err(profile_error(
                    profile,
                    format!(
                        "body '{b}' is in link groups '{other}' and '{}': a body belongs to one group",
                        g.name
                    ),
                ));
            }
            bodies.push(id);
        }
        groups.push((g.name.clone(), bodies));
    }
    Ok(with_folded(model, names, groups))
}

/// Checks group `i` of a profile's list (`(list, i, members)`: e.g.
/// `link_groups[i]`, whose members are `bodies`): a name that the design
/// space's parameter names can carry (non-empty, no '.', '=' or spaces)
/// and at least one member.
fn check_listed_group(
    profile: &RobotProfile,
    (list, i, members): (&str, usize, &str),
    name: &str,
    count: usize,
) -> Result<()> {
    if name.is_empty() || name.contains(['.', '=', ' ']) {
        return Err(profile_error(
            profile,
            format!(
                "field '{list}[{i}].name' = '{name}' must be a non-empty name without '.', '=' or spaces"
            ),
        ));
    }
    if count == 0 {
        return Err(profile_error(
            profile,
            format!("field '{list}[{i}].{members}' of group '{name}' is empty"),
        ));
    }
    Ok(())
}

/// Adds to each group the bodies without joints that fold into it.
fn with_folded(
    model: &MjModel,
    names: &ModelNames,
    groups: Vec<(String, Vec<usize>)>,
) -> Vec<LinkGroupInfo> {
    let nbody = model.ffi().nbody as usize;
    let mut owner: Vec<Option<usize>> = vec![None; nbody];
    for (g, (_, bodies)) in groups.iter().enumerate() {
        for &b in bodies {
            owner[b] = Some(g);
        }
    }
    let mut folded: Vec<Vec<String>> = vec![Vec::new(); groups.len()];
    // Parents come before children in MuJoCo's body order.
    for b in 1..nbody {
        if owner[b].is_some() || model.body_jntnum()[b] > 0 {
            continue;
        }
        let parent = model.body_parentid()[b] as usize;
        if parent != 0
            && let Some(g) = owner[parent]
        {
            owner[b] = Some(g);
            folded[g].push(display_body(names, b));
        }
    }
    groups
        .into_iter()
        .zip(folded)
        .map(|((name, bodies), folded)| LinkGroupInfo {
            name,
            bodies: bodies.iter().map(|&b| names.bodies[b].clone()).collect(),
            folded,
        })
        .collect()
}

fn display_body(names: &ModelNames, b: usize) -> String {
    if names.bodies[b].is_empty() {
        format!("(body {b})")
    } else {
        names.bodies[b].clone()
    }
}

fn derive_joint_groups(model: &MjModel, names: &ModelNames) -> Vec<(String, Vec<String>)> {
    let mut joints = actuated_joints(model);
    joints.sort_unstable();
    pair_joints(&joints, names)
        .into_iter()
        .map(|(n, js)| (n, js.iter().map(|&j| names.joints[j].clone()).collect()))
        .collect()
}

fn listed_joint_groups(
    profile: &RobotProfile,
    model: &MjModel,
    _names: &ModelNames,
) -> Result<Vec<(String, Vec<String>)>> {
    let mut seen: HashMap<&str, &str> = HashMap::new();
    let mut out = Vec::new();
    for (i, g) in profile.joint_groups.iter().enumerate() {
        check_listed_group(
            profile,
            ("joint_groups", i, "joints"),
            &g.name,
            g.joints.len(),
        )?;
        for (k, j) in g.joints.iter().enumerate() {
            if model.name_to_id(MjtObjBase::mjOBJ_JOINT, j).is_none() {
                return Err(EnvError::MissingElement {
                    profile: profile.name.clone(),
                    kind: "joint",
                    name: j.clone(),
                    field: format!("joint_groups[{i}].joints[{k}]"),
                    model: profile.mjcf_path().display().to_string(),
                });
            }
            if let Some(other) = seen.insert(j, &g.name) {
                return Err(profile_error(
                    profile,
                    format!(
                        "joint '{j}' is in joint groups '{other}' and '{}': a joint belongs to one group",
                        g.name
                    ),
                ));
            }
        }
        out.push((g.name.clone(), g.joints.clone()));
    }
    Ok(out)
}

/// Whether actuator `a` is a position servo (`gain = kp`, `bias = −kp·q − kv·q̇`).
fn is_position_servo(model: &MjModel, a: usize) -> bool {
    let kp = model.actuator_gainprm()[a][0];
    model.actuator_gaintype()[a] == MjtGain::mjGAIN_FIXED
        && model.actuator_biastype()[a] == MjtBias::mjBIAS_AFFINE
        && (model.actuator_biasprm()[a][1] + kp).abs() <= 1e-12 * kp.abs().max(1.0)
}

fn servos_of(model: &MjModel, _names: &ModelNames, joints: &[String]) -> Vec<String> {
    let ids: HashSet<usize> = joints
        .iter()
        .filter_map(|j| model.name_to_id(MjtObjBase::mjOBJ_JOINT, j))
        .collect();
    (0..model.ffi().nu as usize)
        .filter(|&a| {
            matches!(
                model.actuator_trntype()[a],
                MjtTrn::mjTRN_JOINT | MjtTrn::mjTRN_JOINTINPARENT
            ) && ids.contains(&(model.actuator_trnid()[a][0] as usize))
                && is_position_servo(model, a)
        })
        .map(|a| {
            model
                .id_to_name(MjtObjBase::mjOBJ_ACTUATOR, a)
                .unwrap_or("(unnamed)")
                .to_string()
        })
        .collect()
}
