//! Robot profiles: everything the env needs to know about one humanoid.
//!
//! A profile is a small TOML file beside the robot's MJCF. It names the sites
//! the observation and reward read, the five sagittal actuator pairs the
//! action drives (in the reference env's order `elbow, shoulder_pitch,
//! hip_pitch, knee, ankle_pitch`), the standing head height, and the groups of
//! links and joints the design space scales. Every name has the default of
//! the shared conventions (see `docs/profiles.md`), so a profile for a conventional
//! model only needs `name`, `mjcf` and `standing_head_height`; a model with
//! other names maps them here.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{EnvError, Result};

/// The five sagittal joints, in the reference env's action order.
pub const SAGITTAL_JOINTS: [&str; 5] = [
    "elbow",
    "shoulder_pitch",
    "hip_pitch",
    "knee",
    "ankle_pitch",
];

/// Everything robot-specific that the env reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// Short name (`sigmaban`, `bez2`, ...).
    pub name: String,
    /// The MJCF file, relative to the profile's folder (or absolute). It may
    /// be the robot alone: the env adds a floor when the model has none.
    pub mjcf: PathBuf,
    /// Head height above the feet when standing (m): the success threshold
    /// and the standing pose check use it.
    pub standing_head_height: f64,
    /// Where the model came from (free text, shown by `robocraft robots`).
    #[serde(default)]
    pub source: String,
    /// Notes on how the model was built (fixes, fitted shapes).
    #[serde(default)]
    pub notes: Vec<String>,
    /// Site names.
    #[serde(default)]
    pub sites: SiteNames,
    /// Sensor names.
    #[serde(default)]
    pub sensors: SensorNames,
    /// Actuator names.
    #[serde(default)]
    pub actuators: ActuatorNames,
    /// Name of the floating base's free joint.
    #[serde(default = "default_free_joint")]
    pub free_joint: String,
    /// Groups of links the design space scales together (a left link and its
    /// right twin share one group). Empty: derived from the actuated joints
    /// (see the design-space module).
    #[serde(default)]
    pub link_groups: Vec<LinkGroup>,
    /// Groups of joints whose servo stiffness and damping scale together.
    /// Empty: one group per left/right actuated joint pair.
    #[serde(default)]
    pub joint_groups: Vec<JointGroup>,
    /// Bounds of the design-space parameters.
    #[serde(default)]
    pub design_bounds: DesignBounds,
    /// Folder of the profile file (set when loaded, not stored).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The profile file it was loaded from (set when loaded, not stored;
    /// `None` for a profile built in code).
    #[serde(skip)]
    pub file: Option<PathBuf>,
}

fn default_free_joint() -> String {
    "root".into()
}

/// Site names (defaults: the shared conventions).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SiteNames {
    /// Site whose rotation gives trunk roll, pitch and yaw.
    pub trunk: String,
    /// Site at the head (camera): head height.
    pub camera: String,
    /// Left foot site.
    pub left_foot: String,
    /// Right foot site.
    pub right_foot: String,
}

impl Default for SiteNames {
    fn default() -> Self {
        Self {
            trunk: "trunk".into(),
            camera: "camera".into(),
            left_foot: "left_foot".into(),
            right_foot: "right_foot".into(),
        }
    }
}

/// Sensor names (defaults: the shared conventions).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNames {
    /// The 3-axis gyro on the IMU site.
    pub gyro: String,
}

impl Default for SensorNames {
    fn default() -> Self {
        Self {
            gyro: "gyro".into(),
        }
    }
}

/// Actuator names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorNames {
    /// Left sagittal actuators, in [`SAGITTAL_JOINTS`] order.
    #[serde(deserialize_with = "crate::error::exact")]
    pub left: [String; 5],
    /// Right sagittal actuators, in [`SAGITTAL_JOINTS`] order.
    #[serde(deserialize_with = "crate::error::exact")]
    pub right: [String; 5],
    /// Left and right shoulder roll actuators, held at `shoulder_roll_targets`
    /// (empty when the robot has none).
    pub shoulder_roll: Vec<String>,
    /// Targets of the shoulder roll actuators (rad): ∓5°, arms in.
    pub shoulder_roll_targets: Vec<f64>,
}

impl Default for ActuatorNames {
    fn default() -> Self {
        let side = |s: &str| SAGITTAL_JOINTS.map(|j| format!("{s}_{j}"));
        Self {
            left: side("left"),
            right: side("right"),
            shoulder_roll: vec!["left_shoulder_roll".into(), "right_shoulder_roll".into()],
            shoulder_roll_targets: vec![-5f64.to_radians(), 5f64.to_radians()],
        }
    }
}

/// Links scaled together by the design space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkGroup {
    /// Group name (used in parameter names, e.g. `thigh.scale_z`).
    pub name: String,
    /// The bodies of the group: one, or a left body and its right twin.
    pub bodies: Vec<String>,
}

/// Joints whose servo parameters are scaled together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointGroup {
    /// Group name (used in parameter names, e.g. `knee.stiffness`).
    pub name: String,
    /// The joints (a left joint and its right twin).
    pub joints: Vec<String>,
}

/// Bounds of the design-space scale factors (the centre is the initial design).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DesignBounds {
    /// Link size scale along each axis.
    #[serde(deserialize_with = "crate::error::exact")]
    pub size: [f64; 2],
    /// Link mass scale.
    #[serde(deserialize_with = "crate::error::exact")]
    pub mass: [f64; 2],
    /// Servo stiffness (kp) scale.
    #[serde(deserialize_with = "crate::error::exact")]
    pub stiffness: [f64; 2],
    /// Joint damping scale.
    #[serde(deserialize_with = "crate::error::exact")]
    pub damping: [f64; 2],
    /// Per-parameter overrides, e.g. `"thigh.scale_z" = [0.9, 1.3]`.
    #[serde(deserialize_with = "crate::error::exact_values")]
    pub overrides: std::collections::BTreeMap<String, [f64; 2]>,
}

impl Default for DesignBounds {
    fn default() -> Self {
        Self {
            size: [0.8, 1.2],
            mass: [0.8, 1.2],
            stiffness: [0.5, 1.5],
            damping: [0.5, 1.5],
            overrides: Default::default(),
        }
    }
}

impl RobotProfile {
    /// A profile for a model that follows the shared conventions.
    pub fn conventional(name: &str, mjcf: impl Into<PathBuf>, standing_head_height: f64) -> Self {
        Self {
            name: name.into(),
            mjcf: mjcf.into(),
            standing_head_height,
            source: String::new(),
            notes: Vec::new(),
            sites: SiteNames::default(),
            sensors: SensorNames::default(),
            actuators: ActuatorNames::default(),
            free_joint: default_free_joint(),
            link_groups: Vec::new(),
            joint_groups: Vec::new(),
            design_bounds: DesignBounds::default(),
            base_dir: PathBuf::new(),
            file: None,
        }
    }

    /// The profile file for error messages: the file it was loaded from,
    /// else `<base_dir>/profile.toml`.
    pub fn file_path(&self) -> PathBuf {
        self.file
            .clone()
            .unwrap_or_else(|| self.base_dir.join("profile.toml"))
    }

    /// Reads a profile TOML; `mjcf` is resolved against the file's folder.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = robocraft_fsutil::read_settings(path).map_err(|e| EnvError::io(path, e))?;
        let mut profile: RobotProfile = toml::from_str(&text).map_err(|e| EnvError::Profile {
            path: path.to_owned(),
            message: crate::error::toml_message(&text, &e),
        })?;
        profile.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        profile.file = Some(path.to_owned());
        profile.check()?;
        Ok(profile)
    }

    /// Writes the profile as TOML.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let text = toml::to_string_pretty(self).map_err(|e| EnvError::Profile {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Ok(robocraft_fsutil::write_atomic(path, text.as_bytes())?)
    }

    /// The MJCF file's full path.
    pub fn mjcf_path(&self) -> PathBuf {
        if self.mjcf.is_absolute() {
            self.mjcf.clone()
        } else {
            self.base_dir.join(&self.mjcf)
        }
    }

    /// Checks every value that does not need the model, naming the field,
    /// the value and what is allowed: the name, the standing head height,
    /// non-empty and distinct actuator names, finite shoulder-roll targets
    /// (one per shoulder roll, at most two), the design bounds.
    /// [`RobotProfile::load`] and [`crate::CompiledRobot::from_spec`] call it.
    pub fn check(&self) -> Result<()> {
        let path = self.file_path();
        let bad = |message: String| EnvError::Profile {
            path: path.clone(),
            message,
        };
        if !(self.standing_head_height.is_finite()
            && self.standing_head_height > 0.05
            && self.standing_head_height < 5.0)
        {
            return Err(bad(format!(
                "field 'standing_head_height' = {} must be a height in metres in (0.05, 5)",
                self.standing_head_height
            )));
        }
        let name_ok = |n: &str| {
            !n.trim().is_empty() && !n.contains(['/', '\\']) && !n.chars().any(char::is_control)
        };
        if !name_ok(&self.name) {
            return Err(bad(format!(
                "field 'name' = {:?} must be a non-empty name without '/', '\\' or control characters",
                self.name
            )));
        }
        // Every element name must be non-empty; the sagittal actuators and the
        // shoulder rolls must be distinct (one servo driven as two joints, or
        // a left side that is also the right, would be silently wrong).
        let a = &self.actuators;
        let mut named: Vec<(String, &str)> = vec![
            ("sites.trunk".into(), self.sites.trunk.as_str()),
            ("sites.camera".into(), self.sites.camera.as_str()),
            ("sites.left_foot".into(), self.sites.left_foot.as_str()),
            ("sites.right_foot".into(), self.sites.right_foot.as_str()),
            ("sensors.gyro".into(), self.sensors.gyro.as_str()),
            ("free_joint".into(), self.free_joint.as_str()),
        ];
        let mut actuators: Vec<(String, &str)> = Vec::new();
        for (side, names) in [("left", &a.left), ("right", &a.right)] {
            for (i, n) in names.iter().enumerate() {
                actuators.push((format!("actuators.{side}[{i}]"), n.as_str()));
            }
        }
        for (i, n) in a.shoulder_roll.iter().enumerate() {
            actuators.push((format!("actuators.shoulder_roll[{i}]"), n.as_str()));
        }
        named.extend(actuators.iter().cloned());
        for (field, n) in &named {
            if n.trim().is_empty() {
                return Err(bad(format!(
                    "field '{field}' is empty: it must name an element of the model"
                )));
            }
        }
        if a.left == a.right {
            return Err(bad("fields 'actuators.left' and 'actuators.right' are equal: the right side must name the right servos".into()));
        }
        for (k, (field, n)) in actuators.iter().enumerate() {
            if let Some((first, _)) = actuators[..k].iter().find(|(_, m)| m == n) {
                return Err(bad(format!(
                    "field '{field}' = '{n}' names the same actuator as '{first}': the five sagittal \
                     actuators of each side and the shoulder rolls must all be different servos"
                )));
            }
        }
        if a.shoulder_roll.len() > 2 {
            return Err(bad(format!(
                "field 'actuators.shoulder_roll' lists {} actuators: at most two (left and right)",
                a.shoulder_roll.len()
            )));
        }
        for (i, t) in a.shoulder_roll_targets.iter().enumerate() {
            if !(t.is_finite() && t.abs() <= std::f64::consts::PI) {
                return Err(bad(format!(
                    "field 'actuators.shoulder_roll_targets[{i}]' = {t} must be an angle in [-pi, pi] rad \
                     (the default is -+5 degrees, -+0.0873)"
                )));
            }
        }
        if self.actuators.shoulder_roll.len() != self.actuators.shoulder_roll_targets.len() {
            return Err(bad(format!(
                "fields 'actuators.shoulder_roll' ({} names) and 'actuators.shoulder_roll_targets' ({} values) must have one length",
                self.actuators.shoulder_roll.len(),
                self.actuators.shoulder_roll_targets.len()
            )));
        }
        let b = &self.design_bounds;
        for (field, [lo, hi]) in [
            ("size", b.size),
            ("mass", b.mass),
            ("stiffness", b.stiffness),
            ("damping", b.damping),
        ]
        .into_iter()
        .chain(b.overrides.iter().map(|(k, v)| (k.as_str(), *v)))
        {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= 1.0 && hi >= 1.0) {
                return Err(bad(format!(
                    "design bound '{field}' = [{lo}, {hi}] must be positive scale factors with low <= 1 <= high"
                )));
            }
        }
        Ok(())
    }
}
