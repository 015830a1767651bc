//! The seven bundled robots (`assets/robots/<name>/`), the import that makes
//! them, and a user's own robot with non-conventional names.
//!
//! Comparisons with the public reference models run where
//! `../shared/robots/uhg` is present and skip with a message where it is not.
//!
//! Run: `cargo test --release -p robocraft-env --test bundled_robots -- --nocapture`
//! (the control-step figures are printed by `control_step_is_no_slower_than_the_reference_model`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use robocraft_env::fall_recovery::generate_fall;
use robocraft_env::fall_recovery::{
    FallConfig, FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions,
};
use robocraft_env::import::{self, ImportOptions};
use robocraft_env::morphology::DesignSpace;
use robocraft_env::mujoco_rs::prelude::*;
use robocraft_env::profile::SAGITTAL_JOINTS;
use robocraft_env::standing;
use robocraft_env::{CompiledRobot, Env, EnvError, RobotProfile, robots, sim};

/// The bundled robot `name`, compiled once per test binary.
fn bundled(name: &str) -> Arc<CompiledRobot> {
    static CACHE: OnceLock<Mutex<HashMap<String, Arc<CompiledRobot>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(r) = cache.lock().unwrap().get(name) {
        return r.clone();
    }
    let robot = robots::compile(name).unwrap_or_else(|e| panic!("bundled robot {name}: {e}"));
    cache.lock().unwrap().insert(name.into(), robot.clone());
    robot
}

/// The public reference model `name` with its floor, or `None` (with a
/// message) where the reference folder is absent. Bez2's torso mesh is
/// missing from that folder: its torso geom is dropped, which leaves every
/// figure the tests compare (bodies, inertials, joints, servos) as published.
fn reference(name: &str) -> Option<MjModel> {
    let Some(dir) = robots::reference_dir() else {
        eprintln!(
            "skipping the comparison with the reference model {name}: ../shared/robots/uhg is absent"
        );
        return None;
    };
    let path = dir.join(format!("scene_{name}.xml"));
    let mut spec = sim::load_spec(&path).unwrap();
    if name == "bez2" {
        let mut dropped = 0;
        for g in spec.geom_iter_mut() {
            if g.meshname() == "base_link" {
                g.set_meshname("");
                g.set_type(MjtGeomBase::mjGEOM_SPHERE);
                *g.size_mut() = [1e-3, 0.0, 0.0];
                dropped += 1;
            }
        }
        assert_eq!(dropped, 1, "the Bez2 torso geom");
        // SAFETY: deleted once; no other handle into the spec is held.
        unsafe { spec.mesh_mut("base_link").unwrap().delete() }.unwrap();
    }
    Some(sim::compile_spec(&mut spec, &path.display().to_string()).unwrap())
}

fn published_head_height(name: &str) -> f64 {
    robots::REFERENCE_HEAD_HEIGHTS
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap()
        .1
}

fn names(model: &MjModel, kind: MjtObjBase, count: usize) -> Vec<String> {
    (0..count)
        .map(|i| model.id_to_name(kind, i).unwrap_or("").to_string())
        .collect()
}

fn id(model: &MjModel, kind: MjtObjBase, name: &str) -> usize {
    model
        .name_to_id(kind, name)
        .unwrap_or_else(|| panic!("{name} missing"))
}

#[test]
fn every_bundled_robot_compiles_mesh_free_with_its_profile() {
    for name in robots::PAPER_ROBOTS {
        let robot = bundled(name);
        assert_eq!(robot.profile.name, name);
        assert_eq!(robot.profile.mjcf, PathBuf::from(format!("{name}.xml")));
        assert!((robot.profile.standing_head_height - published_head_height(name)).abs() < 1e-12);
        assert!(!robot.profile.source.is_empty() && !robot.profile.notes.is_empty());
        assert_eq!(robot.model.ffi().nmesh, 0, "{name} still has meshes");
        let xml = std::fs::read_to_string(robot.profile.mjcf_path()).unwrap();
        for mesh in ["<mesh", "type=\"mesh\"", "mesh=\"", "meshdir"] {
            assert!(!xml.contains(mesh), "{name}.xml still has {mesh}");
        }
        assert!(!robot.ids.floor_geoms.is_empty(), "the env adds a floor");
        println!(
            "{name}: {:.3} kg, {} geoms, {} bodies",
            robot.mass(),
            robot.model.ffi().ngeom,
            robot.model.ffi().nbody
        );
    }
    let bez2 = bundled("bez2");
    assert!(
        bez2.profile
            .notes
            .iter()
            .any(|n| n.contains("attachment points")),
        "{:?}",
        bez2.profile.notes
    );
    let nugus = bundled("nugus");
    assert!(
        nugus
            .profile
            .notes
            .iter()
            .any(|n| n.contains("inertia=\"shell\"")),
        "{:?}",
        nugus.profile.notes
    );
}

#[test]
fn bundled_assets_are_what_the_import_writes_now() {
    let Some(dir) = robots::reference_dir() else {
        eprintln!(
            "skipping: ../shared/robots/uhg is absent, the bundled files cannot be regenerated here"
        );
        return;
    };
    for name in robots::PAPER_ROBOTS {
        let imported = import::import_reference(&dir, name).unwrap();
        let folder = robots::assets_dir().join("robots").join(name);
        let on_disk = std::fs::read_to_string(folder.join(format!("{name}.xml"))).unwrap();
        assert!(
            imported.xml == on_disk,
            "assets/robots/{name}/{name}.xml is stale: run `robocraft import --bundled`"
        );
        let mut profile = RobotProfile::load(folder.join("profile.toml")).unwrap();
        profile.base_dir = PathBuf::new();
        profile.file = None;
        assert_eq!(
            imported.profile, profile,
            "assets/robots/{name}/profile.toml is stale"
        );
    }
}

/// A per-element field of a MuJoCo model (`MjModel::dof_damping`, …),
/// so that fields of one type can be compared in one loop.
type Field<T> = fn(&MjModel) -> &[T];

#[test]
fn mass_body_offsets_joint_ranges_and_servo_gains_match_the_reference() {
    for name in robots::PAPER_ROBOTS {
        let Some(refm) = reference(name) else { return };
        let ours = bundled(name);
        let m = &ours.model;

        let (ref_mass, our_mass): (f64, f64) = (refm.body_mass().iter().sum(), ours.mass());
        let rel = (our_mass - ref_mass).abs() / ref_mass;
        assert!(
            rel <= 0.005,
            "{name}: mass {our_mass} vs reference {ref_mass} ({:.3} %)",
            100.0 * rel
        );

        // Every body, at the same place in the zero pose.
        let bodies = names(&refm, MjtObjBase::mjOBJ_BODY, refm.ffi().nbody as usize);
        assert_eq!(
            bodies,
            names(m, MjtObjBase::mjOBJ_BODY, m.ffi().nbody as usize),
            "{name}: bodies"
        );
        let (mut dr, mut dm) = (MjData::new(&refm), MjData::new(m));
        // Kinematics only: at qpos0 the legs reach through the reference scene's floor.
        dr.forward_kinematics();
        dm.forward_kinematics();
        let mut worst: f64 = 0.0;
        for (b, body) in bodies.iter().enumerate().skip(1) {
            let d: f64 = (0..3)
                .map(|k| (dr.xpos()[b][k] - dm.xpos()[b][k]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d <= 1e-3, "{name}: body {body} is {:.3} mm off", 1e3 * d);
            worst = worst.max(d);
            let dmass = (refm.body_mass()[b] - m.body_mass()[b]).abs();
            assert!(
                dmass <= 1e-6 * refm.body_mass()[b].max(1e-3),
                "{name}: body {body} mass"
            );
        }

        // Joints: axes, ranges, damping, armature, frictionloss, exactly.
        let joints = names(&refm, MjtObjBase::mjOBJ_JOINT, refm.ffi().njnt as usize);
        for (j, joint) in joints.iter().enumerate() {
            let k = id(m, MjtObjBase::mjOBJ_JOINT, joint);
            assert_eq!(refm.jnt_type()[j], m.jnt_type()[k], "{name}: {joint} type");
            assert_eq!(
                refm.jnt_range()[j],
                m.jnt_range()[k],
                "{name}: {joint} range"
            );
            assert_eq!(
                refm.jnt_limited()[j],
                m.jnt_limited()[k],
                "{name}: {joint} limited"
            );
            assert_eq!(refm.jnt_axis()[j], m.jnt_axis()[k], "{name}: {joint} axis");
            let (dr, dk) = (refm.jnt_dofadr()[j] as usize, m.jnt_dofadr()[k] as usize);
            let dof_fields: [(&str, Field<_>); 3] = [
                ("damping", MjModel::dof_damping),
                ("armature", MjModel::dof_armature),
                ("frictionloss", MjModel::dof_frictionloss),
            ];
            for (what, field) in dof_fields {
                assert_eq!(field(&refm)[dr], field(m)[dk], "{name}: {joint} {what}");
            }
        }

        // Servos: gains, biases, ranges, the joint they drive, exactly.
        let actuators = names(&refm, MjtObjBase::mjOBJ_ACTUATOR, refm.ffi().nu as usize);
        assert_eq!(
            actuators.len(),
            m.ffi().nu as usize,
            "{name}: actuator count"
        );
        for (a, act) in actuators.iter().enumerate() {
            let k = id(m, MjtObjBase::mjOBJ_ACTUATOR, act);
            // Each field checked on its own, so that a failure names it.
            let parameters: [(&str, Field<_>); 2] = [
                ("gain", MjModel::actuator_gainprm),
                ("bias", MjModel::actuator_biasprm),
            ];
            for (what, field) in parameters {
                assert_eq!(field(&refm)[a], field(m)[k], "{name}: {act} {what}");
            }
            let ranges: [(&str, Field<_>); 2] = [
                ("ctrlrange", MjModel::actuator_ctrlrange),
                ("forcerange", MjModel::actuator_forcerange),
            ];
            for (what, field) in ranges {
                assert_eq!(field(&refm)[a], field(m)[k], "{name}: {act} {what}");
            }
            let limited: [(&str, Field<_>); 2] = [
                ("ctrllimited", MjModel::actuator_ctrllimited),
                ("forcelimited", MjModel::actuator_forcelimited),
            ];
            for (what, field) in limited {
                assert_eq!(field(&refm)[a], field(m)[k], "{name}: {act} {what}");
            }
            let target = |model: &MjModel, i: usize| {
                model
                    .id_to_name(
                        MjtObjBase::mjOBJ_JOINT,
                        model.actuator_trnid()[i][0] as usize,
                    )
                    .map(str::to_string)
            };
            assert_eq!(target(&refm, a), target(m, k), "{name}: {act} joint");
        }
        // Sites and sensors the env reads.
        for s in names(&refm, MjtObjBase::mjOBJ_SITE, refm.ffi().nsite as usize) {
            let (i, k) = (
                id(&refm, MjtObjBase::mjOBJ_SITE, &s),
                id(m, MjtObjBase::mjOBJ_SITE, &s),
            );
            let d: f64 = (0..3)
                .map(|c| (dr.site_xpos()[i][c] - dm.site_xpos()[k][c]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d <= 1e-3, "{name}: site {s} is {:.3} mm off", 1e3 * d);
        }
        assert_eq!(refm.ffi().nsensor, m.ffi().nsensor, "{name}: sensors");
        println!(
            "{name}: mass {our_mass:.4} kg (reference {ref_mass:.4}), worst body offset {:.2e} m",
            worst
        );
    }
}

#[test]
fn standing_head_height_is_the_published_figure_and_the_servos_hold_it_for_2_s() {
    for name in robots::PAPER_ROBOTS {
        let robot = bundled(name);
        let published = published_head_height(name);
        let data = standing::standing_data(&robot);
        let h = standing::head_height(&robot, &data);
        assert!(
            (h - published).abs() <= 0.03 * published,
            "{name}: standing head height {h:.4} vs published {published}"
        );
        let hold = standing::hold(&robot, 2.0);
        assert!(hold.finite, "{name}: NaN while standing");
        for seen in hold.range {
            assert!(
                (seen - published).abs() <= 0.05 * published,
                "{name}: head height left 5 % of {published} while standing: {:?}",
                hold
            );
        }
        println!(
            "{name}: standing head height {h:.4} (published {published}), over 2 s {:.4}..{:.4}",
            hold.range[0], hold.range[1]
        );
    }
}

#[test]
fn twenty_seeded_random_falls_settle_with_no_nan() {
    let config = FallConfig::default();
    for name in robots::PAPER_ROBOTS {
        let robot = bundled(name);
        let zero = MjData::new(&robot.model);
        let mut worst_speed: f64 = 0.0;
        for index in 0..20 {
            let fall = generate_fall(&robot, &config, 7, index).unwrap();
            assert!(
                fall.qpos.iter().chain(&fall.qvel).all(|v| v.is_finite()),
                "{name}: fall {index} has NaN"
            );
            // generate_fall falls back to the default pose when every attempt blows up.
            assert_ne!(
                fall.qpos.as_slice(),
                zero.qpos(),
                "{name}: fall {index} never settled"
            );
            let f = robot.ids.free_dof;
            let speed = fall.qvel[f..f + 3]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt();
            worst_speed = worst_speed.max(speed);
            assert!(
                speed < 0.5,
                "{name}: fall {index} still moves at {speed:.3} m/s after settling"
            );
            // Lying on the floor, not sunk into it nor left in the air.
            let z = fall.qpos[robot.ids.free_qpos + 2];
            assert!(
                z > 0.0 && z < robot.profile.standing_head_height,
                "{name}: fall {index} trunk at z = {z}"
            );
        }
        println!("{name}: 20 falls settled, fastest trunk {worst_speed:.4} m/s");
    }
}

/// Mean wall time of one control step of the fall-recovery env, zero action,
/// for the bundled robot and the reference mesh model, measured in one run:
/// the two envs step alternately, so both see the same machine load, over the
/// same sixteen seeded falls (each model settles them in its own way).
///
/// What it asserts: over the six robots that have a loadable reference, the
/// bundled models together take no longer than the reference models (5 %
/// allowed for timing noise), and no single robot is more than 50 % slower
/// (a regression guard). OP3-Rot runs at about parity to 1.3x on these falls:
/// in one of them (index 6) its legs settle fully folded, where its box
/// contacts (up to 8 points per pair, at the model's stiff solref 0.004)
/// chatter, while the meshes touch at single points.
#[test]
fn control_step_is_no_slower_than_the_reference_model() {
    // Short episodes over many falls: the cost of a step depends on the pose.
    let config = FallRecoveryConfig {
        episode_seconds: 3.0,
        ..Default::default()
    };
    let mut total = [0.0; 2];
    let mut much_slower = Vec::new();
    for name in robots::PAPER_ROBOTS {
        let Some(_) = reference(name) else { return };
        let ours = bundled(name);
        let mut envs = vec![(
            FallRecoveryEnv::new(vec![ours], config.clone()).unwrap(),
            Duration::ZERO,
            0usize,
        )];
        if name != "bez2" {
            let env =
                FallRecoveryEnv::from_names(&[format!("uhg:{name}")], config.clone()).unwrap();
            envs.push((env, Duration::ZERO, 0));
        }
        for index in 0..16u64 {
            let options = FallResetOptions {
                robot: None,
                fall: Some(FallId { seed: 11, index }),
                ..Default::default()
            };
            let mut live = vec![true; envs.len()];
            for (env, _, _) in envs.iter_mut() {
                env.reset(Some(index), Some(&options)).unwrap();
            }
            while live.iter().any(|&l| l) {
                for (i, (env, time, steps)) in envs.iter_mut().enumerate() {
                    if !live[i] {
                        continue;
                    }
                    let t = Instant::now();
                    let s = env.step(&[0.0; 5]).unwrap();
                    *time += t.elapsed();
                    *steps += 1;
                    live[i] = !(s.terminated || s.truncated);
                }
            }
        }
        let per_step: Vec<f64> = envs
            .iter()
            .map(|(_, t, n)| t.as_secs_f64() * 1e6 / *n as f64)
            .collect();
        match per_step.as_slice() {
            [ours, reference] => {
                println!(
                    "{name}: {ours:.0} µs per control step bundled, {reference:.0} µs reference mesh model ({:.2}x)",
                    ours / reference
                );
                total[0] += ours;
                total[1] += reference;
                if *ours > 1.5 * reference {
                    much_slower.push(format!("{name}: {ours:.0} vs {reference:.0} µs"));
                }
            }
            [ours] => println!(
                "{name}: {ours:.0} µs per control step bundled (the public scene does not load: \
                 torso mesh missing, no reference figure)"
            ),
            _ => unreachable!(),
        }
    }
    println!(
        "all six: {:.0} µs bundled vs {:.0} µs reference ({:.2}x)",
        total[0],
        total[1],
        total[0] / total[1]
    );
    assert!(
        much_slower.is_empty(),
        "much slower than the reference model: {much_slower:?}"
    );
    assert!(
        total[0] <= 1.05 * total[1],
        "the bundled robots together are slower than the reference models: {total:?}"
    );
}

// ---------------------------------------------------------------- bad input

fn profile_for(name: &str, edit: impl FnOnce(&mut String)) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let bundled = robots::assets_dir().join("robots").join(name);
    let mut text = std::fs::read_to_string(bundled.join("profile.toml")).unwrap();
    let mjcf = bundled.join(format!("{name}.xml")).canonicalize().unwrap();
    text = text.replace(
        &format!("mjcf = \"{name}.xml\""),
        &format!("mjcf = {:?}", mjcf.display().to_string()),
    );
    edit(&mut text);
    let path = dir.path().join("profile.toml");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

fn compile_error(profile: &Path) -> String {
    let p = RobotProfile::load(profile).unwrap();
    CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string()
}

#[test]
fn a_profile_naming_a_missing_site_or_actuator_is_a_clear_error() {
    let (_d, path) = profile_for("bez1", |t| {
        *t = t.replace("camera = \"camera\"", "camera = \"head_camera\"")
    });
    let e = compile_error(&path);
    assert!(
        e.contains("site 'head_camera'") && e.contains("sites.camera") && e.contains("bez1.xml"),
        "{e}"
    );

    let (_d, path) = profile_for("bez1", |t| {
        *t = t.replace("\"left_knee\"", "\"left_knee_servo\"")
    });
    let e = compile_error(&path);
    assert!(
        e.contains("actuator 'left_knee_servo'") && e.contains("actuators.left[3]"),
        "{e}"
    );

    let (_d, path) = profile_for("bez1", |t| {
        *t = t.replace("gyro = \"gyro\"", "gyro = \"imu_gyro\"")
    });
    let e = compile_error(&path);
    assert!(
        e.contains("sensor 'imu_gyro'") && e.contains("sensors.gyro"),
        "{e}"
    );
}

const TINY: &str = r#"<mujoco model="tiny">
  <asset>MESHES</asset>
  <worldbody>
    <body name="torso_2023" pos="0 0 0.3">
      FREE
      <geom GEOM/>
      <site name="trunk"/><site name="torso"/><site name="camera" pos="0 0 0.1"/>
      <body name="leg" pos="0 0 -0.1">
        <joint name="hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.02"/>
        <site name="left_foot" pos="0 0 -0.12"/><site name="right_foot" pos="0 0 -0.12"/>
      </body>
    </body>
  </worldbody>
  <actuator>ACTUATORS</actuator>
  <sensor><gyro name="gyro" site="torso"/></sensor>
</mujoco>"#;

fn tiny(dir: &Path, meshes: &str, free: &str, geom: &str) -> PathBuf {
    let path = dir.join("tiny.xml");
    // Every conventional sagittal servo, all on the one joint.
    let actuators: String = ["left", "right"]
        .iter()
        .flat_map(|side| SAGITTAL_JOINTS.map(|j| format!("{side}_{j}")))
        .map(|n| format!(r#"<position name="{n}" joint="hip" kp="5" ctrlrange="-1 1"/>"#))
        .collect();
    let xml = TINY
        .replace("MESHES", meshes)
        .replace("FREE", free)
        .replace("GEOM", geom)
        .replace("ACTUATORS", &actuators);
    std::fs::write(&path, xml).unwrap();
    path
}

/// The error of compiling the MJCF file at `path` with a conventional
/// profile (no shoulder roll: the tiny model has none), as text.
fn conventional_compile_error(path: &Path) -> String {
    let mut p = RobotProfile::conventional("tiny", path, 0.3);
    p.actuators.shoulder_roll.clear();
    p.actuators.shoulder_roll_targets.clear();
    CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string()
}

fn options(name: &str) -> ImportOptions {
    ImportOptions {
        name: name.into(),
        ..Default::default()
    }
}

#[test]
fn a_missing_mesh_file_is_a_clear_error_unless_the_fallback_is_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let path = tiny(
        dir.path(),
        r#"<mesh name="chest" file="chest.stl"/>"#,
        "<freejoint name=\"root\"/>",
        r#"type="mesh" mesh="chest""#,
    );
    let e = import::import_mjcf(&path, &options("tiny"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("mesh 'chest'")
            && e.contains("chest.stl")
            && e.contains("--missing-mesh-from-inertia"),
        "{e}"
    );
    // The env itself surfaces MuJoCo's message, naming the file.
    let e = conventional_compile_error(&path);
    assert!(e.contains("chest.stl"), "{e}");
    // Asked for, the fallback needs the body's inertial: here the mass came from the mesh.
    let fallback = ImportOptions {
        missing_mesh_from_inertia: true,
        ..options("tiny")
    };
    let e = import::import_mjcf(&path, &fallback)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("torso_2023") && e.contains("no <inertial>"),
        "{e}"
    );
}

#[test]
fn a_model_with_no_free_joint_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = tiny(dir.path(), "", "", r#"type="box" size="0.05 0.05 0.05""#);
    let e = import::import_mjcf(&path, &options("tiny"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no free joint") && e.contains("tiny.xml"), "{e}");
    let e = conventional_compile_error(&path);
    assert!(
        e.contains("no free joint") && e.contains("free_joint") && e.contains("tiny.xml"),
        "{e}"
    );
}

#[test]
fn a_bad_robot_name_is_rejected_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = tiny(
        dir.path(),
        "",
        "<freejoint name=\"root\"/>",
        r#"type="box" size="0.05 0.05 0.05""#,
    );
    let e = import::import_mjcf(&path, &options("../escape")).unwrap_err();
    assert!(matches!(e, EnvError::InvalidSetting { .. }), "{e}");
}

// ------------------------------------------------------- a user's own robot

fn my_robot_profile() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/robots/my_robot/profile.toml")
}

#[test]
fn a_users_robot_with_other_names_runs_in_the_fall_recovery_env() {
    let path = my_robot_profile();
    let config = FallRecoveryConfig {
        episode_seconds: 2.0,
        ..Default::default()
    };
    let mut env = FallRecoveryEnv::from_names(&[path.display().to_string()], config).unwrap();
    let robot = env.pool()[0].clone();
    assert_eq!(robot.profile.sites.camera, "head_cam");
    assert_eq!(robot.profile.free_joint, "floating_base");
    let (obs, _) = env.reset(Some(3), None).unwrap();
    assert_eq!(obs.len(), 27);
    let mut steps = 0;
    loop {
        let s = env.step(&[0.5, -0.5, 0.5, 1.0, -0.5]).unwrap();
        assert!(s.obs.iter().all(|v| v.is_finite()) && s.reward.is_finite());
        assert!(!s.info.unstable);
        steps += 1;
        if s.terminated || s.truncated {
            break;
        }
    }
    assert!(steps > 0);
    // Its standing figure is right and its servos hold it.
    let data = standing::standing_data(&robot);
    let h = standing::head_height(&robot, &data);
    assert!(
        (h - robot.profile.standing_head_height).abs() < 1e-3,
        "head height {h}"
    );
    let hold = standing::hold(&robot, 2.0);
    assert!(hold.finite && (hold.last - h).abs() < 0.05 * h, "{hold:?}");
    // Its listed groups make its design space: 6 link groups × 4 + 7 joint groups × 2.
    let space = DesignSpace::for_robot(&robot).unwrap();
    assert_eq!(space.link_groups().len(), 6);
    assert_eq!(space.joint_groups().len(), 7);
    assert_eq!(space.dim(), 6 * 4 + 7 * 2);
    let thigh = space.index_of("thigh.scale_z").unwrap();
    let p = &space.parameters()[thigh];
    assert_eq!([p.low, p.high], [0.9, 1.3]);
    let taller = space.point_from(&[("thigh.scale_z", 1.2)]).unwrap();
    let grown = space.compile(&taller).unwrap();
    let h_grown = standing::head_height(&grown, &standing::standing_data(&grown));
    assert!(
        h_grown > h + 0.01,
        "longer thighs, higher head: {h_grown} vs {h}"
    );
}

#[test]
fn importing_a_users_robot_keeps_its_names_through_the_profile() {
    let names = RobotProfile::load(my_robot_profile()).unwrap();
    let imported = import::import_mjcf(
        &names.mjcf_path(),
        &ImportOptions {
            names: Some(names.clone()),
            ..options("my_robot_copy")
        },
    )
    .unwrap();
    assert_eq!(imported.profile.sites, names.sites);
    assert_eq!(imported.profile.actuators, names.actuators);
    assert_eq!(imported.profile.free_joint, "floating_base");
    // No mesh, no fit; the head height is measured in the zero pose.
    assert!(imported.fits.is_empty());
    assert!((imported.profile.standing_head_height - names.standing_head_height).abs() < 1e-3);
    // Without the profile, the conventional names are missing: a clear error.
    let e = import::import_mjcf(&names.mjcf_path(), &options("my_robot_copy"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("site 'camera'") || e.contains("site 'trunk'"),
        "{e}"
    );
}
