//! The design space of one robot: its parameters and their bounds, design
//! points, and the normalised view searchers use.
//!
//! A space has four parameters per link group and two per joint group
//! ([`ParameterKind`] says what each scales; `groups.rs` where the groups
//! come from). Bounds are `design_bounds.size / mass / stiffness
//! / damping` of the profile, or a per-parameter
//! `design_bounds.overrides."<name>"`; every bound contains 1, the initial
//! design. Searchers see the box as `[0, 1]^d` ([`DesignSpace::to_unit`],
//! [`DesignSpace::from_unit`]), mapped piecewise linearly so that the
//! initial design is the centre `0.5` even for bounds that are not symmetric
//! about 1 (with symmetric bounds, the default, the map is plain linear).
//!
//! Turning a point into a model ([`DesignSpace::build`] and its kin) is in
//! `compile.rs`; the text describing a space in `describe.rs`.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::apply::{JointScale, LinkScale, Scales};
use super::describe::{self, describe_joint, describe_link};
use super::groups::{self, JointGroupInfo, LinkGroupInfo, ModelNames, profile_error};
use super::parameter::{Parameter, ParameterKind};
use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;

/// The design space of one robot (see the module docs).
#[derive(Clone, Debug)]
pub struct DesignSpace {
    profile: Arc<RobotProfile>,
    link_groups: Vec<LinkGroupInfo>,
    joint_groups: Vec<JointGroupInfo>,
    parameters: Vec<Parameter>,
    index: HashMap<String, usize>,
    /// Head height above the feet at `qpos0` of the initial design (the
    /// reference of [`Self::profile_for`]).
    pub(super) rest_head_height: Option<f64>,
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
        let link_groups = groups::link_groups(&profile, model, &names)?;
        let joint_groups = groups::joint_groups(&profile, model, &names)?;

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

    /// Errors unless `len`, the length of `what` (a design point, plain or
    /// normalised), is one value per parameter.
    fn check_width(&self, what: &str, len: usize) -> Result<()> {
        if len != self.dim() {
            return Err(EnvError::Other(format!(
                "{what} of robot '{}' has {} values (one per parameter, see `robocraft space`), got {len}",
                self.profile.name,
                self.dim(),
            )));
        }
        Ok(())
    }

    /// Checks a point: its length, and every value finite and within its bounds.
    pub fn validate(&self, point: &[f64]) -> Result<()> {
        self.check_width("a design point", point.len())?;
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
            // Given twice, one value would silently win over the other.
            if let Some((_, first)) = parsed.iter().find(|(n, _)| n == name) {
                return Err(EnvError::InvalidSetting {
                    name: name.into(),
                    value: format!("{first} and {v}"),
                    allowed: "one value per parameter (it is set twice)".into(),
                });
            }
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
        self.check_width("a normalised design point", u.len())?;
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

    /// The factors a point gives each named body and joint.
    pub(super) fn scales(&self, point: &[f64]) -> Scales {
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

    /// The error for an unknown parameter name, suggesting close names.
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
        describe::table(
            &self.profile,
            &self.parameters,
            self.link_groups.len(),
            self.joint_groups.len(),
        )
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

/// Checks one value against its parameter's bounds.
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

/// The parameter `kind` of `group`, with its bounds from the profile's
/// `design_bounds` (or an override).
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

/// Head height above the feet at `qpos0` (the rest pose), if the profile's sites exist.
pub(super) fn rest_head_height(profile: &RobotProfile, model: &MjModel) -> Option<f64> {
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
