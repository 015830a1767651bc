//! How a mesh geom becomes a primitive.
//!
//! MuJoCo collides a mesh through its convex hull, and mesh–mesh pairs are
//! the slow part of a humanoid's step. The import replaces each mesh geom by
//! the primitive that **encloses all of the mesh's vertices with the least
//! volume**, among:
//!
//! - a **box** aligned with one of a few candidate frames: the mesh's
//!   principal (inertia) axes, which MuJoCo's compiler puts in the geom's
//!   frame; the body's own axes (CAD parts are mostly drawn square to them);
//!   and the floating base's axes in the zero pose (square to the floor when
//!   the robot stands);
//! - a **capsule** along any axis of those frames, centred on the vertices'
//!   bounding box, with the smallest radius that holds every vertex's distance
//!   from the axis and the shortest length that then holds every vertex
//!   (a capsule whose length comes out zero is written as a sphere).
//!
//! A capsule is chosen when its volume is within [`CAPSULE_PREFERENCE`] of the
//! best box's: capsule contacts are the cheapest MuJoCo computes and a round
//! limb rolls on the floor as its hull does. Geoms of a **foot** (a body that
//! holds a foot site) are always boxes, so that the sole stays flat and the
//! robot stands on it at the published height.
//!
//! Because the primitive encloses the hull, no part of the robot reaches less
//! far than the mesh did: the soles stay where they were (the standing head
//! height is kept) and a fallen robot rests on the same extremes. The price is
//! some extra volume, which can make neighbouring links overlap in the zero
//! pose; the import excludes those pairs from collision
//! ([`super::exclusions`]).
//!
//! Ellipsoids are not offered: MuJoCo collides them through its general
//! convex solver, which is slower than the box and capsule routines, and the
//! point of the import is a fast model.

/// A capsule is taken over the best box when its volume is at most this
/// factor times the box's.
pub const CAPSULE_PREFERENCE: f64 = 1.1;

/// Smallest half-size written (m): a flat plate mesh still gets a valid box.
pub const MIN_HALF_SIZE: f64 = 5e-4;

/// The kind of primitive fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrimitiveKind {
    /// A box: `size` holds its three half-sizes.
    Box,
    /// A capsule along its local z: `size` holds radius and half-length.
    Capsule,
    /// A sphere: `size[0]` is its radius.
    Sphere,
}

impl PrimitiveKind {
    /// MuJoCo's name of the geom type.
    pub fn name(self) -> &'static str {
        match self {
            PrimitiveKind::Box => "box",
            PrimitiveKind::Capsule => "capsule",
            PrimitiveKind::Sphere => "sphere",
        }
    }
}

/// A fitted primitive, placed in its body's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Primitive {
    /// Its kind.
    pub kind: PrimitiveKind,
    /// MuJoCo's size parameters for that kind.
    pub size: [f64; 3],
    /// Position in the body frame.
    pub pos: [f64; 3],
    /// Orientation in the body frame (w, x, y, z).
    pub quat: [f64; 4],
    /// Its volume (m³).
    pub volume: f64,
    /// The candidate frame it is aligned with (for the import report).
    pub frame: &'static str,
}

/// A candidate frame: a rotation from the frame to the body frame.
#[derive(Clone, Copy, Debug)]
pub struct CandidateFrame {
    /// Name shown in the report.
    pub name: &'static str,
    /// Orientation in the body frame (w, x, y, z).
    pub quat: [f64; 4],
}

/// Fits the enclosing primitive of least volume to `vertices` (body frame),
/// per the rule in the module docs. `foot`: boxes only.
pub fn fit(vertices: &[[f64; 3]], frames: &[CandidateFrame], foot: bool) -> Option<Primitive> {
    if vertices.is_empty() || frames.is_empty() {
        return None;
    }
    let mut best_box: Option<Primitive> = None;
    let mut best_capsule: Option<Primitive> = None;
    for frame in frames {
        let r = quat_to_mat(frame.quat);
        // Coordinates in the candidate frame: u = Rᵀ x.
        let local: Vec<[f64; 3]> = vertices.iter().map(|v| mat_t_vec(&r, *v)).collect();
        let (lo, hi) = bounds(&local);
        let centre: [f64; 3] = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]));
        let half: [f64; 3] = std::array::from_fn(|k| (0.5 * (hi[k] - lo[k])).max(MIN_HALF_SIZE));
        let candidate = Primitive {
            kind: PrimitiveKind::Box,
            size: half,
            pos: mat_vec(&r, centre),
            quat: frame.quat,
            volume: 8.0 * half[0] * half[1] * half[2],
            frame: frame.name,
        };
        if best_box
            .as_ref()
            .is_none_or(|b| candidate.volume < b.volume)
        {
            best_box = Some(candidate);
        }
        if foot {
            continue;
        }
        for (axis, z_to_axis) in Z_TO_AXIS.iter().enumerate() {
            let capsule = enclosing_capsule(&local, centre, axis);
            let [radius, half_length] = capsule;
            let volume =
                std::f64::consts::PI * radius * radius * (2.0 * half_length + 4.0 / 3.0 * radius);
            if best_capsule.as_ref().is_some_and(|c| c.volume <= volume) {
                continue;
            }
            let (kind, size) = if half_length < MIN_HALF_SIZE {
                (PrimitiveKind::Sphere, [radius, 0.0, 0.0])
            } else {
                (PrimitiveKind::Capsule, [radius, half_length, 0.0])
            };
            best_capsule = Some(Primitive {
                kind,
                size,
                pos: mat_vec(&r, centre),
                quat: quat_mul(frame.quat, *z_to_axis),
                volume,
                frame: frame.name,
            });
        }
    }
    let best_box = best_box?;
    match best_capsule {
        Some(c) if c.volume <= CAPSULE_PREFERENCE * best_box.volume => Some(c),
        _ => Some(best_box),
    }
}

/// Rotations taking a capsule's local z onto the x, y or z axis of its frame.
const Z_TO_AXIS: [[f64; 4]; 3] = [
    // +90° about y: z → x.
    [
        std::f64::consts::FRAC_1_SQRT_2,
        0.0,
        std::f64::consts::FRAC_1_SQRT_2,
        0.0,
    ],
    // −90° about x: z → y.
    [
        std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2,
        0.0,
        0.0,
    ],
    [1.0, 0.0, 0.0, 0.0],
];

/// Radius and half-length of the smallest capsule along `axis` through
/// `centre` that holds every point: the radius is the largest distance from
/// the axis; then a point at axial offset t and distance d needs a half-length
/// of at least |t| − √(r² − d²).
fn enclosing_capsule(points: &[[f64; 3]], centre: [f64; 3], axis: usize) -> [f64; 2] {
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let d2 = |p: &[f64; 3]| (p[i] - centre[i]).powi(2) + (p[j] - centre[j]).powi(2);
    let r2 = points.iter().map(d2).fold(0.0, f64::max);
    let radius = r2.sqrt().max(MIN_HALF_SIZE);
    let half_length = points
        .iter()
        .map(|p| (p[axis] - centre[axis]).abs() - (radius * radius - d2(p)).max(0.0).sqrt())
        .fold(0.0, f64::max);
    [radius, half_length]
}

fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

pub use crate::sim::quat_to_mat;

/// Unit quaternion (w, x, y, z) of a rotation matrix (row-major).
pub fn mat_to_quat(m: &[[f64; 3]; 3]) -> [f64; 4] {
    // Shepperd's method: pick the largest of the four squared components.
    let t = m[0][0] + m[1][1] + m[2][2];
    let q = if t > 0.0 {
        let s = (t + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    let q = q.map(|c| c / n);
    if q[0] < 0.0 { q.map(|c| -c) } else { q }
}

/// Hamilton product a·b (rotation b, then a).
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// R v.
pub fn mat_vec(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// Rᵀ v.
pub fn mat_t_vec(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

/// Rᵀ S: the rotation from the frame of S to the frame of R, both given in a common frame.
pub fn mat_t_mat(r: &[[f64; 3]; 3], s: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| r[k][i] * s[k][j]).sum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY: CandidateFrame = CandidateFrame {
        name: "body",
        quat: [1.0, 0.0, 0.0, 0.0],
    };

    fn cube_corners(h: [f64; 3], c: [f64; 3]) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    v.push([c[0] + sx * h[0], c[1] + sy * h[1], c[2] + sz * h[2]]);
                }
            }
        }
        v
    }

    #[test]
    fn a_box_mesh_gives_its_own_box() {
        let v = cube_corners([0.05, 0.03, 0.01], [0.1, -0.2, 0.3]);
        let p = fit(&v, &[IDENTITY], false).unwrap();
        assert_eq!(p.kind, PrimitiveKind::Box);
        for k in 0..3 {
            assert!((p.size[k] - [0.05, 0.03, 0.01][k]).abs() < 1e-12);
            assert!((p.pos[k] - [0.1, -0.2, 0.3][k]).abs() < 1e-12);
        }
    }

    #[test]
    fn a_round_rod_gives_a_capsule_along_its_length() {
        // Points on a cylinder of radius 0.02 and half-length 0.1 along y.
        let mut v = Vec::new();
        for i in 0..64 {
            let a = i as f64 / 64.0 * std::f64::consts::TAU;
            for y in [-0.1, 0.0, 0.1] {
                v.push([0.02 * a.cos(), y, 0.02 * a.sin()]);
            }
        }
        let p = fit(&v, &[IDENTITY], false).unwrap();
        assert_eq!(p.kind, PrimitiveKind::Capsule);
        assert!((p.size[0] - 0.02).abs() < 1e-9, "radius {}", p.size[0]);
        assert!((p.size[1] - 0.1).abs() < 1e-9, "half-length {}", p.size[1]);
        // The capsule's z must lie along y.
        let z = mat_vec(&quat_to_mat(p.quat), [0.0, 0.0, 1.0]);
        assert!((z[1].abs() - 1.0).abs() < 1e-9, "axis {z:?}");
        // Every point is inside.
        for q in &v {
            let local = mat_t_vec(
                &quat_to_mat(p.quat),
                std::array::from_fn(|k| q[k] - p.pos[k]),
            );
            let d = (local[0].powi(2) + local[1].powi(2)).sqrt();
            let t = (local[2].abs() - p.size[1]).max(0.0);
            assert!((d * d + t * t).sqrt() <= p.size[0] + 1e-9);
        }
    }

    #[test]
    fn feet_stay_boxes_and_the_tighter_frame_wins() {
        let mut v = Vec::new();
        for i in 0..64 {
            let a = i as f64 / 64.0 * std::f64::consts::TAU;
            for y in [-0.1, 0.1] {
                v.push([0.02 * a.cos(), y, 0.02 * a.sin()]);
            }
        }
        assert_eq!(fit(&v, &[IDENTITY], true).unwrap().kind, PrimitiveKind::Box);
        // A box tilted by 30° about z: the frame rotated with it gives the exact box.
        let (s, c) = (15f64.to_radians().sin(), 15f64.to_radians().cos());
        let tilted = CandidateFrame {
            name: "principal",
            quat: [c, 0.0, 0.0, s],
        };
        let r = quat_to_mat(tilted.quat);
        let v: Vec<_> = cube_corners([0.08, 0.02, 0.01], [0.0; 3])
            .into_iter()
            .map(|p| mat_vec(&r, p))
            .collect();
        let p = fit(&v, &[IDENTITY, tilted], true).unwrap();
        assert_eq!(p.frame, "principal");
        assert!((p.volume - 8.0 * 0.08 * 0.02 * 0.01).abs() < 1e-12);
    }

    #[test]
    fn quaternions_round_trip() {
        for q in [
            [1.0, 0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5, 0.5],
            [0.7276, 0.6836, 0.0488, -0.0305],
        ] {
            let n = q.iter().map(|c: &f64| c * c).sum::<f64>().sqrt();
            let q = q.map(|c| c / n);
            let back = mat_to_quat(&quat_to_mat(q));
            for k in 0..4 {
                assert!((back[k] - q[k]).abs() < 1e-9, "{q:?} -> {back:?}");
            }
        }
    }
}
