//! `robocraft import`: a humanoid MJCF in, a mesh-free MJCF and its profile out.
//!
//! The pipeline, in MuJoCo's own terms:
//! 1. **Load** the MJCF into an editable spec ([`MjSpec`]). Mesh files that do
//!    not exist are an error naming them, unless
//!    [`ImportOptions::missing_mesh_from_inertia`] asks for the fallback of
//!    `from_figures.rs` (Bez2's torso).
//! 2. **Compile** it ([`sim::compile_spec`], which applies the thin-mesh
//!    shell-inertia fix NUGUS needs). The compiled model gives what the spec
//!    alone does not: each mesh's vertices in its geom's frame and every
//!    body's mass, centre of mass and principal inertia, whether written or
//!    computed from its geoms.
//! 3. **Make the inertials explicit**: every body gets the compiled inertial,
//!    so replacing geoms cannot change any mass or inertia.
//! 4. **Replace each mesh geom** by the enclosing primitive of `fit.rs`, in
//!    place: the geom keeps its class, contact settings, group, material and
//!    colour. The mesh assets are then deleted, and default classes that set
//!    `type="mesh"` set `box` instead.
//! 5. **Exclude** pairs of links whose fitted shapes touch in the zero pose
//!    (`exclusions.rs`).
//! 6. **Write** the spec with MuJoCo's XML writer (with the figures it
//!    rounds to 6 digits put back at full precision, `precision.rs`). Bodies (frames and
//!    offsets), joints (axes, ranges, damping, armature, frictionloss), servo
//!    classes and gains, sites, sensors, options and the model's own contact
//!    exclusions are the spec's, untouched: nothing is re-typed by hand.
//!
//! The profile ([`RobotProfile`]) names the sites and actuators (the
//! conventions, or the names of a template profile), the standing head height
//! (given, or measured in the standing pose of [`crate::standing`]), where the model
//! came from and notes on how it was built. Before anything is returned, the result is compiled as
//! the env will compile it ([`CompiledRobot::from_spec`]), so a profile that
//! names a missing site or actuator fails here, with the name.

mod exclusions;
mod fit;
mod from_figures;
mod precision;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mujoco_rs::mujoco_c::mjtMeshInertia;
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::MjsBody;

use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;
use crate::sim;
use crate::standing;
use fit::{CandidateFrame, Primitive, PrimitiveKind, mat_t_mat, mat_to_quat, mat_vec, quat_to_mat};

/// What to import and how.
#[derive(Clone, Debug, Default)]
pub struct ImportOptions {
    /// The robot's name: the profile's `name` and the MJCF's file stem.
    pub name: String,
    /// Standing head height above the feet (m). `None`: measured in the
    /// standing pose of [`crate::standing`] (all joints at 0, within the servo
    /// ranges): the camera site above the mean of the foot sites.
    pub standing_head_height: Option<f64>,
    /// A profile whose names (sites, sensors, actuators, free joint, groups,
    /// bounds) the result takes over: for models that do not follow the
    /// conventions. `None`: the conventions.
    pub names: Option<RobotProfile>,
    /// Rebuild a geom whose mesh file is missing from its body's inertial and
    /// attachment points (`from_figures.rs`) instead of failing.
    pub missing_mesh_from_inertia: bool,
    /// Where the model came from (the profile's `source`). `None`: the input path.
    pub source: Option<String>,
    /// Extra notes for the profile.
    pub notes: Vec<String>,
}

/// How one mesh geom was replaced.
#[derive(Clone, Debug)]
pub struct GeomFit {
    /// The geom's body.
    pub body: String,
    /// The mesh it used.
    pub mesh: String,
    /// Whether the geom takes part in collisions (contype or conaffinity set).
    pub collides: bool,
    /// The primitive that replaced it.
    pub primitive: Primitive,
}

/// The result of an import.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The mesh-free MJCF (MuJoCo's XML writer).
    pub xml: String,
    /// The profile; its `mjcf` is `<name>.xml`, beside it.
    pub profile: RobotProfile,
    /// Every mesh geom and what replaced it.
    pub fits: Vec<GeomFit>,
    /// Bodies whose missing mesh was rebuilt from figures, with how.
    pub rebuilt: Vec<String>,
    /// Contact exclusions the import added (body names).
    pub exclusions_added: Vec<(String, String)>,
    /// Meshes compiled with shell inertia because MuJoCo found them too thin.
    pub shell_fixed: Vec<String>,
}

impl Imported {
    /// Writes `<dir>/<name>.xml` and `<dir>/profile.toml`; returns the profile's path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        std::fs::create_dir_all(dir).map_err(|e| EnvError::io(dir, e))?;
        robocraft_fsutil::write_atomic(dir.join(&self.profile.mjcf), self.xml.as_bytes())?;
        let path = dir.join("profile.toml");
        self.profile.save(&path)?;
        Ok(path)
    }
}

/// Imports the MJCF at `path` (see the module docs).
pub fn import_mjcf(path: &Path, options: &ImportOptions) -> Result<Imported> {
    let source_name = path.display().to_string();
    check_name(&options.name)?;
    let mut spec = sim::load_spec(path)?;
    let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();

    // 1. Missing mesh files: an error, or geoms marked for the fallback.
    let missing = missing_meshes(&spec, &base);
    let mut rebuild_geoms: BTreeSet<usize> = BTreeSet::new();
    if !missing.is_empty() {
        let users = |mesh: &str| -> Vec<String> {
            spec.geom_iter()
                .filter(|g| g.meshname() == mesh)
                .map(|g| {
                    if g.name().is_empty() {
                        "(unnamed geom)".to_string()
                    } else {
                        format!("geom '{}'", g.name())
                    }
                })
                .collect()
        };
        if !options.missing_mesh_from_inertia {
            let list: Vec<String> = missing
                .iter()
                .map(|(mesh, file)| {
                    format!(
                        "mesh '{mesh}' (file {}, used by {})",
                        file.display(),
                        users(mesh).join(", ")
                    )
                })
                .collect();
            return Err(EnvError::Mujoco {
                source_name,
                message: format!(
                    "missing mesh file(s): {}. Restore the files, or pass --missing-mesh-from-inertia \
                     (ImportOptions::missing_mesh_from_inertia) to rebuild those geoms from their body's \
                     inertial and attachment points",
                    list.join("; ")
                ),
            });
        }
        // Placeholder shapes: the real ones need the compiled model (step 4).
        let names: BTreeSet<&str> = missing.iter().map(|(m, _)| m.as_str()).collect();
        for (i, g) in spec.geom_iter_mut().enumerate() {
            if names.contains(g.meshname()) {
                g.set_meshname("");
                g.set_type(MjtGeomBase::mjGEOM_BOX);
                *g.size_mut() = [0.01; 3];
                rebuild_geoms.insert(i);
            }
        }
        for (mesh, _) in &missing {
            if let Some(m) = spec.mesh_mut(mesh) {
                // SAFETY: deleted once; no handle into the spec is held.
                unsafe { m.delete() }
                    .map_err(|e| EnvError::Other(format!("could not delete mesh '{mesh}': {e}")))?;
            }
        }
    }

    // 2. Compile the original (shell fix included).
    let shell_before: BTreeSet<String> = spec
        .mesh_iter()
        .filter(|m| m.inertia() == mjtMeshInertia::mjMESH_INERTIA_SHELL)
        .map(|m| m.name().to_string())
        .collect();
    let reference = sim::compile_spec(&mut spec, &source_name)?;
    let classes = default_classes(&spec)?;
    let shell_fixed: Vec<String> = spec
        .mesh_iter()
        .filter(|m| {
            m.inertia() == mjtMeshInertia::mjMESH_INERTIA_SHELL && !shell_before.contains(m.name())
        })
        .map(|m| m.name().to_string())
        .collect();
    let names = options
        .names
        .clone()
        .unwrap_or_else(|| RobotProfile::conventional(&options.name, "", 1.0));
    let root = floating_base(&reference, &names, &source_name)?;
    let feet: BTreeSet<usize> = [&names.sites.left_foot, &names.sites.right_foot]
        .into_iter()
        .filter_map(|s| reference.name_to_id(MjtObjBase::mjOBJ_SITE, s))
        .map(|s| reference.site_bodyid()[s] as usize)
        .collect();

    // 3. Explicit inertials, from the compiled model.
    let mut no_inertial = Vec::new();
    for_each_body_mut(spec.world_body_mut(), &mut |body| {
        let Some(b) = body.id().filter(|&b| b > 0) else {
            return;
        };
        if !body.explicitinertial() {
            no_inertial.push(b);
        }
        body.set_mass(reference.body_mass()[b]);
        *body.ipos_mut() = reference.body_ipos()[b];
        *body.iquat_mut() = reference.body_iquat()[b];
        *body.inertia_mut() = reference.body_inertia()[b];
        body.ialt_mut().switch_quat();
        body.fullinertia_mut()[0] = f64::NAN;
        body.set_explicitinertial(true);
    });
    // The inertials are final: no rescaling on the next compile.
    spec.compiler_mut().set_settotalmass(-1.0);

    // 4. Mesh geoms → primitives.
    let mut zero = MjData::new(&reference);
    zero.forward_kinematics();
    let xmat = |b: usize| -> [[f64; 3]; 3] {
        let m = zero.xmat()[b];
        [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]]
    };
    let root_mat = xmat(root);
    let mut fits = Vec::new();
    let mut rebuilt = Vec::new();
    let body_name = |b: usize| {
        reference
            .id_to_name(MjtObjBase::mjOBJ_BODY, b)
            .unwrap_or("")
            .to_string()
    };
    for (i, g) in spec.geom_iter_mut().enumerate() {
        let Some(id) = g.id() else { continue };
        let b = reference.geom_bodyid()[id] as usize;
        let collides = g.contype() != 0 || g.conaffinity() != 0;
        let (primitive, mesh) = if rebuild_geoms.contains(&i) {
            if no_inertial.contains(&b) {
                return Err(EnvError::Mujoco {
                    source_name,
                    message: format!(
                        "the mesh of a geom of body '{}' is missing and the body has no <inertial>: its mass \
                         came from that mesh and cannot be rebuilt",
                        body_name(b)
                    ),
                });
            }
            let shape = from_figures::shape_from_figures(&reference, b);
            rebuilt.push(shape.description);
            (shape.primitive, "(missing)".to_string())
        } else if g.meshname().is_empty() {
            continue;
        } else {
            let mesh = g.meshname().to_string();
            let primitive = if g.type_() == MjtGeomBase::mjGEOM_MESH {
                let frames = [
                    CandidateFrame {
                        name: "principal",
                        quat: reference.geom_quat()[id],
                    },
                    CandidateFrame {
                        name: "body",
                        quat: [1.0, 0.0, 0.0, 0.0],
                    },
                    CandidateFrame {
                        name: "base",
                        quat: mat_to_quat(&mat_t_mat(&xmat(b), &root_mat)),
                    },
                ];
                let vertices = mesh_vertices_in_body(&reference, id);
                fit::fit(&vertices, &frames, feet.contains(&b)).ok_or_else(|| EnvError::Mujoco {
                    source_name: source_name.clone(),
                    message: format!("mesh '{mesh}' has no vertices"),
                })?
            } else {
                // Already a primitive MuJoCo fitted to the mesh: keep its result.
                compiled_primitive(&reference, id)
            };
            (primitive, mesh)
        };
        g.set_meshname("");
        g.set_type(match primitive.kind {
            PrimitiveKind::Box => MjtGeomBase::mjGEOM_BOX,
            PrimitiveKind::Capsule => MjtGeomBase::mjGEOM_CAPSULE,
            PrimitiveKind::Sphere => MjtGeomBase::mjGEOM_SPHERE,
        });
        *g.size_mut() = primitive.size;
        *g.pos_mut() = primitive.pos;
        *g.quat_mut() = primitive.quat;
        g.alt_mut().switch_quat();
        g.fromto_mut()[0] = f64::NAN;
        fits.push(GeomFit {
            body: body_name(b),
            mesh,
            collides,
            primitive,
        });
    }
    while let Some(m) = spec.mesh_iter_mut().next() {
        // SAFETY: deleted once (the loop fetches a fresh handle each time).
        unsafe { m.delete() }
            .map_err(|e| EnvError::Other(format!("could not delete a mesh asset: {e}")))?;
    }
    spec.compiler_mut().set_meshdir("");
    // Default classes lose their mesh settings too: nothing in the result is a mesh.
    for class in classes {
        if let Some(d) = spec.default_mut(&class) {
            if d.geom().type_() == MjtGeomBase::mjGEOM_MESH {
                d.geom_mut().set_type(MjtGeomBase::mjGEOM_BOX);
            }
            *d.mesh_mut().scale_mut() = [1.0; 3];
        }
    }
    spec.set_modelname(&options.name);
    spec.set_comment(&format!(
        "Generated by `robocraft import` from {} (see assets/robots/README.md): mesh geoms replaced by fitted primitives.",
        path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    let imported = sim::compile_spec(&mut spec, &source_name)?;

    // 5. Exclusions for links that touch in the zero pose.
    let mut exclusions_added = Vec::new();
    for (b1, b2) in exclusions::touching_in_zero_pose(&imported) {
        let (n1, n2) = (body_name(b1), body_name(b2));
        if n1.is_empty() || n2.is_empty() {
            return Err(EnvError::Mujoco {
                source_name,
                message: format!(
                    "unnamed bodies {b1} and {b2} touch in the zero pose: name them so they can be excluded"
                ),
            });
        }
        let e = spec.add_exclude();
        e.set_bodyname1(&n1);
        e.set_bodyname2(&n2);
        exclusions_added.push((n1, n2));
    }
    // The writer needs the spec compiled as it now stands.
    sim::compile_spec(&mut spec, &source_name)?;
    // MuJoCo's writer prints 6 digits: put the spec's exact figures back.
    let xml = precision::restore(&sim::canonical_xml(&spec)?, &spec);

    // 6. The profile, checked by compiling as the env does; the standing
    // head height, when not given, is measured in the standing pose.
    let mut profile = names;
    profile.name = options.name.clone();
    profile.mjcf = PathBuf::from(format!("{}.xml", options.name));
    profile.standing_head_height = options.standing_head_height.unwrap_or(1.0);
    profile.source = options
        .source
        .clone()
        .unwrap_or_else(|| source_name.clone());
    profile.notes = notes(
        options,
        &fits,
        &rebuilt,
        &exclusions_added,
        &shell_fixed,
        path,
    );
    let mut check = sim::load_spec_str(&xml, &format!("{}.xml (imported)", options.name))?;
    let robot = CompiledRobot::from_spec(
        Arc::new(profile.clone()),
        &mut check,
        &format!("{}.xml (imported from {source_name})", options.name),
    )?;
    if options.standing_head_height.is_none() {
        profile.standing_head_height =
            standing::head_height(&robot, &standing::standing_data(&robot));
    }

    Ok(Imported {
        xml,
        profile,
        fits,
        rebuilt,
        exclusions_added,
        shell_fixed,
    })
}

/// Options that import one of the public reference models as the bundled
/// robot of the same name: the published standing head height, and for
/// Bez2, whose torso mesh is missing from the public copy, the fallback.
pub fn reference_options(name: &str) -> Result<ImportOptions> {
    let Some(&(_, height)) = crate::robots::REFERENCE_HEAD_HEIGHTS
        .iter()
        .find(|(n, _)| *n == name)
    else {
        return Err(EnvError::UnknownRobot {
            name: name.into(),
            known: crate::robots::bundled().join(", "),
        });
    };
    let mut notes = vec![format!(
        "standing_head_height {height} m is the figure the reference env uses (reference README); \
         the standing pose is the zero pose (all joints at 0)"
    )];
    if name == "bez2" {
        notes.push(
            "the public copy lacks meshes/bez2/base_link.stl (the torso mesh), so the torso's collision box \
             is rebuilt from its inertial and the attachment points of the neck, shoulders and hips \
             (see the note on 'torso_2023' below and env/src/import/from_figures.rs)"
                .into(),
        );
    }
    Ok(ImportOptions {
        name: name.into(),
        standing_head_height: Some(height),
        names: None,
        missing_mesh_from_inertia: name == "bez2",
        source: Some(format!(
            "Unified Humanoid Get-Up public model robots/uhg/{name}.xml (MIT, (c) Jonathan Spraggett), \
             converted by `robocraft import`"
        )),
        notes,
    })
}

/// Imports the reference model `name` from `reference_dir` (see [`reference_options`]).
pub fn import_reference(reference_dir: &Path, name: &str) -> Result<Imported> {
    import_mjcf(
        &reference_dir.join(format!("{name}.xml")),
        &reference_options(name)?,
    )
}

fn check_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(EnvError::InvalidSetting {
            name: "name".into(),
            value: format!("'{name}'"),
            allowed: "a non-empty name of letters, digits, '_' and '-' (it names the MJCF file)"
                .into(),
        })
    }
}

/// Meshes whose file does not exist: (mesh name, resolved path).
fn missing_meshes(spec: &MjSpec, base: &Path) -> Vec<(String, PathBuf)> {
    let meshdir = spec.compiler().meshdir().to_string();
    spec.mesh_iter()
        .filter(|m| !m.file().is_empty())
        .filter_map(|m| {
            let file = if spec.strippath() {
                Path::new(m.file())
                    .file_name()
                    .map(PathBuf::from)
                    .unwrap_or_default()
            } else {
                PathBuf::from(m.file())
            };
            let full = if file.is_absolute() {
                file
            } else {
                base.join(&meshdir).join(file)
            };
            (!full.is_file()).then(|| (m.name().to_string(), full))
        })
        .collect()
}

/// The floating base: the body of the profile's free joint, with an error
/// that says what is wrong when the model has none.
fn floating_base(model: &MjModel, names: &RobotProfile, source_name: &str) -> Result<usize> {
    let free: Vec<usize> = (0..model.ffi().njnt as usize)
        .filter(|&j| model.jnt_type()[j] == MjtJoint::mjJNT_FREE)
        .collect();
    if free.is_empty() {
        return Err(EnvError::Mujoco {
            source_name: source_name.into(),
            message: "the model has no free joint: a humanoid that falls and gets up needs a floating base \
                      (<freejoint name=\"root\"/> in its root body)"
                .into(),
        });
    }
    let j = model
        .name_to_id(MjtObjBase::mjOBJ_JOINT, &names.free_joint)
        .unwrap_or(free[0]);
    Ok(model.jnt_bodyid()[j] as usize)
}

fn for_each_body_mut(body: &mut MjsBody, f: &mut impl FnMut(&mut MjsBody)) {
    f(body);
    for child in body.body_iter_mut() {
        for_each_body_mut(child, f);
    }
}

/// The vertices of mesh geom `geom`, in its body's frame.
fn mesh_vertices_in_body(model: &MjModel, geom: usize) -> Vec<[f64; 3]> {
    let mesh = model.geom_dataid()[geom] as usize;
    let start = model.mesh_vertadr()[mesh] as usize;
    let count = model.mesh_vertnum()[mesh] as usize;
    let r = quat_to_mat(model.geom_quat()[geom]);
    let p = model.geom_pos()[geom];
    model.mesh_vert()[start..start + count]
        .iter()
        .map(|v| {
            let x = mat_vec(&r, v.map(f64::from));
            [x[0] + p[0], x[1] + p[1], x[2] + p[2]]
        })
        .collect()
}

/// A geom MuJoCo already fitted to a mesh (`type="box" mesh="..."`), as compiled.
fn compiled_primitive(model: &MjModel, geom: usize) -> Primitive {
    let size = model.geom_size()[geom];
    let (kind, volume) = match model.geom_type()[geom] {
        MjtGeomBase::mjGEOM_CAPSULE => (
            PrimitiveKind::Capsule,
            std::f64::consts::PI * size[0] * size[0] * (2.0 * size[1] + 4.0 / 3.0 * size[0]),
        ),
        MjtGeomBase::mjGEOM_SPHERE => (
            PrimitiveKind::Sphere,
            4.0 / 3.0 * std::f64::consts::PI * size[0].powi(3),
        ),
        // Ellipsoids and cylinders are written as their bounding box.
        _ => (PrimitiveKind::Box, 8.0 * size[0] * size[1] * size[2]),
    };
    Primitive {
        kind,
        size,
        pos: model.geom_pos()[geom],
        quat: model.geom_quat()[geom],
        volume,
        frame: "mujoco fit",
    }
}

/// Names of the spec's default classes (MuJoCo's writer lists them all).
fn default_classes(spec: &MjSpec) -> Result<Vec<String>> {
    let xml = sim::canonical_xml(spec)?;
    let mut names = vec!["main".to_string()];
    for part in xml.split("<default class=\"").skip(1) {
        if let Some(end) = part.find('"') {
            names.push(part[..end].to_string());
        }
    }
    Ok(names)
}

fn notes(
    options: &ImportOptions,
    fits: &[GeomFit],
    rebuilt: &[String],
    exclusions: &[(String, String)],
    shell_fixed: &[String],
    path: &Path,
) -> Vec<String> {
    let mut notes = options.notes.clone();
    let count = |k: PrimitiveKind, collides: bool| {
        fits.iter()
            .filter(|f| f.primitive.kind == k && f.collides == collides)
            .count()
    };
    let summary = |collides: bool| {
        format!(
            "{} boxes, {} capsules, {} spheres",
            count(PrimitiveKind::Box, collides),
            count(PrimitiveKind::Capsule, collides),
            count(PrimitiveKind::Sphere, collides)
        )
    };
    notes.push(format!(
        "generated by `robocraft import` from {}: {} mesh geoms replaced by the enclosing primitive of least volume \
         (env/src/import/fit.rs): collision geoms {}; visual-only geoms {}",
        path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
        fits.len(),
        summary(true),
        summary(false)
    ));
    notes.push(
        "every body carries its compiled inertial explicitly: masses, centres of mass and inertias are the \
         source model's"
            .into(),
    );
    notes.extend(rebuilt.iter().cloned());
    if !exclusions.is_empty() {
        let list: Vec<String> = exclusions.iter().map(|(a, b)| format!("{a}/{b}")).collect();
        notes.push(format!(
            "contact exclusions added for links whose fitted shapes touch in the zero pose: {}",
            list.join(", ")
        ));
    }
    if !shell_fixed.is_empty() {
        notes.push(format!(
            "the source does not compile as published on MuJoCo 3.17 (\"mesh volume is too small\"): mesh(es) {} \
             were compiled with inertia=\"shell\" to read the model",
            shell_fixed.join(", ")
        ));
    }
    notes
}
