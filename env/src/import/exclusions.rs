//! Contact exclusions for links whose fitted shapes overlap in the zero pose.
//!
//! MuJoCo already ignores contacts between a body and its parent. The
//! enclosing primitives of [`super::fit`] are somewhat larger than the meshes,
//! so a link can also overlap its grandparent or a sibling where they join
//! (a thigh box reaching into the hip-yaw bracket's neighbour, a bicep into
//! the torso). Left alone, such a pair would be in contact all the time:
//! forces fighting the servos, a permanent self-collision penalty, and wasted
//! solver work. The public models exclude such pairs by hand
//! (`<exclude body1="left_hip_yaw" body2="left_hip_pitch"/>`); the import does
//! the same for every pair of robot bodies whose geoms touch in the zero pose
//! (all joints at 0: the standing pose), where the real robot has no
//! self-contact.

use std::collections::BTreeSet;

use mujoco_rs::prelude::*;

/// Pairs of bodies (ids, smaller first) of which some geoms touch in the zero
/// pose, the world body excluded.
pub fn touching_in_zero_pose(model: &MjModel) -> Vec<(usize, usize)> {
    let mut data = MjData::new(model);
    data.forward();
    let mut pairs = BTreeSet::new();
    for i in 0..data.ffi().ncon as usize {
        // SAFETY: i < ncon, the number of contacts MuJoCo filled in.
        let c = unsafe { &*data.ffi().contact.add(i) };
        let b1 = model.geom_bodyid()[c.geom[0] as usize] as usize;
        let b2 = model.geom_bodyid()[c.geom[1] as usize] as usize;
        if b1 != 0 && b2 != 0 && b1 != b2 {
            pairs.insert((b1.min(b2), b1.max(b2)));
        }
    }
    pairs.into_iter().collect()
}
