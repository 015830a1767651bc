//! The standing pose, and whether a robot's servos hold it.
//!
//! Every imported robot is checked against its published standing head
//! height, in the pose the reference env stands in: all joints at 0 (on the
//! seven public models this pose gives the published figures within 2 %),
//! the servos targeting those zeros (clipped to each control range), the
//! floating base upright and lowered until its lowest collision geom touches
//! the floor.

use mujoco_rs::prelude::*;

use crate::robot::CompiledRobot;

/// MuJoCo data of `robot` in the standing pose, forward-computed.
pub fn standing_data(robot: &CompiledRobot) -> MjData<&MjModel> {
    upright_data(robot, &standing_targets(robot))
}

/// MuJoCo data of `robot` upright with its joints at `targets` (one per
/// actuator) and the servos targeting them, lowered onto the floor and
/// forward-computed.
pub fn upright_data<'m>(robot: &'m CompiledRobot, targets: &[f64]) -> MjData<&'m MjModel> {
    pitched_data(robot, targets, 0.0)
}

/// As [`upright_data`], with the floating base pitched by `pitch` (rad,
/// about the world y axis, the sign convention of a fall's trunk pitch)
/// before it is lowered, or lifted, until its lowest collision geom touches
/// the floor.
pub fn pitched_data<'m>(
    robot: &'m CompiledRobot,
    targets: &[f64],
    pitch: f64,
) -> MjData<&'m MjModel> {
    let model = &robot.model;
    let mut data = MjData::new(model);
    {
        let qpos = data.qpos_mut();
        for (a, q) in robot.ids.actuator_qpos.iter().enumerate() {
            if let Some(q) = q {
                qpos[*q] = targets[a];
            }
        }
        let f = robot.ids.free_qpos;
        qpos[f + 3..f + 7].copy_from_slice(&pitch_quaternion(pitch));
    }
    data.ctrl_mut().copy_from_slice(targets);
    // Kinematics only: in the zero pose the legs may reach through the floor.
    data.forward_kinematics();
    let lowest = lowest_point(robot, &data);
    data.qpos_mut()[robot.ids.free_qpos + 2] -= lowest;
    data.forward();
    data
}

/// The floating base's orientation (w, x, y, z) pitched by `pitch` rad
/// about the world y axis: positive tips the head toward +x, where the
/// robots face, so face down. Falls and leant standing starts share it.
pub fn pitch_quaternion(pitch: f64) -> [f64; 4] {
    let half = pitch / 2.0;
    [half.cos(), 0.0, half.sin(), 0.0]
}

/// Servo targets of the standing pose: 0, clipped to each control range.
pub fn standing_targets(robot: &CompiledRobot) -> Vec<f64> {
    let model = &robot.model;
    (0..model.ffi().nu as usize)
        .map(|a| {
            let [lo, hi] = model.actuator_ctrlrange()[a];
            if model.actuator_ctrllimited()[a] {
                0.0f64.clamp(lo, hi)
            } else {
                0.0
            }
        })
        .collect()
}

/// Head height: the camera site above the mean of the foot sites.
pub fn head_height(robot: &CompiledRobot, data: &MjData<&MjModel>) -> f64 {
    let s = data.site_xpos();
    let [l, r] = robot.ids.foot_sites;
    s[robot.ids.camera_site][2] - 0.5 * (s[l][2] + s[r][2])
}

/// What happened while the servos held the standing pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Hold {
    /// Head height at the start (m).
    pub initial: f64,
    /// Lowest and highest head height seen, sampled every 10 ms (m).
    pub range: [f64; 2],
    /// Head height at the end (m).
    pub last: f64,
    /// Whether every state stayed finite.
    pub finite: bool,
}

/// Simulates `seconds` from the standing pose with the servos holding it.
pub fn hold(robot: &CompiledRobot, seconds: f64) -> Hold {
    let mut data = standing_data(robot);
    let initial = head_height(robot, &data);
    let dt = robot.model.opt().timestep;
    let steps = (seconds / dt).round() as usize;
    let every = ((0.01 / dt).round() as usize).max(1);
    let mut range = [initial, initial];
    let mut finite = true;
    for k in 1..=steps {
        data.step();
        if k % every == 0 || k == steps {
            let h = head_height(robot, &data);
            finite &= h.is_finite() && data.qvel().iter().all(|v| v.is_finite());
            range = [range[0].min(h), range[1].max(h)];
        }
    }
    Hold {
        initial,
        range,
        last: head_height(robot, &data),
        finite,
    }
}

/// Height of the lowest point of the robot's collision geoms (m).
fn lowest_point(robot: &CompiledRobot, data: &MjData<&MjModel>) -> f64 {
    let model = &robot.model;
    let mut lowest = f64::INFINITY;
    for g in 0..model.ffi().ngeom as usize {
        let collides = model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0;
        if model.geom_bodyid()[g] == 0 || !collides {
            continue;
        }
        let z = data.geom_xpos()[g][2];
        let m = data.geom_xmat()[g];
        // Third row of the rotation: how much each local axis points down.
        let down = [m[6].abs(), m[7].abs(), m[8].abs()];
        let s = model.geom_size()[g];
        let reach = match model.geom_type()[g] {
            MjtGeomBase::mjGEOM_BOX => down[0] * s[0] + down[1] * s[1] + down[2] * s[2],
            MjtGeomBase::mjGEOM_SPHERE => s[0],
            MjtGeomBase::mjGEOM_CAPSULE => s[0] + down[2] * s[1],
            MjtGeomBase::mjGEOM_CYLINDER => {
                down[2] * s[1] + s[0] * (1.0 - down[2] * down[2]).max(0.0).sqrt()
            }
            MjtGeomBase::mjGEOM_ELLIPSOID => {
                (0..3).map(|k| (down[k] * s[k]).powi(2)).sum::<f64>().sqrt()
            }
            _ => {
                // Meshes and others: their bounding box, placed by geom_aabb.
                let aabb = model.geom_aabb()[g];
                let centre = m[6] * aabb[0] + m[7] * aabb[1] + m[8] * aabb[2];
                lowest = lowest
                    .min(z + centre - (down[0] * aabb[3] + down[1] * aabb[4] + down[2] * aabb[5]));
                continue;
            }
        };
        lowest = lowest.min(z - reach);
    }
    if lowest.is_finite() { lowest } else { 0.0 }
}
