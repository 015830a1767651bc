//! Tests of the design space (issue 5): the centre point is the original
//! model, size and mass scalings do what they say on real robots, left and
//! right stay mirror images, hashes are stable across processes, every point
//! of the box compiles to a physically valid model, bad input is a clear
//! error, and the cache, store and morphology reset work.
//!
//! The tests run on every robot that resolves here: the bundled ones
//! (`assets/robots/<name>/profile.toml`) and the reference models
//! (`uhg:<name>`, when `../shared/robots/uhg` exists; Bez2's reference scene
//! misses a mesh and is skipped). With none, each test says so and passes.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use proptest::prelude::*;
use robocraft_env::fall_recovery::{FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions};
use robocraft_env::morphology::{DesignSpace, MorphologyCache, MorphologyStore, ParameterKind};
use robocraft_env::mujoco_rs::prelude::*;
use robocraft_env::{CompiledRobot, Env, RobotProfile, robots, sim};

/// Relative tolerance of edited values: MuJoCo writes 6 significant digits,
/// and every edited value is rounded so (the model is the model of its file).
const TOL: f64 = 1e-5;

/// Robots to test: bundled first, then the reference models that load.
fn robot_names() -> Vec<String> {
    let names: Vec<String> = robots::available()
        .into_iter()
        .filter(|n| n != "uhg:bez2")
        .collect();
    if names.is_empty() {
        eprintln!("skipping: no bundled robots and no reference folder ../shared/robots/uhg");
    }
    names
}

/// A robot's compiled initial design and its design space.
type Loaded = (Arc<CompiledRobot>, Arc<DesignSpace>);

/// Compiled initial design and design space of a robot, compiled once per test binary.
fn robot(name: &str) -> Loaded {
    static CACHE: OnceLock<Mutex<HashMap<String, Loaded>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(r) = cache.lock().unwrap().get(name) {
        return r.clone();
    }
    let robot = robots::compile(name).unwrap();
    let space = Arc::new(DesignSpace::for_robot(&robot).unwrap());
    cache
        .lock()
        .unwrap()
        .insert(name.into(), (robot.clone(), space.clone()));
    (robot, space)
}

/// A design space whose mass bounds reach `high` (the default stops at 1.2).
fn space_with_mass_bound(robot: &CompiledRobot, high: f64) -> DesignSpace {
    let mut profile = (*robot.profile).clone();
    profile.design_bounds.mass = [0.8, high];
    DesignSpace::new(Arc::new(profile), &robot.model).unwrap()
}

fn kinematics(model: &MjModel) -> MjData<&MjModel> {
    let mut d = MjData::new(model);
    d.kinematics();
    d
}

fn id(model: &MjModel, obj: MjtObjBase, name: &str) -> usize {
    model
        .name_to_id(obj, name)
        .unwrap_or_else(|| panic!("no {obj:?} named {name}"))
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn max_abs_diff<const N: usize>(a: &[[f64; N]], b: &[[f64; N]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

fn max_abs_diff1(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

/// How many entries of `geom_size` a geom's type uses.
fn used_size_entries(model: &MjModel, g: usize) -> usize {
    match model.geom_type()[g] {
        MjtGeomBase::mjGEOM_SPHERE => 1,
        MjtGeomBase::mjGEOM_CAPSULE | MjtGeomBase::mjGEOM_CYLINDER => 2,
        _ => 3,
    }
}

/// Bodies of a group, with the bodies welded to them.
fn group_bodies(space: &DesignSpace, group: &str) -> Vec<String> {
    let g = space
        .link_groups()
        .iter()
        .find(|g| g.name == group)
        .unwrap();
    g.bodies.iter().chain(&g.folded).cloned().collect()
}

#[test]
fn centre_point_reproduces_the_original_model() {
    for name in robot_names() {
        let (robot, space) = robot(&name);
        let centre = space.initial();
        assert_eq!(
            space.to_unit(&centre).unwrap(),
            vec![0.5; space.dim()],
            "{name}: centre of the box"
        );
        let m = space.build(&centre).unwrap();
        let (a, b) = (&robot.model, &m.robot.model);
        assert_eq!(a.ffi().nbody, b.ffi().nbody);
        assert_eq!(a.ffi().ngeom, b.ffi().ngeom);
        assert_eq!(
            a.ffi().nmesh,
            b.ffi().nmesh,
            "{name}: no mesh copied at the centre"
        );
        // Exactly the same numbers: nothing is edited at unit scale.
        assert_eq!(
            max_abs_diff(a.body_pos(), b.body_pos()),
            0.0,
            "{name}: body offsets"
        );
        assert_eq!(
            max_abs_diff(a.body_quat(), b.body_quat()),
            0.0,
            "{name}: body orientations"
        );
        assert_eq!(
            max_abs_diff1(a.body_mass(), b.body_mass()),
            0.0,
            "{name}: masses"
        );
        assert_eq!(
            max_abs_diff(a.body_inertia(), b.body_inertia()),
            0.0,
            "{name}: inertias"
        );
        assert_eq!(
            max_abs_diff(a.body_ipos(), b.body_ipos()),
            0.0,
            "{name}: centres of mass"
        );
        assert_eq!(
            max_abs_diff(a.geom_size(), b.geom_size()),
            0.0,
            "{name}: geom sizes"
        );
        assert_eq!(
            max_abs_diff(a.geom_pos(), b.geom_pos()),
            0.0,
            "{name}: geom positions"
        );
        assert_eq!(
            max_abs_diff(a.site_pos(), b.site_pos()),
            0.0,
            "{name}: sites"
        );
        assert_eq!(
            max_abs_diff(a.jnt_range(), b.jnt_range()),
            0.0,
            "{name}: joint ranges"
        );
        assert_eq!(
            max_abs_diff(a.actuator_gainprm(), b.actuator_gainprm()),
            0.0,
            "{name}: gains"
        );
        assert_eq!(
            max_abs_diff(a.actuator_biasprm(), b.actuator_biasprm()),
            0.0,
            "{name}: biases"
        );
        assert_eq!(
            max_abs_diff1(a.dof_damping(), b.dof_damping()),
            0.0,
            "{name}: damping"
        );
        assert_eq!(
            m.robot.profile.standing_head_height,
            robot.profile.standing_head_height
        );
        // A model without asset files is written identically, so it is the same hash.
        if a.ffi().nmesh == 0 {
            assert_eq!(
                m.robot.hash, robot.hash,
                "{name}: a mesh-free centre point is the original file"
            );
        }
    }
}

#[test]
fn thigh_z_scale_moves_the_knee_and_keeps_the_shank_attached() {
    for name in robot_names() {
        let (_, space) = robot(&name);
        // The baseline is the unscaled morphology (the canonical initial design).
        let centre = space.compile(&space.initial()).unwrap();
        let m0 = &centre.model;
        for side in ["left", "right"] {
            let hip = id(m0, MjtObjBase::mjOBJ_JOINT, &format!("{side}_hip_pitch"));
            let knee = id(m0, MjtObjBase::mjOBJ_JOINT, &format!("{side}_knee"));
            let thigh_body = m0.jnt_bodyid()[hip] as usize;
            let shank_body = m0.jnt_bodyid()[knee] as usize;
            let thigh_name = m0.id_to_name(MjtObjBase::mjOBJ_BODY, thigh_body).unwrap();
            let thigh = space.link_group_of_body(thigh_name).unwrap().name.clone();
            let point = space
                .point_from(&[(format!("{thigh}.scale_z"), 1.2)])
                .unwrap();
            let morph = space.compile(&point).unwrap();
            let m1 = &morph.model;
            let (d0, d1) = (kinematics(m0), kinematics(m1));

            // The knee joint moves with the thigh's end: hip→knee scales by diag(1, 1, 1.2).
            let v0 = sub(&d0.xanchor()[knee], &d0.xanchor()[hip]);
            let v1 = sub(&d1.xanchor()[knee], &d1.xanchor()[hip]);
            let want = [v0[0], v0[1], 1.2 * v0[2]];
            assert!(
                norm(&sub(&v1, &want)) < TOL * norm(&v0),
                "{name} {side}: hip→knee {v0:?} became {v1:?}, want {want:?}"
            );
            // The distance grows by 20 % along the thigh's vertical extent:
            // exactly 20 % for an upright thigh, a little less for a slanted one.
            let vertical = v0[2].abs() / norm(&v0);
            let ratio = norm(&v1) / norm(&v0);
            let expected = (1.0 + 0.44 * vertical * vertical).sqrt();
            assert!(
                (ratio - expected).abs() < 2.0 * TOL,
                "{name} {side}: knee {ratio}× as far from the hip"
            );
            eprintln!(
                "{name} {side}: thigh verticality {vertical:.4}, knee {ratio:.4}× as far from the hip"
            );
            if vertical > 0.999 {
                assert!(
                    ratio > 1.199,
                    "{name} {side}: an upright thigh lengthens by 20 %"
                );
            }

            // The thigh's primitive geoms stretch with it (positions about the hip).
            for g in 0..m0.ffi().ngeom as usize {
                if m0.geom_bodyid()[g] as usize == thigh_body
                    && m0.geom_type()[g] != MjtGeomBase::mjGEOM_MESH
                {
                    let p0 = sub(&d0.geom_xpos()[g], &d0.xanchor()[hip]);
                    let p1 = sub(&d1.geom_xpos()[g], &d1.xanchor()[hip]);
                    assert!(
                        norm(&sub(&p1, &[p0[0], p0[1], 1.2 * p0[2]])) < TOL * (norm(&p0) + 0.01),
                        "{name}: thigh geom {g}"
                    );
                }
            }
            // The shank is not scaled and hangs at the knee: its body and geoms
            // are where they were relative to the knee joint.
            let s0 = sub(&d0.xpos()[shank_body], &d0.xanchor()[knee]);
            let s1 = sub(&d1.xpos()[shank_body], &d1.xanchor()[knee]);
            assert!(
                norm(&sub(&s0, &s1)) < 1e-9,
                "{name} {side}: shank detached ({s0:?} vs {s1:?})"
            );
            for g in 0..m0.ffi().ngeom as usize {
                if m0.geom_bodyid()[g] as usize == shank_body {
                    let p0 = sub(&d0.geom_xpos()[g], &d0.xanchor()[knee]);
                    let p1 = sub(&d1.geom_xpos()[g], &d1.xanchor()[knee]);
                    assert!(
                        norm(&sub(&p0, &p1)) < 1e-9,
                        "{name}: shank geom {g} moved relative to the knee"
                    );
                    assert_eq!(
                        m0.geom_size()[g],
                        m1.geom_size()[g],
                        "{name}: shank geom {g} resized"
                    );
                }
            }
            assert_eq!(m0.jnt_range(), m1.jnt_range(), "{name}: joint ranges kept");
        }
    }
}

#[test]
fn mass_scale_scales_mass_and_inertia_at_unit_size() {
    for name in robot_names() {
        let (robot, _) = robot(&name);
        let space = space_with_mass_bound(&robot, 1.4);
        let m0 = &robot.model;
        for group in [
            "torso",
            &space.link_groups()[space.link_groups().len() / 2]
                .name
                .clone(),
        ] {
            let point = space.point_from(&[(format!("{group}.mass"), 1.3)]).unwrap();
            let m1 = space.compile(&point).unwrap();
            let bodies: Vec<usize> = group_bodies(&space, group)
                .iter()
                .map(|b| id(m0, MjtObjBase::mjOBJ_BODY, b))
                .collect();
            for b in 0..m0.ffi().nbody as usize {
                let (mass0, mass1) = (m0.body_mass()[b], m1.model.body_mass()[b]);
                let (i0, i1) = (m0.body_inertia()[b], m1.model.body_inertia()[b]);
                if bodies.contains(&b) {
                    let rel = |a: f64, b: f64| (a - b).abs() <= TOL * a.abs().max(1e-12);
                    assert!(
                        rel(mass1, 1.3 * mass0),
                        "{name} {group}: body {b} mass {mass0} → {mass1}"
                    );
                    for k in 0..3 {
                        assert!(
                            rel(i1[k], 1.3 * i0[k]),
                            "{name} {group}: body {b} inertia {i0:?} → {i1:?}"
                        );
                    }
                    assert!(
                        max_abs_diff(&[m0.body_ipos()[b]], &[m1.model.body_ipos()[b]]) < 1e-12,
                        "{name}: the centre of mass stays"
                    );
                } else {
                    assert_eq!(
                        mass0, mass1,
                        "{name} {group}: body {b} outside the group changed"
                    );
                    assert_eq!(i0, i1, "{name} {group}: body {b} outside the group changed");
                }
            }
        }
    }
}

/// Largest distance between a left point and the mirror of its right twin
/// (mirror: y ↦ 2·y_torso − y), over the bodies and geoms of twin groups.
fn asymmetry(space: &DesignSpace, model: &MjModel) -> f64 {
    let d = kinematics(model);
    let y0 = d.xpos()[1][1];
    let mirror = |p: &[f64; 3]| [p[0], 2.0 * y0 - p[1], p[2]];
    let mut worst: f64 = 0.0;
    for g in space.link_groups().iter().filter(|g| g.bodies.len() == 2) {
        let l = id(model, MjtObjBase::mjOBJ_BODY, &g.bodies[0]);
        let r = id(model, MjtObjBase::mjOBJ_BODY, &g.bodies[1]);
        worst = worst.max(norm(&sub(&d.xpos()[l], &mirror(&d.xpos()[r]))));
        worst = worst.max(norm(&sub(&d.xipos()[l], &mirror(&d.xipos()[r]))));
        // Every left geom has a mirrored twin on the right.
        let geoms = |b: usize| {
            (0..model.ffi().ngeom as usize).filter(move |&i| model.geom_bodyid()[i] as usize == b)
        };
        for gl in geoms(l) {
            let nearest = geoms(r)
                .map(|gr| norm(&sub(&d.geom_xpos()[gl], &mirror(&d.geom_xpos()[gr]))))
                .fold(f64::INFINITY, f64::min);
            if nearest.is_finite() {
                worst = worst.max(nearest);
            }
        }
    }
    worst
}

#[test]
fn left_and_right_stay_mirror_images() {
    for name in robot_names() {
        let (robot, space) = robot(&name);
        let before = asymmetry(&space, &robot.model);
        // A lopsided point: every parameter at a different value.
        let u: Vec<f64> = (0..space.dim())
            .map(|i| ((i * 37 + 11) % 101) as f64 / 100.0)
            .collect();
        let point = space.from_unit(&u).unwrap();
        let morph = space.compile(&point).unwrap();
        let after = asymmetry(&space, &morph.model);
        // Scales are at most 1.2: an existing asymmetry grows at most in proportion.
        assert!(
            after <= 1.2 * 1.2 * before + 1e-6,
            "{name}: asymmetry {before:e} m became {after:e} m"
        );
        let m0 = &robot.model;
        for g in space.link_groups().iter().filter(|g| g.bodies.len() == 2) {
            let l = id(m0, MjtObjBase::mjOBJ_BODY, &g.bodies[0]);
            let r = id(m0, MjtObjBase::mjOBJ_BODY, &g.bodies[1]);
            let ratio = |b: usize| morph.model.body_mass()[b] / m0.body_mass()[b];
            if m0.body_mass()[l] > 0.0 && m0.body_mass()[r] > 0.0 {
                assert!(
                    (ratio(l) - ratio(r)).abs() < TOL,
                    "{name} {}: twins' masses scale alike",
                    g.name
                );
            }
        }
    }
}

/// The child half of `hash_is_stable_across_processes_and_runs`: prints the
/// hash of a fixed point when asked to by the parent.
#[test]
fn child_prints_morphology_hash() {
    let Ok(name) = std::env::var("ROBOCRAFT_HASH_CHILD") else {
        return;
    };
    let (_, space) = robot(&name);
    println!("HASH={}", space.compile(&fixed_point(&space)).unwrap().hash);
}

fn fixed_point(space: &DesignSpace) -> Vec<f64> {
    let u: Vec<f64> = (0..space.dim())
        .map(|i| 0.2 + 0.6 * ((i * 7) % 10) as f64 / 10.0)
        .collect();
    space.from_unit(&u).unwrap()
}

#[test]
fn hash_is_stable_across_processes_and_runs() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (robot, space) = robot(name);
    let point = fixed_point(&space);
    let first = space.build(&point).unwrap();
    let again = space.compile(&point).unwrap();
    assert_eq!(first.robot.hash, again.hash, "two runs in one process");
    assert_ne!(
        first.robot.hash, robot.hash,
        "a different morphology has a different hash"
    );
    assert_eq!(first.robot.hash, sim::content_hash(&first.xml));

    // A fresh process (this test binary, running only the child test).
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "child_prints_morphology_hash",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("ROBOCRAFT_HASH_CHILD", name)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let child = stdout
        .lines()
        .find_map(|l| {
            l.split("HASH=")
                .nth(1)
                .map(|h| h.trim().get(..64).unwrap_or(h))
        })
        .unwrap_or_else(|| {
            panic!(
                "child printed no hash: {stdout} {}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    assert_eq!(child, first.robot.hash, "hash in a fresh process");

    // The stored file is named by the hash, and loading it gives that hash.
    let dir = tempfile::tempdir().unwrap();
    let store = MorphologyStore::open(dir.path()).unwrap();
    let path = store.put(&first).unwrap();
    assert_eq!(
        path.file_name().unwrap().to_str().unwrap(),
        format!("{}.xml", first.robot.hash)
    );
    let loaded = store
        .load(&first.robot.hash, robot.profile.clone())
        .unwrap();
    assert_eq!(loaded.hash, first.robot.hash);
    assert_eq!(loaded.model.body_mass(), first.robot.model.body_mass());
}

/// The first difference between two models of one robot larger than `tol`
/// (relative), over the fields a morphology edits or depends on.
fn model_difference(a: &MjModel, b: &MjModel, tol: f64) -> Option<String> {
    fn cmp<const N: usize>(what: &str, x: &[[f64; N]], y: &[[f64; N]], tol: f64) -> Option<String> {
        for (i, (p, q)) in x.iter().zip(y).enumerate() {
            for k in 0..N {
                if (p[k] - q[k]).abs() > tol * p[k].abs().max(q[k].abs()) {
                    return Some(format!("{what}[{i}]: {p:?} vs {q:?}"));
                }
            }
        }
        None
    }
    let one = |x: &[f64]| x.iter().map(|v| [*v]).collect::<Vec<_>>();
    let mesh = |m: &MjModel| {
        m.mesh_vert()
            .iter()
            .map(|v| v.map(f64::from))
            .collect::<Vec<_>>()
    };
    let used = |m: &MjModel| {
        (0..m.ffi().ngeom as usize)
            .map(|g| {
                let mut s = m.geom_size()[g];
                s[used_size_entries(m, g)..].fill(0.0);
                s
            })
            .collect::<Vec<_>>()
    };
    cmp("body_pos", a.body_pos(), b.body_pos(), tol)
        .or_else(|| cmp("body_quat", a.body_quat(), b.body_quat(), tol))
        .or_else(|| cmp("body_mass", &one(a.body_mass()), &one(b.body_mass()), tol))
        .or_else(|| cmp("body_inertia", a.body_inertia(), b.body_inertia(), tol))
        .or_else(|| cmp("body_ipos", a.body_ipos(), b.body_ipos(), tol))
        .or_else(|| cmp("body_iquat", a.body_iquat(), b.body_iquat(), tol))
        .or_else(|| cmp("geom_size", &used(a), &used(b), tol))
        .or_else(|| cmp("geom_pos", a.geom_pos(), b.geom_pos(), tol))
        .or_else(|| cmp("geom_quat", a.geom_quat(), b.geom_quat(), tol))
        .or_else(|| cmp("site_pos", a.site_pos(), b.site_pos(), tol))
        .or_else(|| cmp("mesh_vert", &mesh(a), &mesh(b), tol))
        .or_else(|| cmp("gainprm", a.actuator_gainprm(), b.actuator_gainprm(), tol))
        .or_else(|| cmp("biasprm", a.actuator_biasprm(), b.actuator_biasprm(), tol))
        .or_else(|| {
            cmp(
                "dof_damping",
                &one(a.dof_damping()),
                &one(b.dof_damping()),
                tol,
            )
        })
        .or_else(|| cmp("jnt_range", a.jnt_range(), b.jnt_range(), tol))
}

#[test]
fn the_stored_file_reproduces_the_compiled_model() {
    let dir = tempfile::tempdir().unwrap();
    let store = MorphologyStore::open(dir.path()).unwrap();
    for name in robot_names() {
        let (robot, space) = robot(&name);
        // A source MuJoCo could have written (6 digits, quaternions) survives
        // its own XML exactly; one with more digits only to 6 digits.
        let centre = space.build(&space.initial()).unwrap();
        store.put(&centre).unwrap();
        let reloaded = space.load_stored(&store, &centre.robot.hash).unwrap();
        let exact = model_difference(&robot.model, &reloaded.model, 0.0).is_none();

        let built = space.build(&fixed_point(&space)).unwrap();
        store.put(&built).unwrap();
        let loaded = space.load_stored(&store, &built.robot.hash).unwrap();
        assert_eq!(loaded.hash, built.robot.hash, "{name}");
        let tol = if exact { 0.0 } else { 1e-5 };
        if let Some(d) = model_difference(&built.robot.model, &loaded.model, tol) {
            panic!(
                "{name} (source written as MuJoCo writes: {exact}): the stored file differs: {d}"
            );
        }
        eprintln!(
            "{name}: stored morphology reproduces the compiled one {}",
            if exact { "bit for bit" } else { "to 6 digits" }
        );
        let (h0, h1) = (
            built.robot.profile.standing_head_height,
            loaded.profile.standing_head_height,
        );
        assert!(
            (h0 - h1).abs() <= tol * h0,
            "{name}: standing height {h0} vs {h1}"
        );
    }
}

#[test]
fn store_keeps_each_morphology_once() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (_, space) = robot(name);
    let dir = tempfile::tempdir().unwrap();
    let store = MorphologyStore::open(dir.path().join("morphologies")).unwrap();
    let a = space
        .build(&space.point_from(&[("torso.scale_z", 1.1)]).unwrap())
        .unwrap();
    let b = space
        .build(&space.point_from(&[("torso.scale_z", 0.9)]).unwrap())
        .unwrap();
    let pa = store.put(&a).unwrap();
    let modified = std::fs::metadata(&pa).unwrap().modified().unwrap();
    assert_eq!(store.put(&a).unwrap(), pa);
    assert_eq!(
        std::fs::metadata(&pa).unwrap().modified().unwrap(),
        modified,
        "not rewritten"
    );
    store.put(&b).unwrap();
    let mut want = vec![a.robot.hash.clone(), b.robot.hash.clone()];
    want.sort();
    assert_eq!(store.hashes().unwrap(), want);
    let files = std::fs::read_dir(store.dir()).unwrap().count();
    assert_eq!(files, 2, "no temporary files are left behind");
    assert!(store.read("../etc/passwd").is_err(), "a hash is not a path");
}

/// The checks every compiled point must pass.
fn check_physical(name: &str, robot: &CompiledRobot, morph: &CompiledRobot, point: &[f64]) {
    let (m0, m1) = (&robot.model, &morph.model);
    assert_eq!(m0.ffi().nbody, m1.ffi().nbody);
    assert_eq!(m0.ffi().ngeom, m1.ffi().ngeom);
    assert_eq!(m0.jnt_range(), m1.jnt_range(), "{name}: joint ranges kept");
    for b in 1..m0.ffi().nbody as usize {
        let (mass, i) = (m1.body_mass()[b], m1.body_inertia()[b]);
        if m0.body_mass()[b] > 0.0 {
            assert!(mass > 0.0, "{name} {point:?}: body {b} mass {mass}");
        }
        assert!(
            i.iter().all(|v| v.is_finite() && *v >= 0.0),
            "{name}: body {b} inertia {i:?}"
        );
        let tol = 1e-9 * (i[0] + i[1] + i[2]);
        assert!(
            i[0] + i[1] >= i[2] - tol && i[1] + i[2] >= i[0] - tol && i[0] + i[2] >= i[1] - tol,
            "{name}: body {b} inertia {i:?} breaks the triangle inequality"
        );
    }
    for g in 0..m1.ffi().ngeom as usize {
        if m1.geom_type()[g] != MjtGeomBase::mjGEOM_PLANE {
            assert!(
                m1.geom_rbound()[g] > 0.0 || m0.geom_rbound()[g] == 0.0,
                "{name}: geom {g} vanished"
            );
        }
    }
    // The morphology simulates: dropped from 5 cm above the floor in its rest
    // pose, half a second of physics stays finite.
    let mut d = MjData::new(m1);
    d.kinematics();
    let low = (0..m1.ffi().ngeom as usize)
        .filter(|&g| m1.geom_bodyid()[g] != 0)
        .map(|g| d.geom_xpos()[g][2] - m1.geom_rbound()[g])
        .fold(f64::INFINITY, f64::min);
    d.qpos_mut()[morph.ids.free_qpos + 2] += 0.05 - low;
    for _ in 0..250 {
        d.step();
    }
    assert!(
        d.qpos().iter().all(|v| v.is_finite()),
        "{name} {point:?}: simulation blew up"
    );
}

#[test]
fn corners_of_the_box_compile_to_valid_models() {
    for name in robot_names() {
        let (robot, space) = robot(&name);
        for corner in [0.0, 1.0] {
            let point = space.from_unit(&vec![corner; space.dim()]).unwrap();
            let morph = space.compile(&point).unwrap();
            check_physical(&name, &robot, &morph, &point);
        }
    }
}

proptest! {
    // Each case compiles every robot (a mesh robot takes up to ~2 s).
    #![proptest_config(ProptestConfig { cases: 4, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn every_point_of_the_box_compiles_to_a_valid_model(u in prop::collection::vec(0.0f64..=1.0, 128)) {
        for name in robot_names() {
            let (robot, space) = robot(&name);
            let point = space.from_unit(&u[..space.dim()]).unwrap();
            let morph = space.compile(&point).unwrap();
            check_physical(&name, &robot, &morph, &point);
        }
    }
}

#[test]
fn bad_inputs_are_clear_errors() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (robot, space) = robot(name);
    let p = &space.parameters()[0];
    let msg = |r: robocraft_env::Result<Vec<f64>>| r.unwrap_err().to_string();

    let e = msg(space.point_from(&[(p.name.as_str(), 1.5)]));
    assert!(
        e.contains(&p.name) && e.contains("1.5") && e.contains(&format!("[{}, {}]", p.low, p.high)),
        "{e}"
    );
    let e = msg(space.point_from(&[(p.name.as_str(), f64::NAN)]));
    assert!(
        e.contains(&p.name) && e.contains("NaN") && e.contains("finite"),
        "{e}"
    );
    let e = msg(space.point_from(&[("thigh_typo.scale_q", 1.0)]));
    assert!(
        e.contains("thigh_typo.scale_q") && e.contains("not a parameter"),
        "{e}"
    );
    let e = msg(space.parse_assignments(&["torso.scale_z"]));
    assert!(
        e.contains("torso.scale_z") && e.contains("parameter=value"),
        "{e}"
    );
    let e = msg(space.parse_assignments(&["torso.scale_z=tall"]));
    assert!(e.contains("tall") && e.contains("number"), "{e}");
    let mut point = space.initial();
    point[0] = 0.1;
    let e = space.compile(&point).unwrap_err().to_string();
    assert!(e.contains(&p.name) && e.contains("0.1"), "{e}");
    let e = space.compile(&point[1..]).unwrap_err().to_string();
    assert!(e.contains(&format!("has {} values", space.dim())), "{e}");
    let e = msg(space.from_unit(&vec![1.5; space.dim()]));
    assert!(e.contains("[0, 1]"), "{e}");

    // Profile mistakes name the field.
    let mut profile: RobotProfile = (*robot.profile).clone();
    profile
        .design_bounds
        .overrides
        .insert("torso.scale_w".into(), [0.9, 1.1]);
    let e = DesignSpace::new(Arc::new(profile), &robot.model)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("design_bounds.overrides") && e.contains("torso.scale_w"),
        "{e}"
    );
    let mut profile: RobotProfile = (*robot.profile).clone();
    profile.link_groups = vec![robocraft_env::profile::LinkGroup {
        name: "thigh".into(),
        bodies: vec!["no_such_body".into()],
    }];
    let e = DesignSpace::new(Arc::new(profile), &robot.model)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no_such_body") && e.contains("link_groups[0].bodies[0]"),
        "{e}"
    );
}

#[test]
fn normalised_view_puts_the_initial_design_at_the_centre() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (robot, space) = robot(name);
    assert_eq!(
        space.from_unit(&vec![0.5; space.dim()]).unwrap(),
        space.initial()
    );
    let low: Vec<f64> = space.parameters().iter().map(|p| p.low).collect();
    let high: Vec<f64> = space.parameters().iter().map(|p| p.high).collect();
    assert_eq!(space.from_unit(&vec![0.0; space.dim()]).unwrap(), low);
    assert_eq!(space.from_unit(&vec![1.0; space.dim()]).unwrap(), high);
    let u: Vec<f64> = (0..space.dim()).map(|i| (i as f64 * 0.137) % 1.0).collect();
    let back = space.to_unit(&space.from_unit(&u).unwrap()).unwrap();
    assert!(back.iter().zip(&u).all(|(a, b)| (a - b).abs() < 1e-12));
    // Bounds that are not symmetric about 1 still put 1 at the centre.
    let mut profile = (*robot.profile).clone();
    profile
        .design_bounds
        .overrides
        .insert("torso.scale_z".into(), [0.9, 1.3]);
    let skewed = DesignSpace::new(Arc::new(profile), &robot.model).unwrap();
    let i = skewed.index_of("torso.scale_z").unwrap();
    let mut u = vec![0.5; skewed.dim()];
    u[i] = 0.25;
    assert!((skewed.from_unit(&u).unwrap()[i] - 0.95).abs() < 1e-12);
    u[i] = 0.75;
    assert!((skewed.from_unit(&u).unwrap()[i] - 1.15).abs() < 1e-12);
    assert_eq!(skewed.parameters()[i].kind, ParameterKind::ScaleZ);
    assert_eq!(
        skewed.parameters()[i].bounds_from,
        "design_bounds.overrides.\"torso.scale_z\""
    );
}

#[test]
fn derived_groups_pair_left_and_right_joints() {
    for name in robot_names() {
        let (robot, space) = robot(&name);
        if !robot.profile.link_groups.is_empty() {
            continue;
        }
        let m = &robot.model;
        let base =
            m.jnt_bodyid()[id(m, MjtObjBase::mjOBJ_JOINT, &robot.profile.free_joint)] as usize;
        assert_eq!(space.link_groups()[0].name, "torso");
        assert_eq!(
            space.link_groups()[0].bodies,
            vec![m.id_to_name(MjtObjBase::mjOBJ_BODY, base).unwrap()]
        );
        for g in space.link_groups().iter().filter(|g| g.bodies.len() == 2) {
            let body_of = |j: &str| {
                m.id_to_name(
                    MjtObjBase::mjOBJ_BODY,
                    m.jnt_bodyid()[id(m, MjtObjBase::mjOBJ_JOINT, j)] as usize,
                )
            };
            assert_eq!(
                g.bodies[0],
                body_of(&format!("left_{}", g.name)).unwrap(),
                "{name} {}",
                g.name
            );
            assert_eq!(
                g.bodies[1],
                body_of(&format!("right_{}", g.name)).unwrap(),
                "{name} {}",
                g.name
            );
        }
        for kind in [
            "knee",
            "hip_pitch",
            "ankle_pitch",
            "elbow",
            "shoulder_pitch",
        ] {
            let j = space
                .joint_groups()
                .iter()
                .find(|g| g.name == kind)
                .unwrap();
            assert_eq!(
                j.joints,
                vec![format!("left_{kind}"), format!("right_{kind}")]
            );
            assert_eq!(j.servos.len(), 2, "{name} {kind}: the two position servos");
        }
    }
}

#[test]
fn stiffness_and_damping_scale_servo_gains_and_joint_damping() {
    for name in robot_names() {
        let (robot, space) = robot(&name);
        let point = space
            .point_from(&[("knee.stiffness", 1.4), ("knee.damping", 0.6)])
            .unwrap();
        let morph = space.compile(&point).unwrap();
        let (m0, m1) = (&robot.model, &morph.model);
        for a in 0..m0.ffi().nu as usize {
            let joint = m0.actuator_trnid()[a][0] as usize;
            let jname = m0.id_to_name(MjtObjBase::mjOBJ_JOINT, joint).unwrap();
            let k = if jname.ends_with("_knee") { 1.4 } else { 1.0 };
            let (g0, g1) = (m0.actuator_gainprm()[a], m1.actuator_gainprm()[a]);
            assert!(
                (g1[0] - k * g0[0]).abs() < TOL * g0[0],
                "{name}: kp of {jname}"
            );
            assert_eq!(
                m1.actuator_biasprm()[a][1],
                -g1[0],
                "{name}: {jname} stays a PD servo"
            );
            assert_eq!(
                m1.actuator_biasprm()[a][2],
                m0.actuator_biasprm()[a][2],
                "{name}: kv kept"
            );
            let dof = m0.jnt_dofadr()[joint] as usize;
            let d = if jname.ends_with("_knee") { 0.6 } else { 1.0 };
            assert!(
                (m1.dof_damping()[dof] - d * m0.dof_damping()[dof]).abs()
                    <= TOL * m0.dof_damping()[dof],
                "{name}: damping of {jname}"
            );
            assert_eq!(m1.dof_armature()[dof], m0.dof_armature()[dof]);
        }
    }
}

#[test]
fn cache_compiles_a_repeated_morphology_once() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (robot, _) = robot(name);
    let cache = Arc::new(MorphologyCache::for_robot(robot.clone()).unwrap());
    let point = cache.space().point_from(&[("knee.scale_z", 1.1)]).unwrap();
    // Two threads ask at once: one compiles, the other waits for it.
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let (c, p) = (cache.clone(), point.clone());
            std::thread::spawn(move || c.get_or_compile(&p).unwrap())
        })
        .collect();
    let got: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    assert!(Arc::ptr_eq(&got[0], &got[1]));
    let again = cache.get_or_compile(&point).unwrap();
    assert!(Arc::ptr_eq(&again, &got[0]));
    let stats = cache.stats();
    assert_eq!((stats.compiles, stats.hits, stats.points), (1, 2, 1));
    assert!(Arc::ptr_eq(&cache.by_hash(&again.hash).unwrap(), &again));
    // The centre point is the initial design itself when MuJoCo writes it identically.
    let centre = cache.get_or_compile(&cache.space().initial()).unwrap();
    if centre.hash == robot.hash {
        assert!(Arc::ptr_eq(&centre, &robot));
    }
    assert!(cache.get_or_compile(&[1.0]).is_err());
}

#[test]
fn reset_runs_the_episode_on_a_cached_morphology() {
    let names = robot_names();
    let Some(name) = names.first() else { return };
    let (robot, _) = robot(name);
    let cache = MorphologyCache::for_robot(robot.clone()).unwrap();
    let mut config = FallRecoveryConfig::default();
    config.falls.pool_size = 2;
    let mut env = FallRecoveryEnv::new(vec![robot.clone()], config).unwrap();
    let point = cache
        .space()
        .point_from(&[("knee.scale_z", 1.15), ("torso.mass", 0.9)])
        .unwrap();
    let fall = Some(FallId { seed: 0, index: 0 });
    let (obs, _) = env
        .reset(
            Some(1),
            Some(&FallResetOptions::on(
                cache.get_or_compile(&point).unwrap(),
                fall,
            )),
        )
        .unwrap();
    let morph = env.current_robot().unwrap().clone();
    assert_ne!(morph.hash, robot.hash);
    assert!(Arc::ptr_eq(&morph, &cache.get(&point).unwrap()));
    assert!(
        morph.profile.standing_head_height > robot.profile.standing_head_height,
        "longer shanks stand taller"
    );
    assert_eq!(obs.len(), 27);
    let step = env.step(&[0.0; 5]).unwrap();
    assert!(step.obs.iter().all(|v| v.is_finite()));
    // Same morphology again: no compile, and its own falls (keyed by hash).
    let falls = env.fall_cache().len();
    env.reset(
        Some(2),
        Some(&FallResetOptions::on(
            cache.get_or_compile(&point).unwrap(),
            fall,
        )),
    )
    .unwrap();
    assert_eq!(cache.stats().compiles, 1);
    assert_eq!(
        env.fall_cache().len(),
        falls,
        "the morphology's fall is reused"
    );
    env.reset(Some(3), Some(&Default::default())).unwrap();
    assert!(
        Arc::ptr_eq(env.current_robot().unwrap(), &robot),
        "a plain reset runs on the pool"
    );
}

/// Half extents along the world axes of mesh geom `g` at rest.
fn world_half_extent(model: &MjModel, g: usize) -> [f64; 3] {
    let d = kinematics(model);
    let mesh = model.geom_dataid()[g] as usize;
    let (adr, num) = (
        model.mesh_vertadr()[mesh] as usize,
        model.mesh_vertnum()[mesh] as usize,
    );
    let r = d.geom_xmat()[g];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in &model.mesh_vert()[adr..adr + num] {
        let v = v.map(f64::from);
        for i in 0..3 {
            let w = r[3 * i] * v[0] + r[3 * i + 1] * v[1] + r[3 * i + 2] * v[2];
            lo[i] = lo[i].min(w);
            hi[i] = hi[i].max(w);
        }
    }
    std::array::from_fn(|i| 0.5 * (hi[i] - lo[i]))
}

/// A toy model written to a temporary folder, with a cube mesh (OBJ).
fn toy(xml: &str) -> (tempfile::TempDir, Arc<RobotProfile>, MjModel) {
    let dir = tempfile::tempdir().unwrap();
    let cube = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
                f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
    std::fs::write(dir.path().join("cube.obj"), cube).unwrap();
    let path = dir.path().join("toy.xml");
    std::fs::write(&path, xml).unwrap();
    let profile = Arc::new(RobotProfile::conventional("toy", &path, 0.5));
    let mut spec = sim::load_spec(&path).unwrap();
    let model = sim::compile_spec(&mut spec, "toy").unwrap();
    (dir, profile, model)
}

#[test]
fn a_mesh_shared_by_differently_scaled_links_is_copied() {
    let (_dir, profile, model) = toy(r#"<mujoco><compiler angle="degree"/>
        <asset><mesh name="cube" file="cube.obj" scale="0.05 0.05 0.05"/></asset>
        <worldbody><body name="torso" pos="0 0 1"><freejoint name="root"/><geom type="mesh" mesh="cube"/>
          <body name="left_thigh" pos="0 0.1 -0.1"><joint name="left_hip" axis="0 1 0"/>
            <geom type="mesh" mesh="cube" pos="0 0 -0.1"/></body>
          <body name="right_thigh" pos="0 -0.1 -0.1"><joint name="right_hip" axis="0 1 0"/>
            <geom type="mesh" mesh="cube" pos="0 0 -0.1" euler="0 0 90"/></body>
        </body></worldbody>
        <actuator><position name="left_hip" joint="left_hip" kp="10"/><position name="right_hip" joint="right_hip" kp="10"/></actuator>
        </mujoco>"#);
    let space = DesignSpace::new(profile, &model).unwrap();
    assert_eq!(
        space.link_groups()[1].bodies,
        vec!["left_thigh", "right_thigh"]
    );
    let point = space
        .point_from(&[
            ("hip.scale_x", 1.2),
            ("hip.scale_z", 0.8),
            ("hip.mass", 1.1),
            ("hip.stiffness", 1.4),
        ])
        .unwrap();
    let mut spec = space.spec_for(&point).unwrap();
    let m = sim::compile_spec(&mut spec, "toy morphology").unwrap();
    // The left and right cubes are turned 90° apart, so each needs its own
    // mesh scale along its own axes: two copies besides the torso's cube.
    assert_eq!(
        m.ffi().nmesh,
        3,
        "the thighs got their own copies of the cube"
    );
    let extent = |model: &MjModel, g: usize| world_half_extent(model, g);
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(
        close(extent(&m, 0), [0.05; 3]),
        "the torso's cube is unchanged: {:?}",
        extent(&m, 0)
    );
    // World X ×1.2 and Z ×0.8 on both thighs, whatever their geom frames.
    for g in [1, 2] {
        assert!(close(extent(&model, g), [0.05; 3]));
        assert!(
            close(extent(&m, g), [0.06, 0.05, 0.04]),
            "thigh cube {g}: {:?}",
            extent(&m, g)
        );
    }
    // Geom-derived mass follows the mass factor alone, not the volume.
    for b in [2, 3] {
        assert!((m.body_mass()[b] - 1.1 * model.body_mass()[b]).abs() < TOL * model.body_mass()[b]);
    }
    assert!(
        (m.actuator_gainprm()[0][0] - 14.0).abs() < 1e-12 && m.actuator_biasprm()[0][1] == -14.0
    );
}

#[test]
fn explicit_inertia_follows_size_as_a_solid_would() {
    // Two identical boxes, one with an explicit <inertial> equal to the box's
    // own, one whose inertia MuJoCo computes from the geom; both bodies are
    // turned 90° about z, so world X is the boxes' y axis.
    let m = 1000.0 * 0.2 * 0.4 * 0.6;
    let i = [
        m * (0.04 + 0.09) / 3.0,
        m * (0.01 + 0.09) / 3.0,
        m * (0.01 + 0.04) / 3.0,
    ];
    let (_dir, mut profile, model) = toy(&format!(
        r#"<mujoco><compiler angle="degree"/><worldbody>
        <body name="a" euler="0 0 90"><freejoint name="root"/><geom type="box" size="0.1 0.2 0.3"/>
          <inertial pos="0 0 0" mass="{m}" diaginertia="{} {} {}"/></body>
        <body name="b" euler="0 0 90" pos="1 0 0"><freejoint/><geom type="box" size="0.1 0.2 0.3"/></body>
        </worldbody></mujoco>"#,
        i[0], i[1], i[2]
    ));
    let p = Arc::get_mut(&mut profile).unwrap();
    p.link_groups = ["a", "b"]
        .map(|n| robocraft_env::profile::LinkGroup {
            name: n.into(),
            bodies: vec![n.into()],
        })
        .to_vec();
    let space = DesignSpace::new(profile, &model).unwrap();
    let mut set = Vec::new();
    for g in ["a", "b"] {
        set.extend([
            (format!("{g}.scale_x"), 1.2),
            (format!("{g}.scale_y"), 0.9),
            (format!("{g}.scale_z"), 1.1),
        ]);
        set.push((format!("{g}.mass"), 1.15));
    }
    let mut spec = space.spec_for(&space.point_from(&set).unwrap()).unwrap();
    let scaled = sim::compile_spec(&mut spec, "boxes").unwrap();
    let (ia, ib) = (scaled.body_inertia()[1], scaled.body_inertia()[2]);
    let (ma, mb) = (scaled.body_mass()[1], scaled.body_mass()[2]);
    assert!(
        (ma - 1.15 * m).abs() < TOL * m && (mb - 1.15 * m).abs() < TOL * m,
        "{ma} {mb}"
    );
    for k in 0..3 {
        assert!(
            (ia[k] - ib[k]).abs() < 2.0 * TOL * ia[k],
            "explicit {ia:?} vs from the geom {ib:?}"
        );
    }
    // The box's y half-size (world X) grew by 1.2: 0.2 → 0.24.
    assert!((scaled.geom_size()[1][1] - 0.24).abs() < 1e-12);
    assert!((scaled.geom_size()[1][0] - 0.09).abs() < 1e-12);
}
