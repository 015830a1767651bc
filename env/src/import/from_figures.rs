//! A collision shape for a body whose mesh file is missing, built from the
//! figures the model still gives: the body's inertial and the attachment
//! points of its child bodies.
//!
//! This is how Bez2's torso is made: the public copy lacks
//! `meshes/bez2/base_link.stl`, but the model keeps the torso's mass, centre
//! of mass and principal inertia, and the positions at which the neck, the
//! two shoulders and the two hips attach.
//!
//! The shape is a box square to the body's axes. Along each axis it spans
//! - the **attachment points** (the child bodies' origins, where the neck,
//!   shoulders and hips join) when they spread over at least the half-size of
//!   the body's equivalent-inertia box on that axis: the links then sit on the
//!   box's faces, as they sit on the real part;
//! - otherwise the **equivalent-inertia box**, centred on the centre of mass:
//!   the solid box of the body's mass with its principal inertia, whose
//!   half-sizes are a_k = √(3 (I_j + I_l − I_k) / (2 m)), projected on the
//!   body's axes. (On Bez2 the attachments all lie near x = 0, so the torso's
//!   depth comes from its inertia.)
//!
//! The body's mass and inertia are the model's, untouched: only the collision
//! shape is rebuilt.

use mujoco_rs::prelude::*;

use super::fit::{MIN_HALF_SIZE, Primitive, PrimitiveKind, quat_to_mat};

/// The rebuilt shape and a sentence saying how each side was found.
#[derive(Clone, Debug)]
pub struct FigureShape {
    /// The box, in the body frame.
    pub primitive: Primitive,
    /// How it was built (goes into the profile's notes).
    pub description: String,
}

/// Half-sizes of the solid box with mass `mass` and principal inertia `inertia`.
pub fn equivalent_inertia_box(mass: f64, inertia: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| {
        let (j, l) = ((k + 1) % 3, (k + 2) % 3);
        (3.0 * (inertia[j] + inertia[l] - inertia[k]) / (2.0 * mass))
            .max(0.0)
            .sqrt()
    })
}

/// The box of body `body` of a compiled model, per the module docs.
pub fn shape_from_figures(model: &MjModel, body: usize) -> FigureShape {
    let mass = model.body_mass()[body];
    let ipos = model.body_ipos()[body];
    let half_principal = if mass > 0.0 {
        equivalent_inertia_box(mass, model.body_inertia()[body])
    } else {
        [MIN_HALF_SIZE; 3]
    };
    // Extent of the inertia box along the body's axes.
    let r = quat_to_mat(model.body_iquat()[body]);
    let inertia_half: [f64; 3] =
        std::array::from_fn(|i| (0..3).map(|k| r[i][k].abs() * half_principal[k]).sum());

    let children: Vec<[f64; 3]> = (0..model.ffi().nbody as usize)
        .filter(|&b| b != body && model.body_parentid()[b] as usize == body)
        .map(|b| model.body_pos()[b])
        .collect();

    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    let mut how = Vec::new();
    for i in 0..3 {
        let axis = ["x", "y", "z"][i];
        let (amin, amax) = children
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p[i]), b.max(p[i]))
            });
        if !children.is_empty() && amax - amin >= inertia_half[i] {
            (lo[i], hi[i]) = (amin, amax);
            how.push(format!(
                "{axis} in [{amin:.4}, {amax:.4}] from the attachment points"
            ));
        } else {
            (lo[i], hi[i]) = (ipos[i] - inertia_half[i], ipos[i] + inertia_half[i]);
            how.push(format!(
                "{axis} in [{:.4}, {:.4}] from the equivalent-inertia box",
                lo[i], hi[i]
            ));
        }
    }
    let size: [f64; 3] = std::array::from_fn(|i| (0.5 * (hi[i] - lo[i])).max(MIN_HALF_SIZE));
    let pos: [f64; 3] = std::array::from_fn(|i| 0.5 * (hi[i] + lo[i]));
    let name = model
        .id_to_name(MjtObjBase::mjOBJ_BODY, body)
        .unwrap_or("?");
    let description = format!(
        "body '{name}': its mesh file is missing, so its collision box (half-sizes {:.4} {:.4} {:.4} m at {:.4} {:.4} {:.4}) \
         was built from its inertial (mass {mass:.4} kg, equivalent-inertia box half-sizes {:.4} {:.4} {:.4} m) and the \
         attachment points of its {} child bodies: {}; its mass and inertia are the model's",
        size[0],
        size[1],
        size[2],
        pos[0],
        pos[1],
        pos[2],
        half_principal[0],
        half_principal[1],
        half_principal[2],
        children.len(),
        how.join(", ")
    );
    FigureShape {
        primitive: Primitive {
            kind: PrimitiveKind::Box,
            size,
            pos,
            quat: [1.0, 0.0, 0.0, 0.0],
            volume: 8.0 * size[0] * size[1] * size[2],
            frame: "body",
        },
        description,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equivalent_box_of_a_box_is_that_box() {
        // A 2 kg box of half-sizes (0.1, 0.2, 0.3): I_x = m/3 (b² + c²), ...
        let (m, h) = (2.0, [0.1f64, 0.2, 0.3]);
        let i = [
            m / 3.0 * (h[1] * h[1] + h[2] * h[2]),
            m / 3.0 * (h[0] * h[0] + h[2] * h[2]),
            m / 3.0 * (h[0] * h[0] + h[1] * h[1]),
        ];
        let got = equivalent_inertia_box(m, i);
        for k in 0..3 {
            assert!((got[k] - h[k]).abs() < 1e-12, "{got:?}");
        }
    }
}
