//! A design point turned into a model: the profile's MJCF edited into the
//! point (see [`super::apply`]), compiled, checked for physical sense, and
//! written as MuJoCo's canonical XML (which the morphology's hash names),
//! with the profile of the morphology (its standing head height scaled).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::apply;
use super::design_space::{DesignSpace, rest_head_height};
use super::store::{Morphology, MorphologyStore};
use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;
use crate::sim;

impl DesignSpace {
    /// Edits `spec` (a freshly loaded spec of this robot) into the morphology
    /// `point` (see `apply.rs` for what changes and how).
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
        let path = self.profile().mjcf_path();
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
                self.profile().name
            )));
        }
        Ok(Morphology {
            point: point.to_vec(),
            robot,
            xml,
        })
    }

    /// Compiles an edited spec of `point` and checks its physics.
    fn finish(&self, point: &[f64], spec: &mut MjSpec) -> Result<Arc<CompiledRobot>> {
        let source = format!(
            "{} (morphology of '{}')",
            self.profile().mjcf_path().display(),
            self.profile().name
        );
        let robot = CompiledRobot::from_spec(self.profile().clone(), spec, &source)?;
        check_physical(&robot, &self.profile().name, &self.named(point))?;
        Ok(self.with_own_profile(robot))
    }

    /// The profile of a morphology of this robot whose model is `model`: the
    /// initial design's, with the standing head height (the get-up success
    /// test) scaled as the head height above the feet at rest scales, so a
    /// taller morphology must stand taller to succeed.
    pub fn profile_for(&self, model: &MjModel) -> Arc<RobotProfile> {
        let (Some(before), Some(after)) = (
            self.rest_head_height,
            rest_head_height(self.profile(), model),
        ) else {
            return self.profile().clone();
        };
        let ratio = after / before;
        if ratio == 1.0 || !ratio.is_finite() || ratio <= 0.0 {
            return self.profile().clone();
        }
        let mut profile = (**self.profile()).clone();
        profile.standing_head_height *= ratio;
        Arc::new(profile)
    }

    /// `robot` with the profile [`Self::profile_for`] gives its model.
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

    /// Loads a morphology of this robot from an MJCF file (one written by
    /// `robocraft morph`, a co-design run or [`Self::build`]), with its own
    /// profile as [`Self::compile`] gives it (the standing head height
    /// scaled with the model). A file whose model lacks what the profile
    /// names is an error, as is the model of another robot (one whose
    /// link and joint groups are not this robot's), which would otherwise
    /// pass for a morphology of this one.
    pub fn load_mjcf(&self, path: &Path) -> Result<Arc<CompiledRobot>> {
        let mut spec = sim::load_spec(path)?;
        let robot = CompiledRobot::from_spec(
            self.profile().clone(),
            &mut spec,
            &path.display().to_string(),
        )?;
        let theirs = DesignSpace::for_robot(&robot)?;
        let same_groups = theirs.link_groups() == self.link_groups()
            && theirs.joint_groups() == self.joint_groups();
        if !same_groups {
            let names = |s: &DesignSpace| {
                s.link_groups()
                    .iter()
                    .map(|g| g.name.as_str())
                    .chain(s.joint_groups().iter().map(|g| g.name.as_str()))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            return Err(EnvError::Other(format!(
                "{}: its link and joint groups are [{}], robot '{}' has [{}]: it is another \
                 robot's model (a morphology changes sizes and gains, not which bodies and joints \
                 there are); give the robot it belongs to",
                path.display(),
                names(&theirs),
                self.profile().name,
                names(self)
            )));
        }
        Ok(self.with_own_profile(robot))
    }

    /// Loads the stored morphology `hash` of this robot (with its own
    /// profile, as [`Self::compile`] gives it).
    pub fn load_stored(&self, store: &MorphologyStore, hash: &str) -> Result<Arc<CompiledRobot>> {
        Ok(self.with_own_profile(store.load(hash, self.profile().clone())?))
    }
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
