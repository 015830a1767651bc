//! The design space of one robot: its parameters, their bounds, the
//! normalised view searchers use, and turning a point into a model.
//!
//! Per the paper's Table I, each **link group** has four parameters,
//! `<group>.scale_x`, `.scale_y`, `.scale_z` (size along the world axes of
//! the rest pose, see [`super::apply`]) and `.mass`, and each **joint group**
//! two, `<group>.stiffness` (the position servo's kp: none of the models has
//! passive stiffness) and `.damping`. All are scale factors of the initial
//! design, which is the point of ones.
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
//! Bounds are `design_bounds.size / mass / stiffness / damping` of the
//! profile, or a per-parameter `design_bounds.overrides."<name>"`; every
//! bound contains 1, the initial design. Searchers see the box as `[0, 1]^d`
//! ([`DesignSpace::to_unit`], [`DesignSpace::from_unit`]), mapped piecewise
//! linearly so that the initial design is the centre `0.5` even for bounds
//! that are not symmetric about 1 (with symmetric bounds, the default, the
//! map is plain linear).

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::*;
use serde::{Deserialize, Serialize};

use super::apply::{self, JointScale, LinkScale, Scales};
use super::store::MorphologyStore;
use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;
use crate::sim;

/// What a parameter scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ParameterKind {
    /// Link size along the world X axis of the rest pose.
    ScaleX,
    /// Link size along the world Y axis of the rest pose.
    ScaleY,
    /// Link size along the world Z axis of the rest pose.
    ScaleZ,
    /// Link mass (inertia follows).
    Mass,
    /// Position-servo stiffness kp of a joint group.
    Stiffness,
    /// Joint damping of a joint group.
    Damping,
}

impl ParameterKind {
    /// The suffix of the parameter's name (`<group>.<suffix>`).
    pub fn suffix(self) -> &'static str {
        match self {
            ParameterKind::ScaleX => "scale_x",
            ParameterKind::ScaleY => "scale_y",
            ParameterKind::ScaleZ => "scale_z",
            ParameterKind::Mass => "mass",
            ParameterKind::Stiffness => "stiffness",
            ParameterKind::Damping => "damping",
        }
    }

    /// The profile field giving its default bounds (`design_bounds.<field>`).
    pub fn bounds_field(self) -> &'static str {
        match self {
            ParameterKind::ScaleX | ParameterKind::ScaleY | ParameterKind::ScaleZ => "size",
            ParameterKind::Mass => "mass",
            ParameterKind::Stiffness => "stiffness",
            ParameterKind::Damping => "damping",
        }
    }
}

/// One coordinate of the design space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Full name, e.g. `knee.scale_z`.
    pub name: String,
    /// The link or joint group it belongs to.
    pub group: String,
    /// What it scales.
    pub kind: ParameterKind,
    /// Lowest allowed factor (≤ 1).
    pub low: f64,
    /// Highest allowed factor (≥ 1).
    pub high: f64,
    /// Where the bounds come from (`design_bounds.size` or an override).
    pub bounds_from: String,
    /// What it edits in the model, in words.
    pub edits: String,
}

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

/// A design point turned into a model: the compiled robot and the canonical
/// MJCF it was hashed from (`robot.hash` = SHA-256 of `xml`).
#[derive(Clone, Debug)]
pub struct Morphology {
    /// The point (parameter values, in [`DesignSpace::parameters`] order).
    pub point: Vec<f64>,
    /// The compiled morphology.
    pub robot: Arc<CompiledRobot>,
    /// MuJoCo's own XML of it (self-contained: asset folders are absolute).
    pub xml: String,
}

/// The design space of one robot (see the module docs).
#[derive(Clone, Debug)]
pub struct DesignSpace {
    profile: Arc<RobotProfile>,
    link_groups: Vec<LinkGroupInfo>,
    joint_groups: Vec<JointGroupInfo>,
    parameters: Vec<Parameter>,
    index: HashMap<String, usize>,
    /// Head height above the feet at `qpos0` of the initial design.
    rest_head_height: Option<f64>,
}

impl DesignSpace {
    /// The design space of a compiled robot (its profile and model).
    pub fn for_robot(robot: &CompiledRobot) -> Result<Self> {
        Self::new(robot.profile.clone(), &robot.model)
    }

    /// Loads and compiles the profile's model, then builds its design space.
    pub fn from_profile(profile: Arc<RobotProfile>) -> Result<Self> {
        let robot = CompiledRobot::from_profile(profile)?;
        Self::for_robot(&robot)
    }

    /// The design space of `profile`, whose model (compiled from the profile's
    /// MJCF) is `model`: groups from the profile or derived from the actuated
    /// joints, bounds from `design_bounds`.
    pub fn new(profile: Arc<RobotProfile>, model: &MjModel) -> Result<Self> {
        let names = ModelNames::of(model);
        let link_groups = if profile.link_groups.is_empty() {
            derive_link_groups(&profile, model, &names)?
        } else {
            listed_link_groups(&profile, model, &names)?
        };
        let joint_groups = if profile.joint_groups.is_empty() {
            derive_joint_groups(model, &names)
        } else {
            listed_joint_groups(&profile, model, &names)?
        };
        let joint_groups = joint_groups
            .into_iter()
            .map(|(name, joints)| {
                let servos = servos_of(model, &names, &joints);
                JointGroupInfo {
                    name,
                    joints,
                    servos,
                }
            })
            .collect::<Vec<_>>();

        let mut parameters = Vec::new();
        for g in &link_groups {
            for kind in [
                ParameterKind::ScaleX,
                ParameterKind::ScaleY,
                ParameterKind::ScaleZ,
                ParameterKind::Mass,
            ] {
                parameters.push(parameter(
                    &profile,
                    &g.name,
                    kind,
                    describe_link(model, &names, g, kind),
                )?);
            }
        }
        for g in &joint_groups {
            for kind in [ParameterKind::Stiffness, ParameterKind::Damping] {
                parameters.push(parameter(
                    &profile,
                    &g.name,
                    kind,
                    describe_joint(model, &names, g, kind),
                )?);
            }
        }
        let mut index = HashMap::new();
        for (i, p) in parameters.iter().enumerate() {
            if index.insert(p.name.clone(), i).is_some() {
                return Err(profile_error(
                    &profile,
                    format!(
                        "two groups make the parameter '{}': group names must be unique",
                        p.name
                    ),
                ));
            }
        }
        for key in profile.design_bounds.overrides.keys() {
            if !index.contains_key(key) {
                return Err(profile_error(
                    &profile,
                    format!(
                        "field 'design_bounds.overrides' names '{key}', which is not a parameter; parameters are: {}",
                        parameters
                            .iter()
                            .map(|p| p.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        let rest_head_height = rest_head_height(&profile, model);
        Ok(Self {
            profile,
            link_groups,
            joint_groups,
            parameters,
            index,
            rest_head_height,
        })
    }

    /// The robot's profile.
    pub fn profile(&self) -> &Arc<RobotProfile> {
        &self.profile
    }

    /// Number of parameters.
    pub fn dim(&self) -> usize {
        self.parameters.len()
    }

    /// The parameters, in point order.
    pub fn parameters(&self) -> &[Parameter] {
        &self.parameters
    }

    /// Index of a parameter by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The link groups.
    pub fn link_groups(&self) -> &[LinkGroupInfo] {
        &self.link_groups
    }

    /// The joint groups.
    pub fn joint_groups(&self) -> &[JointGroupInfo] {
        &self.joint_groups
    }

    /// The link group a body belongs to (named in it, or folded into it).
    pub fn link_group_of_body(&self, body: &str) -> Option<&LinkGroupInfo> {
        self.link_groups
            .iter()
            .find(|g| g.bodies.iter().chain(&g.folded).any(|b| b == body))
    }

    /// The initial design: every factor 1.
    pub fn initial(&self) -> Vec<f64> {
        vec![1.0; self.dim()]
    }

    /// Checks a point: its length, and every value finite and within its bounds.
    pub fn validate(&self, point: &[f64]) -> Result<()> {
        if point.len() != self.dim() {
            return Err(EnvError::Other(format!(
                "a design point of robot '{}' has {} values (one per parameter, see `robocraft space`), got {}",
                self.profile.name,
                self.dim(),
                point.len()
            )));
        }
        for (p, &v) in self.parameters.iter().zip(point) {
            check_value(p, v)?;
        }
        Ok(())
    }

    /// A point from `name = value` assignments; unnamed parameters stay at 1.
    pub fn point_from<S: AsRef<str>>(&self, assignments: &[(S, f64)]) -> Result<Vec<f64>> {
        let mut point = self.initial();
        for (name, value) in assignments {
            let name = name.as_ref();
            let i = self
                .index_of(name)
                .ok_or_else(|| self.unknown(name, *value))?;
            check_value(&self.parameters[i], *value)?;
            point[i] = *value;
        }
        Ok(point)
    }

    /// Parses `name=value` strings (the command line's `--set`) into a point.
    pub fn parse_assignments<S: AsRef<str>>(&self, items: &[S]) -> Result<Vec<f64>> {
        let mut parsed = Vec::new();
        for item in items {
            let item = item.as_ref();
            let (name, value) = item
                .split_once('=')
                .ok_or_else(|| EnvError::InvalidSetting {
                    name: item.into(),
                    value: String::new(),
                    allowed: "an assignment 'parameter=value', e.g. 'knee.scale_z=1.1'".into(),
                })?;
            let (name, value) = (name.trim(), value.trim());
            let v: f64 = value.parse().map_err(|_| EnvError::InvalidSetting {
                name: name.into(),
                value: value.into(),
                allowed: "a number (a scale factor of the initial design)".into(),
            })?;
            parsed.push((name.to_string(), v));
        }
        self.point_from(&parsed)
    }

    /// The point as `name → value`.
    pub fn named(&self, point: &[f64]) -> BTreeMap<String, f64> {
        self.parameters
            .iter()
            .zip(point)
            .map(|(p, &v)| (p.name.clone(), v))
            .collect()
    }

    /// The point in the normalised box `[0, 1]^d` (initial design at 0.5).
    pub fn to_unit(&self, point: &[f64]) -> Result<Vec<f64>> {
        self.validate(point)?;
        Ok(self
            .parameters
            .iter()
            .zip(point)
            .map(|(p, &v)| {
                if v <= 1.0 {
                    if p.low < 1.0 {
                        0.5 * (v - p.low) / (1.0 - p.low)
                    } else {
                        0.5
                    }
                } else {
                    0.5 + 0.5 * (v - 1.0) / (p.high - 1.0)
                }
            })
            .collect())
    }

    /// The point of a normalised vector `u ∈ [0, 1]^d`.
    pub fn from_unit(&self, u: &[f64]) -> Result<Vec<f64>> {
        if u.len() != self.dim() {
            return Err(EnvError::Other(format!(
                "a normalised design point of robot '{}' has {} values, got {}",
                self.profile.name,
                self.dim(),
                u.len()
            )));
        }
        self.parameters
            .iter()
            .zip(u)
            .map(|(p, &x)| {
                if !(x.is_finite() && (0.0..=1.0).contains(&x)) {
                    return Err(EnvError::InvalidSetting {
                        name: p.name.clone(),
                        value: x.to_string(),
                        allowed: "a normalised coordinate in [0, 1]".into(),
                    });
                }
                Ok(if x <= 0.5 {
                    p.low + (1.0 - p.low) * (x / 0.5)
                } else {
                    1.0 + (p.high - 1.0) * ((x - 0.5) / 0.5)
                })
            })
            .collect()
    }

    /// Edits `spec` (a freshly loaded spec of this robot) into the morphology
    /// `point` (see [`super::apply`] for what changes and how).
    pub fn apply(&self, point: &[f64], spec: &mut MjSpec) -> Result<()> {
        self.validate(point)?;
        apply::apply(spec, &self.scales(point))
    }

    /// The profile's MJCF, loaded and edited into `point`, with asset folders
    /// made absolute so that its XML loads from anywhere.
    ///
    /// Every value the edit writes is rounded as MuJoCo's XML writer prints
    /// it (6 significant digits), so the saved XML — the file the hash names
    /// — holds exactly the edited values. Values the edit leaves alone keep
    /// the precision of the source file: a source that MuJoCo wrote itself
    /// (6 digits, quaternions) gives a model that is bit for bit the model of
    /// the saved file; a source with more digits, or Euler angles, gives one
    /// that the file reproduces to MuJoCo's 6 digits. The initial design is
    /// then exactly the source model.
    pub fn spec_for(&self, point: &[f64]) -> Result<MjSpec> {
        self.validate(point)?;
        let path = self.profile.mjcf_path();
        let mut spec = sim::load_spec(&path)?;
        apply::apply(&mut spec, &self.scales(point))?;
        absolute_asset_dirs(&mut spec, &path);
        Ok(spec)
    }

    /// Applies and compiles `point` (the morphology's XML is not kept: see [`Self::build`]).
    pub fn compile(&self, point: &[f64]) -> Result<Arc<CompiledRobot>> {
        let mut spec = self.spec_for(point)?;
        self.finish(point, &mut spec)
    }

    /// Applies and compiles `point`, keeping its canonical XML.
    pub fn build(&self, point: &[f64]) -> Result<Morphology> {
        let mut spec = self.spec_for(point)?;
        let robot = self.finish(point, &mut spec)?;
        let xml = sim::canonical_xml(&spec)?;
        if sim::content_hash(&xml) != robot.hash {
            return Err(EnvError::Other(format!(
                "MuJoCo wrote two different XML texts of one morphology of '{}': its hash would not be stable",
                self.profile.name
            )));
        }
        Ok(Morphology {
            point: point.to_vec(),
            robot,
            xml,
        })
    }

    fn finish(&self, point: &[f64], spec: &mut MjSpec) -> Result<Arc<CompiledRobot>> {
        let source = format!(
            "{} (morphology of '{}')",
            self.profile.mjcf_path().display(),
            self.profile.name
        );
        let robot = CompiledRobot::from_spec(self.profile.clone(), spec, &source)?;
        check_physical(&robot, &self.profile.name, &self.named(point))?;
        Ok(self.with_own_profile(robot))
    }

    /// The profile of a morphology of this robot whose model is `model`: the
    /// initial design's, with the standing head height (the get-up success
    /// test) scaled as the head height above the feet at rest scales, so a
    /// taller morphology must stand taller to succeed.
    pub fn profile_for(&self, model: &MjModel) -> Arc<RobotProfile> {
        let (Some(before), Some(after)) = (
            self.rest_head_height,
            rest_head_height(&self.profile, model),
        ) else {
            return self.profile.clone();
        };
        let ratio = after / before;
        if ratio == 1.0 || !ratio.is_finite() || ratio <= 0.0 {
            return self.profile.clone();
        }
        let mut profile = (*self.profile).clone();
        profile.standing_head_height *= ratio;
        Arc::new(profile)
    }

    fn with_own_profile(&self, robot: Arc<CompiledRobot>) -> Arc<CompiledRobot> {
        let profile = self.profile_for(&robot.model);
        if Arc::ptr_eq(&profile, &robot.profile) {
            return robot;
        }
        match Arc::try_unwrap(robot) {
            Ok(mut r) => {
                r.profile = profile;
                Arc::new(r)
            }
            Err(shared) => shared,
        }
    }

    /// Loads the stored morphology `hash` of this robot (with its own
    /// profile, as [`Self::compile`] gives it).
    pub fn load_stored(&self, store: &MorphologyStore, hash: &str) -> Result<Arc<CompiledRobot>> {
        Ok(self.with_own_profile(store.load(hash, self.profile.clone())?))
    }

    /// The factors a point gives each named body and joint.
    fn scales(&self, point: &[f64]) -> Scales {
        let mut scales = Scales::default();
        let value = |name: String| point[self.index[&name]];
        for g in &self.link_groups {
            let s = LinkScale {
                size: [
                    value(format!("{}.scale_x", g.name)),
                    value(format!("{}.scale_y", g.name)),
                    value(format!("{}.scale_z", g.name)),
                ],
                mass: value(format!("{}.mass", g.name)),
            };
            for b in &g.bodies {
                scales.bodies.insert(b.clone(), s);
            }
        }
        for g in &self.joint_groups {
            let s = JointScale {
                stiffness: value(format!("{}.stiffness", g.name)),
                damping: value(format!("{}.damping", g.name)),
            };
            if s.stiffness != 1.0 || s.damping != 1.0 {
                for j in &g.joints {
                    scales.joints.insert(j.clone(), s);
                }
            }
        }
        scales
    }

    fn unknown(&self, name: &str, value: f64) -> EnvError {
        // The nearest names by edit distance, to catch typos.
        let mut scored: Vec<(usize, &str)> = self
            .parameters
            .iter()
            .map(|p| (edit_distance(name, &p.name), p.name.as_str()))
            .collect();
        scored.sort();
        let best = scored.first().map(|s| s.0).unwrap_or(0);
        let close: Vec<&str> = scored
            .iter()
            .take_while(|(d, _)| *d <= best.max(1) && *d <= 1 + name.len() / 3)
            .take(5)
            .map(|(_, n)| *n)
            .collect();
        EnvError::InvalidSetting {
            name: name.into(),
            value: value.to_string(),
            allowed: format!(
                "'{name}' is not a parameter of the design space of '{}'{} (`robocraft space --robot {}` lists all {})",
                self.profile.name,
                if close.is_empty() {
                    String::new()
                } else {
                    format!("; did you mean {}?", close.join(" or "))
                },
                self.profile.name,
                self.dim()
            ),
        }
    }

    /// A table of the parameters: name, bounds and what each edits.
    pub fn describe(&self) -> String {
        let mut out = format!(
            "design space of '{}' ({}): {} parameters, {} link groups, {} joint groups; initial design = all 1\n",
            self.profile.name,
            self.profile.mjcf_path().display(),
            self.dim(),
            self.link_groups.len(),
            self.joint_groups.len()
        );
        out.push_str("size axes are the world axes of the rest pose (X forward, Y left, Z up)\n\n");
        let width = self
            .parameters
            .iter()
            .map(|p| p.name.len())
            .max()
            .unwrap_or(4)
            .max(9);
        out.push_str(&format!(
            "{:width$}  {:>6}  {:>6}  {}\n",
            "parameter", "low", "high", "edits"
        ));
        for p in &self.parameters {
            out.push_str(&format!(
                "{:width$}  {:>6.3}  {:>6.3}  {}\n",
                p.name, p.low, p.high, p.edits
            ));
        }
        out
    }
}

/// Levenshtein distance (for suggestions).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

fn check_value(p: &Parameter, v: f64) -> Result<()> {
    if v.is_finite() && v >= p.low && v <= p.high {
        return Ok(());
    }
    Err(EnvError::InvalidSetting {
        name: p.name.clone(),
        value: v.to_string(),
        allowed: format!(
            "a finite scale factor in [{}, {}] (bounds from {}; 1 is the initial design)",
            p.low, p.high, p.bounds_from
        ),
    })
}

fn profile_error(profile: &RobotProfile, message: String) -> EnvError {
    EnvError::Profile {
        path: profile.file_path(),
        message: format!("robot '{}': {message}", profile.name),
    }
}

fn parameter(
    profile: &RobotProfile,
    group: &str,
    kind: ParameterKind,
    edits: String,
) -> Result<Parameter> {
    let name = format!("{group}.{}", kind.suffix());
    let b = &profile.design_bounds;
    let (bounds, from) = match b.overrides.get(&name) {
        Some(o) => (*o, format!("design_bounds.overrides.\"{name}\"")),
        None => (
            match kind.bounds_field() {
                "size" => b.size,
                "mass" => b.mass,
                "stiffness" => b.stiffness,
                _ => b.damping,
            },
            format!("design_bounds.{}", kind.bounds_field()),
        ),
    };
    let [low, high] = bounds;
    if !(low.is_finite() && high.is_finite() && low > 0.0 && low <= 1.0 && high >= 1.0) {
        return Err(profile_error(
            profile,
            format!(
                "field '{from}' = [{low}, {high}] must be positive scale factors with low <= 1 <= high"
            ),
        ));
    }
    Ok(Parameter {
        name,
        group: group.into(),
        kind,
        low,
        high,
        bounds_from: from,
        edits,
    })
}

// ---------------------------------------------------------------------------
// Groups.

struct ModelNames {
    bodies: Vec<String>,
    joints: Vec<String>,
}

impl ModelNames {
    fn of(model: &MjModel) -> Self {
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
        if g.name.is_empty() || g.name.contains(['.', '=', ' ']) {
            return Err(profile_error(
                profile,
                format!(
                    "field 'link_groups[{i}].name' = '{}' must be a non-empty name without '.', '=' or spaces",
                    g.name
                ),
            ));
        }
        if g.bodies.is_empty() {
            return Err(profile_error(
                profile,
                format!(
                    "field 'link_groups[{i}].bodies' of group '{}' is empty",
                    g.name
                ),
            ));
        }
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
        if g.name.is_empty() || g.name.contains(['.', '=', ' ']) {
            return Err(profile_error(
                profile,
                format!(
                    "field 'joint_groups[{i}].name' = '{}' must be a non-empty name without '.', '=' or spaces",
                    g.name
                ),
            ));
        }
        if g.joints.is_empty() {
            return Err(profile_error(
                profile,
                format!(
                    "field 'joint_groups[{i}].joints' of group '{}' is empty",
                    g.name
                ),
            ));
        }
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

// ---------------------------------------------------------------------------
// Descriptions.

fn list(items: &[String]) -> String {
    items.join(", ")
}

fn describe_link(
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

fn describe_joint(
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

// ---------------------------------------------------------------------------
// Models.

/// Head height above the feet at `qpos0` (the rest pose), if the profile's sites exist.
pub(crate) fn rest_head_height(profile: &RobotProfile, model: &MjModel) -> Option<f64> {
    let site = |n: &str| model.name_to_id(MjtObjBase::mjOBJ_SITE, n);
    let (head, l, r) = (
        site(&profile.sites.camera)?,
        site(&profile.sites.left_foot)?,
        site(&profile.sites.right_foot)?,
    );
    let mut data = MjData::new(model);
    data.kinematics();
    let z = |s: usize| data.site_xpos()[s][2];
    let h = z(head) - 0.5 * (z(l) + z(r));
    (h.is_finite() && h > 0.0).then_some(h)
}

/// Checks the physics of a compiled morphology: non-negative masses and
/// inertias that satisfy the triangle inequality, and a positive mass for
/// every moving rigid body (a body with joints and the bodies welded to it).
fn check_physical(robot: &CompiledRobot, name: &str, named: &BTreeMap<String, f64>) -> Result<()> {
    let m = &robot.model;
    let nbody = m.ffi().nbody as usize;
    let body_name = |b: usize| {
        m.id_to_name(MjtObjBase::mjOBJ_BODY, b)
            .unwrap_or("(unnamed)")
            .to_string()
    };
    let bad = |b: usize, what: String| {
        let changed: Vec<String> = named
            .iter()
            .filter(|(_, v)| **v != 1.0)
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        EnvError::Other(format!(
            "the morphology [{}] of '{name}' gives body '{}' {what}",
            changed.join(", "),
            body_name(b)
        ))
    };
    let mut welded = vec![0.0; nbody];
    for b in 1..nbody {
        let mass = m.body_mass()[b];
        let i = m.body_inertia()[b];
        if !(mass.is_finite() && mass >= 0.0 && i.iter().all(|v| v.is_finite() && *v >= 0.0)) {
            return Err(bad(
                b,
                format!("mass {mass} and inertia {i:?}: both must be non-negative"),
            ));
        }
        let tol = 1e-9 * (i[0] + i[1] + i[2]);
        if i[0] + i[1] < i[2] - tol || i[0] + i[2] < i[1] - tol || i[1] + i[2] < i[0] - tol {
            return Err(bad(
                b,
                format!("inertia {i:?}, which violates the triangle inequality"),
            ));
        }
        welded[m.body_weldid()[b] as usize] += mass;
    }
    for (b, &mass) in welded.iter().enumerate().skip(1) {
        if m.body_weldid()[b] as usize == b && m.body_jntnum()[b] > 0 && mass <= 0.0 {
            return Err(bad(
                b,
                "no mass: a moving body needs a positive mass".into(),
            ));
        }
    }
    Ok(())
}

/// Makes relative mesh and texture folders absolute (against the model file's
/// folder), so that the saved XML loads from the store or any other folder.
fn absolute_asset_dirs(spec: &mut MjSpec, model_path: &Path) {
    let has_files = spec.mesh_iter().any(|m| !m.file().is_empty())
        || spec.hfield_iter().any(|h| !h.file().is_empty())
        || spec.skin_iter().any(|s| !s.file().is_empty());
    let has_textures = spec.texture_iter().any(|t| !t.file().is_empty());
    if !has_files && !has_textures {
        return;
    }
    let base = model_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let base = std::fs::canonicalize(&base).unwrap_or(base);
    if has_files {
        let dir = spec.compiler().meshdir().to_string();
        if !Path::new(&dir).is_absolute() {
            let abs = base.join(&dir);
            spec.compiler_mut().set_meshdir(&abs.to_string_lossy());
        }
    }
    if has_textures {
        let dir = spec.compiler().texturedir().to_string();
        if !Path::new(&dir).is_absolute() {
            let abs = base.join(&dir);
            spec.compiler_mut().set_texturedir(&abs.to_string_lossy());
        }
    }
}
