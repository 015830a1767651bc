//! Applying a design point to a model through MuJoCo's own editor (`MjSpec`).
//!
//! # The deformation
//!
//! Each body `b` gets a diagonal size scaling `S = diag(s_x, s_y, s_z)` and a
//! mass factor `m`: the values of its link group, or, for a body without
//! joints that no group names, those of its parent (it is folded into the
//! link it is welded to); a jointed body that no group names keeps `S = 1`,
//! `m = 1`. The axes of `S` are the **world axes of the rest pose** (the
//! model at `qpos0`: X forward, Y left, Z up for the conventional humanoid),
//! not each body's own frame: "thigh Z" is the thigh's length on every
//! robot whatever its frame conventions, and a left link and its mirrored
//! right twin stay mirror images (`S` commutes with the y ↦ −y mirror).
//!
//! In body `b`'s own frame, whose rest rotation relative to the world is
//! `R_b`, the scaling is the symmetric map `A_b = R_bᵀ S R_b`, and an element
//! inside a `<frame>` of rotation `R_f` (relative to the body) sees
//! `A = R_fᵀ A_b R_f`. Every position expressed in the body is mapped by it:
//!
//! - the attachment points (`pos`) of child bodies, so the next link moves
//!   with the end of the scaled one and neighbouring links stay connected
//!   (the kinematic, Denavit–Hartenberg-like structure is kept: joint axes
//!   and body orientations are not changed);
//! - geom, site, joint-anchor, camera and light positions and `<frame>`
//!   positions; the end points of `fromto` geoms and sites (exact);
//! - the centre of mass (`ipos`).
//!
//! Sizes follow the stretch of each element's own axes, `k_j = |A R_e e_j|`
//! with `R_e` the element's rotation: box and ellipsoid half-sizes
//! `size_j · k_j`; capsule and cylinder half-length `· k_z` and radius
//! `· sqrt(|cof(A) ẑ|)` (the square root of the cross-section's area
//! factor); sphere radius `· det(A)^(1/3)` (volume-preserving); mesh geoms
//! (and primitives fitted to a mesh) the mesh's `scale` attribute, `scale_j ·
//! k_j` along the mesh's axes. This is exact whenever the element's axes are
//! aligned with the world axes at rest (every box of the bundled robots, and
//! the usual URDF-converted mesh); for an oblique element it is the nearest
//! axis-aligned stretch (a sheared box is not a box). A mesh asset used by
//! geoms that this point scales differently is copied (`<name>__<k>`) so that
//! each keeps its own scale; the copy that keeps the original name is the
//! one whose scale is unchanged when there is one.
//!
//! # Mass and inertia
//!
//! Mass follows the mass parameter alone, `M' = m·M`, whatever the size
//! (Table I scales `<inertial>`); inertia follows both. For an explicit
//! `<inertial>` with principal moments `I` in the frame `R_i` the body's
//! mass distribution is the linear image of the old one under `A`, so the
//! second-moment matrix `C = ∫ρ x xᵀ = tr(J)/2·1 − J` (with `J = R_i diag(I)
//! R_iᵀ`) becomes
//!
//! ```text
//!   C' = m · A C A,      J' = tr(C')·1 − C',
//! ```
//!
//! i.e. for an aligned scaling `c'_k = m·s_k²·c_k` and `I'_xx = m·(s_y² c_y +
//! s_z² c_z)` (a uniform solid box: `I_xx ∝ m (s_y² b² + s_z² c²)`). `J'` is
//! diagonalised again (MuJoCo's `mju_eig3`) when `A` is not diagonal in the
//! inertial frame, otherwise the frame is kept. `C'` is positive
//! semi-definite (negative `c_k`, the slack of a model that violates the
//! triangle inequality, are clamped to 0 first), so `J'` has non-negative
//! moments that satisfy the triangle inequality `I_a + I_b ≥ I_c`. At unit
//! size `J' = m·J` exactly. A body whose inertia MuJoCo derives from its
//! geoms (no `<inertial>`, or `inertiafromgeom="true"`) gets its geoms'
//! `mass` scaled by `m`, or their `density` by `m / v` with `v` the volume
//! factor of the geom's new size, so that again `M' = m·M` and MuJoCo computes
//! the inertia of the scaled shapes itself.
//!
//! # Joints
//!
//! A joint group's stiffness factor scales the position servos that drive
//! its joints — `gainprm[0] = kp` and `biasprm[1] = −kp`, so the servo stays
//! a PD servo (`biasprm[2] = −kv` is kept) — and any passive joint stiffness
//! (none of the bundled models has one); the damping factor scales the
//! joints' `damping` (and an actuator's own passive `damping`). Joint
//! ranges, axes, armature and friction loss are kept.
//!
//! # Precision
//!
//! Every value written here is rounded as MuJoCo's XML writer prints it (6
//! significant digits, 0 below 1e-12, unit quaternions at their printed
//! fixpoint), so that the saved XML, the file the hash names, holds exactly
//! the values the in-memory model was compiled from.
//!
//! Not scaled: equality-constraint anchors, tendon wrapping geometry other
//! than through sites and geoms, and height fields.

use std::collections::HashMap;
use std::ffi::c_char;

use mujoco_rs::mujoco_c::{
    mjs_getFrame, mjs_getParent, mjs_resolveOrientation, mjsBody, mjsFrame, mjsGeom,
    mjtGeomInertia, mjtInertiaFromGeom, mjtMeshInertia, mjtOrientation, mju_eig3,
};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::{MjsBody, MjsGeom, MjsOrientation, MjsSite};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::error::{EnvError, Result};
use crate::sim::quat_to_mat;

/// Size and mass factors of one body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LinkScale {
    /// Size factors along the world axes of the rest pose.
    pub size: [f64; 3],
    /// Mass factor.
    pub mass: f64,
}

impl LinkScale {
    pub(crate) const IDENTITY: LinkScale = LinkScale {
        size: [1.0; 3],
        mass: 1.0,
    };

    fn unit_size(&self) -> bool {
        self.size == [1.0; 3]
    }
}

/// Servo stiffness and damping factors of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointScale {
    /// Factor of the position servo's kp (and passive stiffness).
    pub stiffness: f64,
    /// Factor of the joint damping.
    pub damping: f64,
}

/// What a point does to a model: factors per body and per joint name.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scales {
    /// Body name → its link group's factors (folded bodies are found by the traversal).
    pub bodies: HashMap<String, LinkScale>,
    /// Joint name → its joint group's factors.
    pub joints: HashMap<String, JointScale>,
}

// ---------------------------------------------------------------------------
// MuJoCo writes numbers with 6 significant digits (`%g`), and values below
// 1e-12 in magnitude as 0. Every value this
// module writes is rounded the same way, so that the model compiled from
// the edited spec is bit for bit the model of its canonical XML: the file a
// hash names *is* the model that was trained and evaluated.

/// `v` as MuJoCo's XML writer prints it (6 significant digits, and 0 for
/// |v| < 1e-12), read back.
pub(crate) fn r6(v: f64) -> f64 {
    if !v.is_finite() {
        return v;
    }
    if v.abs() < 1e-12 {
        return 0.0;
    }
    format!("{v:.5e}").parse().unwrap_or(v)
}

fn r6v<const N: usize>(a: [f64; N]) -> [f64; N] {
    a.map(r6)
}

/// A unit quaternion that the writer prints unchanged: it normalises a
/// quaternion before printing it, so iterate `q ← r6(q/|q|)` to its fixpoint
/// (one or two steps).
fn r6_quat(q: [f64; 4]) -> [f64; 4] {
    let unit = |q: [f64; 4]| {
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        q.map(|c| c / n)
    };
    let mut q = r6v(unit(q));
    for _ in 0..8 {
        let next = r6v(unit(q));
        if next == q {
            break;
        }
        q = next;
    }
    q
}

// ---------------------------------------------------------------------------
// 3×3 algebra (nalgebra), for rotations and scalings.

/// The rotation matrix of a MuJoCo quaternion (w, x, y, z), normalised first
/// ([`quat_to_mat`], whose row-major array the importer shares).
fn rotation_of(q: [f64; 4]) -> Matrix3<f64> {
    let r = quat_to_mat(q);
    Matrix3::from_fn(|i, j| r[i][j])
}

/// `a p` for a position `p` as the spec stores it.
fn map_point(a: &Matrix3<f64>, p: &[f64; 3]) -> [f64; 3] {
    (a * Vector3::from(*p)).into()
}

/// `Rᵀ diag(s) R`: the world-axis scaling `s` seen in a frame of rotation `R`.
fn scaling_in_frame(r: &Matrix3<f64>, s: &[f64; 3]) -> Matrix3<f64> {
    r.transpose() * (Matrix3::from_diagonal(&Vector3::from(*s)) * r)
}

/// `Rᵀ A R`.
fn conjugate(a: &Matrix3<f64>, r: &Matrix3<f64>) -> Matrix3<f64> {
    r.transpose() * (a * r)
}

/// The stretch `|A R e_j|` of each axis `j` of an element of rotation `r`.
fn axis_stretches(a: &Matrix3<f64>, r: &Matrix3<f64>) -> [f64; 3] {
    std::array::from_fn(|j| (a * r.column(j)).norm())
}

/// Area factor of the plane orthogonal to the unit vector `z` under `a`
/// (`|cof(a) z|`), computed from any orthonormal pair spanning the plane.
fn area_factor(a: &Matrix3<f64>, z: &Vector3<f64>) -> f64 {
    let helper = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = z.cross(&helper).normalize();
    let v = z.cross(&u);
    (a * u).cross(&(a * v)).norm()
}

// ---------------------------------------------------------------------------
// Orientation conventions of the spec.

struct Convention {
    degree: bool,
    eulerseq: [c_char; 4],
    inertia_from_geom: mjtInertiaFromGeom,
}

impl Convention {
    fn of(spec: &MjSpec) -> Self {
        let c = spec.compiler();
        let seq = c.eulerseq();
        Self {
            degree: c.degree(),
            eulerseq: [seq[0], seq[1], seq[2], 0],
            inertia_from_geom: c.inertiafromgeom(),
        }
    }

    /// The rotation an element's `quat` / alternative orientation stands for.
    fn rotation(&self, quat: &[f64; 4], alt: &MjsOrientation, what: &str) -> Result<Matrix3<f64>> {
        if alt.type_ == mjtOrientation::mjORIENTATION_QUAT {
            return Ok(rotation_of(*quat));
        }
        let mut q = *quat;
        // SAFETY: `q` is a valid 4-array, `eulerseq` is NUL-terminated and
        // `alt` a valid orientation struct; MuJoCo keeps no pointer.
        let err = unsafe {
            mjs_resolveOrientation(&mut q, self.degree as u8, self.eulerseq.as_ptr(), alt)
        };
        if !err.is_null() {
            // SAFETY: MuJoCo returns a NUL-terminated static message.
            let msg = unsafe { std::ffi::CStr::from_ptr(err) }
                .to_string_lossy()
                .into_owned();
            return Err(EnvError::Other(format!(
                "cannot resolve the orientation of {what}: {msg}"
            )));
        }
        Ok(rotation_of(q))
    }
}

/// `<frame>` elements: rotation of each relative to its body (frames nest),
/// so that elements inside one see the body's scaling in their own axes.
struct Frames {
    /// Frame pointer → (rotation relative to its parent frame or body, parent frame pointer or 0, position).
    raw: HashMap<usize, (Matrix3<f64>, usize, [f64; 3], usize)>,
}

impl Frames {
    fn of(spec: &MjSpec, conv: &Convention) -> Result<Self> {
        let mut raw = HashMap::new();
        for f in spec.frame_iter() {
            let ptr = f.ffi() as *const mjsFrame as usize;
            // SAFETY: the element belongs to the live spec borrowed here.
            let parent = unsafe { mjs_getFrame(f.element_pointer()) } as usize;
            // SAFETY: as above; every frame lives in a body.
            let body = unsafe { mjs_getParent(f.element_pointer()) } as usize;
            let r = conv.rotation(f.quat(), f.alt(), &format!("frame '{}'", f.name()))?;
            raw.insert(ptr, (r, parent, *f.pos(), body));
        }
        Ok(Self { raw })
    }

    /// Rotation of frame `ptr` (0: none) relative to its body.
    fn rotation(&self, ptr: usize) -> Matrix3<f64> {
        let mut p = ptr;
        // Compose outward: R = R_outer · … · R_inner.
        let mut chain = Vec::new();
        while p != 0 {
            let Some(&(rot, parent, _, _)) = self.raw.get(&p) else {
                break;
            };
            chain.push(rot);
            p = parent;
        }
        chain
            .iter()
            .rev()
            .fold(Matrix3::identity(), |r, rot| r * rot)
    }
}

fn frame_of<T: SpecElement>(e: &T) -> usize {
    // SAFETY: the element belongs to a live spec.
    unsafe { mjs_getFrame(e.element_pointer()) as usize }
}

/// The map `A` an element in frame `frame` of a body with map `a_body` sees.
fn element_map(frames: &Frames, frame: usize, a_body: &Matrix3<f64>) -> Matrix3<f64> {
    if frame == 0 {
        *a_body
    } else {
        conjugate(a_body, &frames.rotation(frame))
    }
}

// ---------------------------------------------------------------------------
// The traversal.

/// A body's rest rotation in the world and its factors.
#[derive(Clone, Copy)]
struct Placement {
    rotation: Matrix3<f64>,
    scale: LinkScale,
    /// `R_bᵀ S R_b`.
    map: Matrix3<f64>,
}

/// A mesh geom's wish: geom index (spec order) and the mesh scale it needs.
struct MeshWish {
    geom: usize,
    mesh: String,
    scale: [f64; 3],
}

struct Ctx<'a> {
    conv: Convention,
    frames: Frames,
    scales: &'a Scales,
    /// Geom pointer → index in the spec's geom order.
    geom_index: HashMap<usize, usize>,
    /// Mesh name → (scale, whether its inertia is a shell).
    meshes: HashMap<String, ([f64; 3], bool)>,
    /// Mesh wishes, by geom index (every mesh geom has one).
    wishes: HashMap<usize, MeshWish>,
    /// Body pointer → its map `A_b` (for `<frame>` positions).
    body_maps: HashMap<usize, Matrix3<f64>>,
}

/// Applies `scales` to `spec` (see the module docs). The spec must not have
/// been edited by a previous call.
pub(crate) fn apply(spec: &mut MjSpec, scales: &Scales) -> Result<()> {
    let conv = Convention::of(spec);
    let frames = Frames::of(spec, &conv)?;
    let mut meshes = HashMap::new();
    for m in spec.mesh_iter() {
        let shell = m.inertia() == mjtMeshInertia::mjMESH_INERTIA_SHELL;
        meshes.insert(mesh_name(m.name(), m.file()), (*m.scale(), shell));
    }
    let mut geom_index = HashMap::new();
    let mut wishes = HashMap::new();
    for (i, g) in spec.geom_iter().enumerate() {
        geom_index.insert(g.ffi() as *const mjsGeom as usize, i);
        let mesh = g.meshname();
        if !mesh.is_empty()
            && let Some((scale, _)) = meshes.get(mesh)
        {
            wishes.insert(
                i,
                MeshWish {
                    geom: i,
                    mesh: mesh.to_string(),
                    scale: *scale,
                },
            );
        }
    }
    let mut ctx = Ctx {
        conv,
        frames,
        scales,
        geom_index,
        meshes,
        wishes,
        body_maps: HashMap::new(),
    };

    let world = Placement {
        rotation: Matrix3::identity(),
        scale: LinkScale::IDENTITY,
        map: Matrix3::identity(),
    };
    for child in spec.world_body_mut().body_iter_mut() {
        visit(child, &world, &mut ctx)?;
    }

    // Frame positions are expressed in their container: map them with it.
    let mut frame_pos = HashMap::new();
    for (&ptr, &(_, parent, pos, body)) in &ctx.frames.raw {
        if let Some(a_body) = ctx.body_maps.get(&body) {
            let a = element_map(&ctx.frames, parent, a_body);
            frame_pos.insert(ptr, r6v(map_point(&a, &pos)));
        }
    }
    for f in spec.frame_iter_mut() {
        if let Some(p) = frame_pos.get(&(f.ffi() as *const mjsFrame as usize)) {
            *f.pos_mut() = *p;
        }
    }

    resolve_meshes(spec, &ctx)?;
    scale_joints(spec, scales);
    Ok(())
}

/// MuJoCo names an unnamed mesh after its file's stem.
fn mesh_name(name: &str, file: &str) -> String {
    if !name.is_empty() {
        return name.to_string();
    }
    let base = file.rsplit(['/', '\\']).next().unwrap_or(file);
    base.rsplit_once('.')
        .map(|(s, _)| s)
        .unwrap_or(base)
        .to_string()
}

fn visit(body: &mut MjsBody, parent: &Placement, ctx: &mut Ctx) -> Result<()> {
    let name = body.name().to_string();
    let what = if name.is_empty() {
        "an unnamed body".to_string()
    } else {
        format!("body '{name}'")
    };
    // The body's frame is expressed in its container (the parent body, or a
    // `<frame>` of it): its attachment point moves with the parent's scaling.
    let frame = frame_of(body);
    let container = if frame == 0 {
        Matrix3::identity()
    } else {
        ctx.frames.rotation(frame)
    };
    if !parent.scale.unit_size() {
        let a = conjugate(&parent.map, &container);
        *body.pos_mut() = r6v(map_point(&a, body.pos()));
    }
    let own = ctx.conv.rotation(body.quat(), body.alt(), &what)?;
    let rotation = parent.rotation * container * own;
    let has_joint = body.joint_iter(false).next().is_some();
    let scale = match ctx.scales.bodies.get(&name) {
        Some(s) => *s,
        // A body welded to its parent is part of the parent's link.
        None if !has_joint => parent.scale,
        None => LinkScale::IDENTITY,
    };
    let map = scaling_in_frame(&rotation, &scale.size);
    ctx.body_maps
        .insert(body.ffi() as *const mjsBody as usize, map);
    if scale != LinkScale::IDENTITY {
        edit_body(body, &map, &scale, &what, ctx)?;
    }
    let here = Placement {
        rotation,
        scale,
        map,
    };
    for child in body.body_iter_mut() {
        visit(child, &here, ctx)?;
    }
    Ok(())
}

fn edit_body(
    body: &mut MjsBody,
    a_body: &Matrix3<f64>,
    scale: &LinkScale,
    what: &str,
    ctx: &mut Ctx,
) -> Result<()> {
    let resize = !scale.unit_size();
    let m = scale.mass;
    let from_geoms = match ctx.conv.inertia_from_geom {
        mjtInertiaFromGeom::mjINERTIAFROMGEOM_TRUE => true,
        mjtInertiaFromGeom::mjINERTIAFROMGEOM_FALSE => false,
        mjtInertiaFromGeom::mjINERTIAFROMGEOM_AUTO => !body.explicitinertial(),
    };

    for g in body.geom_iter_mut(false) {
        let a = element_map(&ctx.frames, frame_of(g), a_body);
        let volume = if resize {
            resize_geom(g, &a, ctx)?
        } else {
            1.0
        };
        if from_geoms && (m != 1.0 || volume != 1.0) {
            if g.mass().is_nan() {
                g.set_density(r6(g.density() * m / volume));
            } else {
                g.set_mass(r6(g.mass() * m));
            }
        }
    }
    if resize {
        for s in body.site_iter_mut(false) {
            let a = element_map(&ctx.frames, frame_of(s), a_body);
            resize_site(s, &a, &ctx.conv)?;
        }
        for j in body.joint_iter_mut(false) {
            let a = element_map(&ctx.frames, frame_of(j), a_body);
            *j.pos_mut() = r6v(map_point(&a, j.pos()));
        }
        for c in body.camera_iter_mut(false) {
            let a = element_map(&ctx.frames, frame_of(c), a_body);
            *c.pos_mut() = r6v(map_point(&a, c.pos()));
        }
        for l in body.light_iter_mut(false) {
            let a = element_map(&ctx.frames, frame_of(l), a_body);
            *l.pos_mut() = r6v(map_point(&a, l.pos()));
        }
    }
    if !from_geoms {
        scale_inertial(body, a_body, scale, what, &ctx.conv)?;
    }
    Ok(())
}

/// Resizes one geom; returns its volume factor (for density-based mass).
fn resize_geom(g: &mut MjsGeom, a: &Matrix3<f64>, ctx: &mut Ctx) -> Result<f64> {
    use mujoco_rs::mujoco_c::_mjtGeomBase::*;
    let ty = g.type_();
    let mesh = g.meshname().to_string();
    let what = if g.name().is_empty() {
        "a geom".to_string()
    } else {
        format!("geom '{}'", g.name())
    };
    let fromto = *g.fromto();
    if !mesh.is_empty() {
        // Mesh geoms, and primitives fitted to a mesh: scale the mesh itself.
        *g.pos_mut() = r6v(map_point(a, g.pos()));
        let r = ctx.conv.rotation(g.quat(), g.alt(), &what)?;
        let k = axis_stretches(a, &r);
        let index = ctx
            .geom_index
            .get(&(g.ffi() as *const mjsGeom as usize))
            .copied();
        let (base, shell) = ctx.meshes.get(&mesh).copied().ok_or_else(|| {
            EnvError::Other(format!(
                "{what} uses mesh '{mesh}', which the model does not define"
            ))
        })?;
        if let Some(i) = index
            && let Some(w) = ctx.wishes.get_mut(&i)
        {
            w.scale = r6v(std::array::from_fn(|j| base[j] * k[j]));
        }
        let v = k[0] * k[1] * k[2];
        let shell = shell || g.typeinertia() == mjtGeomInertia::mjINERTIA_SHELL;
        return Ok(if shell { v.powf(2.0 / 3.0) } else { v });
    }
    if !fromto[0].is_nan()
        && matches!(
            ty,
            mjGEOM_CAPSULE | mjGEOM_CYLINDER | mjGEOM_BOX | mjGEOM_ELLIPSOID
        )
    {
        let p1 = Vector3::new(fromto[0], fromto[1], fromto[2]);
        let p2 = Vector3::new(fromto[3], fromto[4], fromto[5]);
        let (q1, q2) = (a * p1, a * p2);
        let d = p2 - p1;
        let len = d.norm();
        let kz = (q2 - q1).norm() / len.max(f64::MIN_POSITIVE);
        let kr = if len > 0.0 {
            area_factor(a, &(d / len)).sqrt()
        } else {
            a.determinant().cbrt()
        };
        *g.fromto_mut() = r6v([q1.x, q1.y, q1.z, q2.x, q2.y, q2.z]);
        let size = g.size_mut();
        let (r, h) = (size[0], 0.5 * len);
        size[0] *= kr;
        if matches!(ty, mjGEOM_BOX | mjGEOM_ELLIPSOID) {
            size[1] *= kr;
        } else {
            size[2] = 0.0;
        }
        *size = r6v(*size);
        return Ok(match ty {
            mjGEOM_CAPSULE => capsule_volume(r * kr, h * kz) / capsule_volume(r, h),
            _ => kr * kr * kz,
        });
    }
    *g.pos_mut() = r6v(map_point(a, g.pos()));
    let r = ctx.conv.rotation(g.quat(), g.alt(), &what)?;
    let k = axis_stretches(a, &r);
    let size = g.size_mut();
    let volume = match ty {
        mjGEOM_SPHERE => {
            let c = a.determinant().cbrt();
            size[0] *= c;
            c * c * c
        }
        mjGEOM_CAPSULE | mjGEOM_CYLINDER => {
            let kr = area_factor(a, &r.column(2).into_owned()).sqrt();
            let (r0, h0) = (size[0], size[1]);
            size[0] *= kr;
            size[1] *= k[2];
            if ty == mjGEOM_CAPSULE {
                capsule_volume(size[0], size[1]) / capsule_volume(r0, h0)
            } else {
                kr * kr * k[2]
            }
        }
        mjGEOM_BOX | mjGEOM_ELLIPSOID => {
            for j in 0..3 {
                size[j] *= k[j];
            }
            k[0] * k[1] * k[2]
        }
        // Planes, height fields and SDFs have no size a link scaling should change.
        _ => 1.0,
    };
    // The writer prints only the entries a type uses: clear the others so the
    // model compiled here is the model of the saved file.
    match ty {
        mjGEOM_SPHERE => (size[1], size[2]) = (0.0, 0.0),
        mjGEOM_CAPSULE | mjGEOM_CYLINDER => size[2] = 0.0,
        _ => {}
    }
    *size = r6v(*size);
    Ok(volume)
}

fn capsule_volume(r: f64, h: f64) -> f64 {
    std::f64::consts::PI * r * r * (2.0 * h + 4.0 / 3.0 * r)
}

fn resize_site(s: &mut MjsSite, a: &Matrix3<f64>, conv: &Convention) -> Result<()> {
    use mujoco_rs::mujoco_c::_mjtGeomBase::*;
    let ty = s.type_();
    let fromto = *s.fromto();
    if !fromto[0].is_nan() {
        let q1 = a * Vector3::new(fromto[0], fromto[1], fromto[2]);
        let q2 = a * Vector3::new(fromto[3], fromto[4], fromto[5]);
        *s.fromto_mut() = r6v([q1.x, q1.y, q1.z, q2.x, q2.y, q2.z]);
        return Ok(());
    }
    *s.pos_mut() = r6v(map_point(a, s.pos()));
    let what = format!("site '{}'", s.name());
    let r = conv.rotation(s.quat(), s.alt(), &what)?;
    let k = axis_stretches(a, &r);
    let size = s.size_mut();
    match ty {
        mjGEOM_SPHERE => size[0] *= a.determinant().cbrt(),
        mjGEOM_CAPSULE | mjGEOM_CYLINDER => {
            size[0] *= area_factor(a, &r.column(2).into_owned()).sqrt();
            size[1] *= k[2];
        }
        _ => {
            for j in 0..3 {
                size[j] *= k[j];
            }
        }
    }
    *size = r6v(*size);
    Ok(())
}

/// Scales an explicit inertial (see the module docs for the formula).
fn scale_inertial(
    body: &mut MjsBody,
    a: &Matrix3<f64>,
    scale: &LinkScale,
    what: &str,
    conv: &Convention,
) -> Result<()> {
    let m = scale.mass;
    body.set_mass(r6(body.mass() * m));
    let full = *body.fullinertia();
    if scale.unit_size() {
        // J' = m·J exactly: no round-off at unit size.
        if full[0].is_nan() {
            *body.inertia_mut() = body.inertia().map(|i| r6(i * m));
        } else {
            *body.fullinertia_mut() = full.map(|i| r6(i * m));
        }
        return Ok(());
    }
    *body.ipos_mut() = r6v(map_point(a, body.ipos()));
    if !full[0].is_nan() {
        // fullinertia = (ixx, iyy, izz, ixy, ixz, iyz) in the body frame;
        // MuJoCo diagonalises it at compile time.
        #[rustfmt::skip]
        let j = Matrix3::new(
            full[0], full[3], full[4],
            full[3], full[1], full[5],
            full[4], full[5], full[2],
        );
        let j2 = scale_tensor(&j, a, m);
        *body.fullinertia_mut() = r6v([
            j2[(0, 0)],
            j2[(1, 1)],
            j2[(2, 2)],
            j2[(0, 1)],
            j2[(0, 2)],
            j2[(1, 2)],
        ]);
        return Ok(());
    }
    let ri = conv.rotation(
        body.iquat(),
        body.ialt(),
        &format!("the inertial frame of {what}"),
    )?;
    let inertia = *body.inertia();
    let d = conjugate(a, &ri);
    let scale_max = d[(0, 0)].abs().max(d[(1, 1)].abs()).max(d[(2, 2)].abs());
    let off = d[(0, 1)].abs().max(d[(0, 2)].abs()).max(d[(1, 2)].abs());
    if off <= 1e-12 * scale_max {
        // Aligned with the principal axes: c'_k = m·d_k²·c_k, frame kept.
        let half = 0.5 * (inertia[0] + inertia[1] + inertia[2]);
        let c: [f64; 3] =
            std::array::from_fn(|k| m * d[(k, k)] * d[(k, k)] * (half - inertia[k]).max(0.0));
        *body.inertia_mut() = r6v([c[1] + c[2], c[0] + c[2], c[0] + c[1]]);
        return Ok(());
    }
    let j = ri * (Matrix3::from_diagonal(&Vector3::from(inertia)) * ri.transpose());
    let j2 = scale_tensor(&j, a, m);
    // MuJoCo's own eigen-solver, so that the principal axes (their order and
    // signs, hence `iquat`) are those MuJoCo would compute from the tensor.
    let flat: [f64; 9] = std::array::from_fn(|k| j2[(k / 3, k % 3)]);
    let mut eigval = [0.0; 3];
    let mut eigvec = [0.0; 9];
    let mut quat = [1.0, 0.0, 0.0, 0.0];
    // SAFETY: plain arrays of the sizes MuJoCo expects.
    unsafe { mju_eig3(&mut eigval, &mut eigvec, &mut quat, &flat) };
    *body.inertia_mut() = eigval.map(|v| r6(v.max(0.0)));
    *body.iquat_mut() = r6_quat(quat);
    body.ialt_mut().switch_quat();
    Ok(())
}

/// `J' = tr(C')·1 − C'` with `C' = m·A C A`, `C = tr(J)/2·1 − J` (PSD-clamped).
fn scale_tensor(j: &Matrix3<f64>, a: &Matrix3<f64>, m: f64) -> Matrix3<f64> {
    let mut c = Matrix3::from_diagonal_element(0.5 * j.trace()) - j;
    clamp_psd(&mut c);
    let c2 = (a * (c * a)) * m;
    Matrix3::from_diagonal_element(c2.trace()) - c2
}

/// Clamps the negative eigenvalues of a symmetric matrix to zero.
fn clamp_psd(c: &mut Matrix3<f64>) {
    let mut eigen = SymmetricEigen::new(*c);
    if eigen.eigenvalues.iter().all(|&v| v >= 0.0) {
        return;
    }
    // `c = V diag(λ) Vᵀ`: rebuild it with max(λ, 0).
    eigen.eigenvalues.apply(|v| *v = v.max(0.0));
    *c = eigen.recompose();
}

/// One wished mesh scale and the geoms (spec order) that wish it.
type ScaleGroup = ([f64; 3], Vec<usize>);

/// Sets each mesh's scale; copies a mesh whose geoms want different scales.
fn resolve_meshes(spec: &mut MjSpec, ctx: &Ctx) -> Result<()> {
    // Mesh → distinct wished scales (in geom order) and each geom's choice.
    let mut by_mesh: HashMap<&str, Vec<ScaleGroup>> = HashMap::new();
    let mut order: Vec<&MeshWish> = ctx.wishes.values().collect();
    order.sort_by_key(|w| w.geom);
    for w in order {
        let groups = by_mesh.entry(&w.mesh).or_default();
        match groups.iter_mut().find(|(s, _)| same_scale(s, &w.scale)) {
            Some((_, geoms)) => geoms.push(w.geom),
            None => groups.push((w.scale, vec![w.geom])),
        }
    }
    let mut rename: HashMap<usize, String> = HashMap::new();
    let mut copies: Vec<(String, String, [f64; 3])> = Vec::new();
    let mut set_scale: HashMap<String, [f64; 3]> = HashMap::new();
    let mut names: Vec<&&str> = by_mesh.keys().collect();
    names.sort();
    for mesh in names {
        let groups = &by_mesh[*mesh];
        let (base, _) = ctx.meshes[*mesh];
        // The geoms whose scale is unchanged keep the original asset.
        let keep = groups
            .iter()
            .position(|(s, _)| same_scale(s, &base))
            .unwrap_or(0);
        set_scale.insert(mesh.to_string(), groups[keep].0);
        let mut k = 0;
        for (i, (scale, geoms)) in groups.iter().enumerate() {
            if i == keep {
                continue;
            }
            k += 1;
            let copy = format!("{mesh}__{k}");
            for &g in geoms {
                rename.insert(g, copy.clone());
            }
            copies.push((mesh.to_string(), copy, *scale));
        }
    }
    for (mesh, copy, scale) in &copies {
        copy_mesh(spec, mesh, copy, *scale)?;
    }
    for m in spec.mesh_iter_mut() {
        let name = mesh_name(m.name(), m.file());
        if let Some(s) = set_scale.get(&name)
            && s != m.scale()
        {
            *m.scale_mut() = *s;
        }
    }
    if !rename.is_empty() {
        for (i, g) in spec.geom_iter_mut().enumerate() {
            if let Some(copy) = rename.get(&i) {
                g.set_meshname(copy);
            }
        }
    }
    Ok(())
}

fn same_scale(a: &[f64; 3], b: &[f64; 3]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()))
}

fn copy_mesh(spec: &mut MjSpec, mesh: &str, copy: &str, scale: [f64; 3]) -> Result<()> {
    let src = spec
        .mesh_iter()
        .find(|m| mesh_name(m.name(), m.file()) == mesh)
        .ok_or_else(|| EnvError::Other(format!("mesh '{mesh}' not found")))?;
    if src.file().is_empty() {
        return Err(EnvError::Other(format!(
            "mesh '{mesh}' is shared by geoms that this design point scales differently, and it has no \
             file to copy it from (inline vertex data): give each link its own mesh asset"
        )));
    }
    let (file, content_type, material) = (
        src.file().to_string(),
        src.content_type().to_string(),
        src.material().to_string(),
    );
    let (refpos, refquat, inertia) = (*src.refpos(), *src.refquat(), src.inertia());
    let (maxhullvert, smoothnormal) = (src.maxhullvert(), src.smoothnormal());
    let m = spec.add_mesh();
    m.set_name(copy)
        .map_err(|e| EnvError::Other(format!("cannot add mesh '{copy}': {e}")))?;
    m.set_file(&file);
    if !content_type.is_empty() {
        m.set_content_type(&content_type);
    }
    if !material.is_empty() {
        m.set_material(&material);
    }
    *m.scale_mut() = scale;
    *m.refpos_mut() = refpos;
    *m.refquat_mut() = refquat;
    m.set_inertia(inertia);
    m.set_maxhullvert(maxhullvert);
    m.set_smoothnormal(smoothnormal);
    Ok(())
}

fn scale_joints(spec: &mut MjSpec, scales: &Scales) {
    if scales.joints.is_empty() {
        return;
    }
    for j in spec.joint_iter_mut() {
        let Some(s) = scales.joints.get(j.name()) else {
            continue;
        };
        if s.damping != 1.0 {
            *j.damping_mut() = j.damping().map(|d| r6(d * s.damping));
        }
        if s.stiffness != 1.0 {
            *j.stiffness_mut() = j.stiffness().map(|k| r6(k * s.stiffness));
        }
    }
    for act in spec.actuator_iter_mut() {
        if !matches!(
            act.trntype(),
            MjtTrn::mjTRN_JOINT | MjtTrn::mjTRN_JOINTINPARENT
        ) {
            continue;
        }
        let Some(s) = scales.joints.get(act.target()) else {
            continue;
        };
        let kp = act.gainprm()[0];
        let servo = act.gaintype() == MjtGain::mjGAIN_FIXED
            && act.biastype() == MjtBias::mjBIAS_AFFINE
            && (act.biasprm()[1] + kp).abs() <= 1e-12 * kp.abs().max(1.0);
        if servo && s.stiffness != 1.0 {
            let kp2 = r6(kp * s.stiffness);
            act.gainprm_mut()[0] = kp2;
            act.biasprm_mut()[1] = -kp2;
        }
        if s.damping != 1.0 {
            *act.damping_mut() = act.damping().map(|d| r6(d * s.damping));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_in_a_rotated_frame_is_symmetric_and_exact_on_aligned_axes() {
        // A frame rotated 90° about z: its x axis is the world's y.
        let r = rotation_of([
            std::f64::consts::FRAC_1_SQRT_2,
            0.0,
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
        ]);
        let a = scaling_in_frame(&r, &[1.0, 2.0, 3.0]);
        assert!(
            (a[(0, 0)] - 2.0).abs() < 1e-12
                && (a[(1, 1)] - 1.0).abs() < 1e-12
                && (a[(2, 2)] - 3.0).abs() < 1e-12
        );
        assert!((a[(0, 1)] - a[(1, 0)]).abs() < 1e-15);
        assert!((area_factor(&a, &Vector3::z()) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn inertia_tensor_follows_a_box_scaling() {
        // A solid box of half-sizes (a, b, c), mass 1: I_xx = (b² + c²)/3.
        let (a, b, c) = (0.1, 0.2, 0.3);
        let box_inertia = |a: f64, b: f64, c: f64, m: f64| {
            [
                m * (b * b + c * c) / 3.0,
                m * (a * a + c * c) / 3.0,
                m * (a * a + b * b) / 3.0,
            ]
        };
        let i = box_inertia(a, b, c, 1.0);
        let j = Matrix3::from_diagonal(&Vector3::from(i));
        let s = [1.1, 0.9, 1.2];
        let sm = Matrix3::from_diagonal(&Vector3::from(s));
        let j2 = scale_tensor(&j, &sm, 1.3);
        let want = box_inertia(a * s[0], b * s[1], c * s[2], 1.3);
        for k in 0..3 {
            assert!(
                (j2[(k, k)] - want[k]).abs() < 1e-12,
                "{k}: {} vs {}",
                j2[(k, k)],
                want[k]
            );
        }
    }

    #[test]
    fn rounding_matches_mujocos_xml_writer() {
        // What `mj_saveXML` prints for these values (checked against MuJoCo 3.17).
        assert_eq!(r6(2.96074464), 2.96074);
        assert_eq!(r6(123456.789), 123457.0);
        assert_eq!(r6(0.0035258139935478248), 0.00352581);
        assert_eq!(r6(9.9e-13), 0.0);
        assert_eq!(r6(1.01e-12), 1.01e-12);
        // Quaternions are normalised before printing: r6_quat is a fixpoint.
        let q = r6_quat([0.979399538, -0.0317649174, 0.0320778176, -0.196821108]);
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert_eq!(r6v(q.map(|c| c / n)), q);
    }

    #[test]
    fn clamping_keeps_the_positive_part_of_a_second_moment() {
        let r = rotation_of([0.9, 0.1, -0.3, 0.2]);
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, -0.1, 2.0));
        let mut c = r * (d * r.transpose());
        clamp_psd(&mut c);
        let want = r * (Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 2.0)) * r.transpose());
        for i in 0..3 {
            for j in 0..3 {
                assert!((c[(i, j)] - want[(i, j)]).abs() < 1e-12, "{c:?}");
            }
        }
        // A positive definite matrix is left as it is.
        let pd = r * (Matrix3::from_diagonal(&Vector3::new(1.0, 0.5, 2.0)) * r.transpose());
        let mut same = pd;
        clamp_psd(&mut same);
        assert_eq!(same, pd);
    }

    #[test]
    fn unnamed_meshes_take_their_file_stem() {
        assert_eq!(mesh_name("", "simplified_convex/ll1.stl"), "ll1");
        assert_eq!(mesh_name("torso", "x.stl"), "torso");
    }
}
