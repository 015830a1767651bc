//! One coordinate of a design space: what it scales ([`ParameterKind`]) and
//! its record ([`Parameter`]: name, group, bounds, what it edits).
//!
//! Per the paper's Table I, each link group has four parameters,
//! `<group>.scale_x`, `.scale_y`, `.scale_z` (size along the world axes of
//! the rest pose, see [`super::apply`]) and `.mass`, and each joint group
//! two, `<group>.stiffness` (the position servo's kp: none of the models has
//! passive stiffness) and `.damping`. All are scale factors of the initial
//! design, which is the point of ones.

use serde::{Deserialize, Serialize};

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
