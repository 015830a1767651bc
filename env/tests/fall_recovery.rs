//! Tests of the fall-recovery env on a small conventional humanoid
//! (tests/data/mini_humanoid.xml): observation layout, reward terms,
//! termination, truncation, determinism, action clipping, the vector env
//! and bad input (instability handling: `unstable_physics.rs`).

use std::sync::Arc;

use rand::SeedableRng;
use robocraft_env::fall_recovery::observation::{self, OBS_DIM};
use robocraft_env::fall_recovery::reward::{RewardInputs, reward_terms, self_collision_force};
use robocraft_env::fall_recovery::{
    FallCache, FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions,
    ObservationConvention, RandomizationConfig,
};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, Env, EnvError, RobotProfile};

fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn robot() -> Arc<CompiledRobot> {
    let profile = RobotProfile::load(data_dir().join("mini_humanoid.toml")).unwrap();
    CompiledRobot::from_profile(Arc::new(profile)).unwrap()
}

fn config(randomize: bool) -> FallRecoveryConfig {
    let mut c = FallRecoveryConfig::default();
    if !randomize {
        c.randomization = RandomizationConfig::off();
    }
    c.falls.pool_size = 8;
    c
}

fn env(randomize: bool) -> FallRecoveryEnv {
    FallRecoveryEnv::new(vec![robot()], config(randomize)).unwrap()
}

#[test]
fn observation_layout_and_bounds() {
    for convention in [
        ObservationConvention::Reference,
        ObservationConvention::Delayed,
    ] {
        let mut c = config(true);
        c.observation = Some(convention);
        let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
        let (obs, info) = env.reset(Some(3), None).unwrap();
        assert_eq!(obs.len(), OBS_DIM);
        assert!(env.observation_space().contains(&obs), "{obs:?}");
        let r = env.current_robot().unwrap().clone();
        let data = env.data().unwrap();
        for i in 0..5 {
            assert_eq!(
                obs[observation::Q.start + i],
                data.qpos()[r.ids.left_qpos[i]] as f32
            );
            assert_eq!(
                obs[observation::QDOT.start + i],
                0.0,
                "no motion recorded yet at reset"
            );
            assert_eq!(
                obs[observation::TARGETS.start + i],
                env.targets().unwrap()[i] as f32
            );
            assert_eq!(obs[observation::PREV_ACTION.start + i], 0.0);
        }
        let xpos = data.site_xpos();
        let h = xpos[r.ids.camera_site][2]
            - 0.5 * (xpos[r.ids.foot_sites[0]][2] + xpos[r.ids.foot_sites[1]][2]);
        // The reference writes -10 when the head is below the feet.
        let shown = if convention == ObservationConvention::Reference && h < 0.0 {
            -10.0
        } else {
            h
        };
        assert!(
            (obs[observation::HEAD_HEIGHT] as f64 - shown).abs() < 1e-6,
            "{convention}: head {} for {h}",
            obs[observation::HEAD_HEIGHT]
        );
        assert_eq!(info.get("head_height"), Some(h));

        let first = [0.5f32, -1.0, 2.0, 0.25, -0.75];
        let second = [-0.5f32, 1.0, 0.0, -0.25, 0.75];
        let s1 = env.step(&first).unwrap();
        let s2 = env.step(&second).unwrap();
        for s in [&s1, &s2] {
            assert!(env.observation_space().contains(&s.obs));
        }
        // The reference builds its observation before it stores the action
        // just applied; the delayed convention shows that action.
        let (after1, after2) = match convention {
            ObservationConvention::Reference => ([0.0; 5], first),
            ObservationConvention::Delayed => (first, second),
        };
        assert_eq!(
            &s1.obs[observation::PREV_ACTION],
            &after1[..],
            "{convention}"
        );
        assert_eq!(
            &s2.obs[observation::PREV_ACTION],
            &after2[..],
            "{convention}"
        );
        assert_eq!(
            &s2.obs[observation::TARGETS],
            &env.targets().unwrap().map(|t| t as f32)[..]
        );
    }
}

#[test]
fn reward_terms_match_hand_computed_values() {
    let x = RewardInputs {
        head_height: 0.8,
        trunk_pitch: 0.1,
        action: [1.0, 0.0, 0.0, 0.0, 0.0],
        previous_action: [0.0, 0.0, 0.0, 0.0, 1.0],
        self_collision_force: 0.5,
    };
    let t = reward_terms(&x);
    let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    close(t.up, (-10.0f64 * 0.2 * 0.2).exp());
    close(t.pitch, (-10.0f64 * 0.01).exp());
    close(t.vel, 0.1 * (-1.0f64).exp());
    close(t.var, 0.05 * (-(2.0f64).sqrt()).exp());
    close(t.collision, 0.1 * (-0.5f64).exp());
    close(t.total(), t.up + t.pitch + t.vel + t.var + t.collision);
    // Below 0.4 m the pitch term is off; at h = 1 the upright term is 1.
    let low = reward_terms(&RewardInputs {
        head_height: 0.39,
        ..x
    });
    assert_eq!(low.pitch, 0.0);
    assert_eq!(
        reward_terms(&RewardInputs {
            head_height: 1.0,
            ..x
        })
        .up,
        1.0
    );
}

#[test]
fn reward_in_info_matches_the_state() {
    let mut env = env(false);
    env.reset(Some(5), None).unwrap();
    let a = [1.0f32, 0.5, -0.5, 0.0, 0.2];
    let s = env.step(&a).unwrap();
    let r = env.current_robot().unwrap().clone();
    let data = env.data().unwrap();
    // The state after the step: head height and pitch from the sites.
    let xpos = data.site_xpos();
    let h = xpos[r.ids.camera_site][2]
        - 0.5 * (xpos[r.ids.foot_sites[0]][2] + xpos[r.ids.foot_sites[1]][2]);
    let m = data.site_xmat()[r.ids.trunk_site];
    let pitch = -m[6].atan2(m[8]);
    let an = a.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
    let f = self_collision_force(data);
    let close = |k: &str, v: f64| {
        assert!(
            (s.info.get(k).unwrap() - v).abs() < 1e-9,
            "{k}: {} vs {v}",
            s.info.get(k).unwrap()
        )
    };
    close("reward/up", (-10.0 * (h - 1.0).powi(2)).exp());
    close(
        "reward/pitch",
        if h > 0.4 {
            (-10.0 * pitch * pitch).exp()
        } else {
            0.0
        },
    );
    close("reward/vel", 0.1 * (-an).exp());
    close("reward/var", 0.05 * (-an).exp()); // previous action was zero
    close("reward/collision", 0.1 * (-f).exp());
    let sum: f64 = [
        "reward/up",
        "reward/pitch",
        "reward/vel",
        "reward/var",
        "reward/collision",
    ]
    .iter()
    .map(|k| s.info.get(k).unwrap())
    .sum();
    assert!((s.reward - sum).abs() < 1e-12);
}

#[test]
fn self_collision_counts_only_robot_robot_contacts() {
    let mut env = env(false);
    env.reset(Some(1), None).unwrap();
    let r = env.current_robot().unwrap().clone();
    let data = env.data_mut().unwrap();
    // Standing upright, arms hanging: only the feet touch the floor.
    let f = r.ids.free_qpos;
    data.qpos_mut().fill(0.0);
    data.qpos_mut()[f..f + 7].copy_from_slice(&[0.0, 0.0, 0.46, 1.0, 0.0, 0.0, 0.0]);
    data.forward();
    assert_eq!(self_collision_force(data), 0.0);
    // Swing the left arm across the torso: now robot geoms press on each other.
    let model = data.model().clone();
    let roll = model.jnt_qposadr()[model
        .name_to_id(
            robocraft_env::mujoco_rs::prelude::MjtObjBase::mjOBJ_JOINT,
            "left_shoulder_roll",
        )
        .unwrap()] as usize;
    data.qpos_mut()[roll] = -1.2;
    data.forward();
    assert!(
        self_collision_force(data) > 0.0,
        "the arm inside the torso is a self-collision"
    );
}

#[test]
fn terminates_when_trunk_flips_past_135_degrees() {
    for (terminate, expected) in [(true, true), (false, false)] {
        let mut c = config(false);
        c.terminate = terminate;
        c.max_pitch_rate = 1e9; // isolate the pitch rule
        let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
        env.reset(Some(2), None).unwrap();
        let r = env.current_robot().unwrap().clone();
        let data = env.data_mut().unwrap();
        let theta = 170f64.to_radians();
        let f = r.ids.free_qpos;
        data.qpos_mut()[f..f + 7].copy_from_slice(&[
            0.0,
            0.0,
            1.0,
            (theta / 2.0).cos(),
            0.0,
            (theta / 2.0).sin(),
            0.0,
        ]);
        data.qvel_mut().fill(0.0);
        data.forward();
        let s = env.step(&[0.0; 5]).unwrap();
        assert_eq!(
            s.terminated,
            expected,
            "terminate={terminate}: pitch {:?}",
            s.info.get("trunk_pitch")
        );
        assert!(s.info.get("trunk_pitch").unwrap().abs() > 135f64.to_radians());
    }
}

#[test]
fn truncates_at_the_set_duration() {
    let mut c = config(true);
    c.episode_seconds = 1.0;
    c.terminate = false;
    let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
    env.reset(Some(9), None).unwrap();
    for i in 1..=20 {
        let s = env.step(&[0.3, -0.3, 0.1, 0.0, 0.0]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, i == 20, "step {i}");
    }
    assert!(
        matches!(env.step(&[0.0; 5]), Err(EnvError::State(_))),
        "stepping a finished episode is an error"
    );
}

fn rollout(env: &mut FallRecoveryEnv, seed: u64, steps: usize) -> Vec<(Vec<f32>, f64)> {
    let (obs, _) = env.reset(Some(seed), None).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let space = env.action_space().clone();
    let mut out = vec![(obs, 0.0)];
    for _ in 0..steps {
        let s = env.step(&space.sample(&mut rng)).unwrap();
        out.push((s.obs.clone(), s.reward));
        if s.done() {
            break;
        }
    }
    out
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let mut a = env(true);
    let mut b = env(true);
    let ta = rollout(&mut a, 42, 60);
    let tb = rollout(&mut b, 42, 60);
    assert_eq!(ta, tb);
    // Re-seeding the same env replays it too, and another seed differs.
    assert_eq!(rollout(&mut a, 42, 60), ta);
    assert_ne!(rollout(&mut a, 43, 60), ta);
}

#[test]
fn actions_are_clipped_to_the_step_limit_and_the_ctrlrange() {
    let mut c = config(false);
    c.terminate = false; // flailing at full speed may trip the pitch-rate rule
    let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
    env.reset(Some(4), None).unwrap();
    let r = env.current_robot().unwrap().clone();
    let ranges: Vec<[f64; 2]> = r
        .ids
        .left_actuators
        .iter()
        .map(|&a| r.model.actuator_ctrlrange()[a])
        .collect();
    let limit = 2.0 * std::f64::consts::PI * 0.05;
    for _ in 0..40 {
        let before = env.targets().unwrap();
        // Far beyond the action bound: the target moves by at most 2π·dt.
        env.step(&[100.0, 100.0, -100.0, 100.0, -100.0]).unwrap();
        let after = env.targets().unwrap();
        for i in 0..5 {
            let [lo, hi] = ranges[i];
            let dir = if i == 2 || i == 4 { -1.0 } else { 1.0 };
            let expected = (before[i] + dir * limit).clamp(lo, hi);
            assert!(
                (after[i] - expected).abs() < 1e-12,
                "joint {i}: {} vs {expected}",
                after[i]
            );
            assert!(after[i] >= lo && after[i] <= hi);
        }
    }
    // After 40 steps of 0.314 rad every target sits at its range's end.
    let t = env.targets().unwrap();
    assert_eq!(t[0], ranges[0][1]);
    assert_eq!(t[2], ranges[2][0]);
}

/// The fall-recovery vector env gives all its envs one fall cache (a fall
/// one env settles is there for the others), and 0 threads means one per
/// core, at most one per env; an empty pool is an error, not a panic.
#[test]
fn the_fall_recovery_vector_env_shares_one_fall_cache() {
    use std::sync::Mutex;
    let c = config(false);
    let n = 3;
    let mut venv = VectorEnv::fall_recovery(&[robot()], &c, n, 0).unwrap();
    assert_eq!(venv.num_envs(), n);
    assert_eq!(
        venv.num_threads(),
        robocraft_env::vector::resolve_threads(0).min(n)
    );
    let caches = Arc::new(Mutex::new(vec![0usize; n]));
    let seen = caches.clone();
    venv.for_each_env(move |i, e| {
        seen.lock().unwrap()[i] = Arc::as_ptr(e.fall_cache()) as usize;
        Ok(())
    })
    .unwrap();
    let caches = caches.lock().unwrap().clone();
    assert!(caches.iter().all(|&p| p == caches[0]), "{caches:?}");
    // A second vector env has a cache of its own.
    let mut other = VectorEnv::fall_recovery(&[robot()], &c, 1, 1).unwrap();
    let theirs = Arc::new(Mutex::new(0usize));
    let t = theirs.clone();
    other
        .for_each_env(move |_, e| {
            *t.lock().unwrap() = Arc::as_ptr(e.fall_cache()) as usize;
            Ok(())
        })
        .unwrap();
    assert_ne!(*theirs.lock().unwrap(), caches[0]);
    let e = VectorEnv::fall_recovery(&[], &c, 2, 1).err().unwrap();
    assert!(e.to_string().contains("at least one robot"), "{e}");
}

#[test]
fn vector_env_matches_sequential_envs() {
    let mut c = config(true);
    c.episode_seconds = 0.5; // several auto-resets within the test
    let make = || FallRecoveryEnv::new(vec![robot()], c.clone()).unwrap();
    let n = 3;
    let mut seq: Vec<FallRecoveryEnv> = (0..n).map(|_| make()).collect();
    let mut venv = VectorEnv::fall_recovery(&[robot()], &c, n, 2).unwrap();
    let (vobs, _) = venv.reset(Some(100)).unwrap();
    let mut sobs: Vec<f32> = Vec::new();
    for (i, e) in seq.iter_mut().enumerate() {
        sobs.extend(e.reset(Some(100 + i as u64), None).unwrap().0);
    }
    assert_eq!(vobs, sobs);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let space = venv.action_space().clone();
    let mut resets = 0;
    for _ in 0..25 {
        let actions: Vec<f32> = (0..n).flat_map(|_| space.sample(&mut rng)).collect();
        let v = venv.step(&actions).unwrap();
        for (i, e) in seq.iter_mut().enumerate() {
            let s = e.step(&actions[i * 5..(i + 1) * 5]).unwrap();
            assert_eq!(v.rewards[i], s.reward);
            assert_eq!(
                (v.terminated[i], v.truncated[i]),
                (s.terminated, s.truncated)
            );
            if s.done() {
                resets += 1;
                assert_eq!(v.infos[i].final_observation.as_deref(), Some(&s.obs[..]));
                let (next, _) = e.reset(None, None).unwrap();
                assert_eq!(&v.obs[i * OBS_DIM..(i + 1) * OBS_DIM], &next[..]);
            } else {
                assert_eq!(&v.obs[i * OBS_DIM..(i + 1) * OBS_DIM], &s.obs[..]);
            }
        }
    }
    assert!(resets >= n, "the test must cross episode boundaries");
}

#[test]
fn falls_are_reproducible_and_cached() {
    let r = robot();
    let c = config(false);
    let cache = FallCache::new();
    let a = cache.get(&r, &c.falls, 11, 3).unwrap();
    let b = robocraft_env::fall_recovery::generate_fall(&r, &c.falls, 11, 3).unwrap();
    assert_eq!(*a, b);
    assert_eq!(cache.len(), 1);
    assert_ne!(*cache.get(&r, &c.falls, 11, 4).unwrap(), b);
    assert_eq!(cache.len(), 2);
    // A settled fall lies on the floor: the trunk is low and nearly still.
    assert!(b.qpos[2] < 0.3, "trunk height {}", b.qpos[2]);
    assert!(b.qvel.iter().all(|v| v.abs() < 1.0), "{:?}", b.qvel);
    // An episode started from a given fall starts from that state.
    let mut env = FallRecoveryEnv::new(vec![r.clone()], c).unwrap();
    let opts = FallResetOptions {
        fall: Some(FallId { seed: 11, index: 3 }),
        ..Default::default()
    };
    env.reset(Some(0), Some(&opts)).unwrap();
    assert_eq!(env.data().unwrap().qpos(), &b.qpos[..]);
}

#[test]
fn bad_actions_are_clear_errors() {
    let mut env = env(false);
    env.reset(Some(0), None).unwrap();
    let e = env.step(&[0.0; 4]).unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::ActionLength {
                expected: 5,
                got: 4
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("has 4 components"));
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let e = env.step(&[0.0, 0.0, bad, 0.0, 0.0]).unwrap_err();
        assert!(
            matches!(e, EnvError::NonFiniteAction { index: 2, .. }),
            "{e}"
        );
    }
    // The episode goes on after a rejected action.
    env.step(&[0.0; 5]).unwrap();
    let mut fresh = self::env(false);
    assert!(matches!(fresh.step(&[0.0; 5]), Err(EnvError::State(_))));
}

#[test]
fn unknown_robot_is_a_clear_error() {
    let Err(e) = FallRecoveryEnv::from_names(&["no_such_robot"], FallRecoveryConfig::default())
    else {
        panic!("an unknown robot must not load");
    };
    let msg = e.to_string();
    assert!(matches!(e, EnvError::UnknownRobot { .. }));
    assert!(
        msg.contains("no_such_robot") && msg.contains("profile TOML"),
        "{msg}"
    );
}

fn profile_with(edit: impl FnOnce(&mut RobotProfile)) -> RobotProfile {
    let mut p = RobotProfile::load(data_dir().join("mini_humanoid.toml")).unwrap();
    edit(&mut p);
    p
}

#[test]
fn profile_naming_a_missing_site_or_actuator_is_a_clear_error() {
    let p = profile_with(|p| p.sites.camera = "eye".into());
    let msg = CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("site 'eye'") && msg.contains("sites.camera"),
        "{msg}"
    );
    let p = profile_with(|p| p.actuators.left[3] = "left_kneee".into());
    let msg = CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("actuator 'left_kneee'") && msg.contains("actuators.left[3]"),
        "{msg}"
    );
    let p = profile_with(|p| p.sensors.gyro = "imu".into());
    let msg = CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("sensor 'imu'"), "{msg}");
}

#[test]
fn malformed_mjcf_surfaces_mujocos_message() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.xml"),
        "<mujoco><worldbody><body name='a'><geom type='sphere'/></body></worldbody>",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("bad.toml"),
        "name = \"bad\"\nmjcf = \"bad.xml\"\nstanding_head_height = 0.5\n",
    )
    .unwrap();
    let p = RobotProfile::load(dir.path().join("bad.toml")).unwrap();
    let msg = CompiledRobot::from_profile(Arc::new(p))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("bad.xml") && msg.contains("MuJoCo"), "{msg}");
    assert!(
        msg.to_lowercase().contains("xml") || msg.contains("Error"),
        "MuJoCo's own message: {msg}"
    );
    // A bad profile value names the field.
    std::fs::write(
        dir.path().join("neg.toml"),
        "name = \"x\"\nmjcf = \"bad.xml\"\nstanding_head_height = -1\n",
    )
    .unwrap();
    let msg = RobotProfile::load(dir.path().join("neg.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("standing_head_height") && msg.contains("-1"),
        "{msg}"
    );
}

#[test]
fn batched_evaluation_equals_sequential_evaluation() {
    use robocraft_env::fall_recovery::{evaluate, evaluate_batched};
    let mut c = config(true);
    c.episode_seconds = 1.0;
    let r = robot();
    // A deterministic policy that depends on the observation.
    let policy_one = |obs: &[f32]| -> Vec<f32> {
        (0..5)
            .map(|i| (obs[10 + i] * -2.0).clamp(-6.0, 6.0))
            .collect()
    };
    let mut env = FallRecoveryEnv::new(vec![r.clone()], c.clone()).unwrap();
    let seq = evaluate(&mut env, Some(r.clone()), 5, 77, policy_one).unwrap();
    let mut venv = VectorEnv::fall_recovery(std::slice::from_ref(&r), &c, 3, 2).unwrap();
    let mut batched = |obs: &[f32], n: usize| -> Vec<f32> {
        (0..n)
            .flat_map(|k| policy_one(&obs[k * OBS_DIM..(k + 1) * OBS_DIM]))
            .collect()
    };
    let par = evaluate_batched(&mut venv, &mut batched, r, 5, 77, c.episode_seconds).unwrap();
    assert_eq!(seq, par);
    assert_eq!(par.episodes, 5);
    assert!(par.mean_length > 0.0);
}

#[test]
fn an_episode_does_not_depend_on_the_episodes_before_it() {
    // A pool of two designs: envs keep model copies of both across resets,
    // which must not change what a seeded episode does.
    let pool = vec![robot(), robocraft_env::robots::compile("bez3").unwrap()];
    let mut c = config(true);
    c.episode_seconds = 0.5;
    let mut fresh = FallRecoveryEnv::new(pool.clone(), c.clone()).unwrap();
    let mut used = FallRecoveryEnv::new(pool, c).unwrap();
    for seed in 0..6 {
        rollout(&mut used, 1000 + seed, 10);
    }
    for seed in [3, 4, 5] {
        assert_eq!(
            rollout(&mut used, seed, 10),
            rollout(&mut fresh, seed, 10),
            "seed {seed}"
        );
    }
}

#[test]
fn standing_starts_stand_and_only_in_training() {
    // Every bundled robot: a standing start is upright at its standing head
    // height and stays there 1 s with zero actions; named falls (evaluation)
    // never start standing even with the probability at 1.
    for name in robocraft_env::robots::PAPER_ROBOTS {
        let mut c = FallRecoveryConfig {
            randomization: RandomizationConfig::off(),
            ..Default::default()
        };
        c.falls.standing_start_probability = 1.0;
        c.falls.pool_size = 4;
        let mut env = FallRecoveryEnv::from_names(&[name], c).unwrap();
        let standing = env.pool()[0].profile.standing_head_height;
        for seed in 0..3 {
            let (_, info) = env.reset(Some(seed), None).unwrap();
            assert_eq!(info.scalars["standing_start"], 1.0);
            let h0 = info.scalars["head_height"];
            assert!(
                (h0 - standing).abs() <= 0.2 * standing,
                "{name}: standing start head height {h0} vs standing {standing}"
            );
            let mut h = h0;
            for _ in 0..20 {
                let step = env.step(&[0.0; 5]).unwrap();
                assert!(!step.terminated, "{name}: a standing start fell over");
                h = step.info.scalars["head_height"];
            }
            assert!(
                (h - standing).abs() <= 0.2 * standing,
                "{name}: head height {h} after 1 s standing vs {standing}"
            );
        }
        let named = FallResetOptions {
            fall: Some(FallId { seed: 5, index: 1 }),
            ..Default::default()
        };
        let (_, info) = env.reset(Some(0), Some(&named)).unwrap();
        assert_eq!(info.scalars["standing_start"], 0.0, "{name}");
    }
}

/// The error of an env made with `edit` applied to the test config.
fn setting_error(edit: impl FnOnce(&mut FallRecoveryConfig)) -> String {
    let mut bad = config(false);
    edit(&mut bad);
    FallRecoveryEnv::new(vec![robot()], bad)
        .err()
        .expect("the edited config must be rejected")
        .to_string()
}

/// Falls (of the evaluation set seeded 7) whose settled trunk pitch is
/// negative, out of `n`, with `share` of the falls drawn to negative pitch.
fn negative_falls(share: Option<f64>, n: u64) -> usize {
    let mut c = config(false);
    c.falls.negative_pitch_share = share;
    let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
    (0..n)
        .filter(|&index| {
            let options = FallResetOptions {
                robot: None,
                fall: Some(FallId { seed: 7, index }),
                ..Default::default()
            };
            let (obs, _) = env.reset(Some(index), Some(&options)).unwrap();
            obs[observation::RPY.start + 1] < 0.0
        })
        .count()
}

#[test]
fn negative_pitch_share_picks_the_side_falls_land_on() {
    // The drawn pitch picks the side; a few falls still roll over while
    // settling (this small humanoid: 18 of 24 with share 1, 3 with share 0).
    let n = 24;
    let [uniform, all, none] = [None, Some(1.0), Some(0.0)].map(|s| negative_falls(s, n));
    assert!(
        all >= 2 * n as usize / 3,
        "{all} of {n} on the negative side with share 1"
    );
    assert!(
        none <= n as usize / 4,
        "{none} of {n} on the negative side with share 0"
    );
    assert!(
        none < uniform && uniform < all,
        "{none} < {uniform} < {all}"
    );

    let err = setting_error(|c| c.falls.negative_pitch_share = Some(-0.2));
    assert!(
        err.contains("falls.negative_pitch_share") && err.contains("-0.2"),
        "{err}"
    );
}

#[test]
fn standing_start_share_follows_the_probability() {
    let mut c = config(false);
    c.falls.standing_start_probability = 0.3;
    let mut env = FallRecoveryEnv::new(vec![robot()], c).unwrap();
    env.reset(Some(1), None).unwrap();
    let n = 300;
    let standing: f64 = (0..n)
        .map(|_| env.reset(None, None).unwrap().1.scalars["standing_start"])
        .sum();
    let share = standing / n as f64;
    assert!(
        (0.2..0.4).contains(&share),
        "share of standing starts {share}"
    );

    let err = setting_error(|c| c.falls.standing_start_probability = 1.5);
    assert!(
        err.contains("falls.standing_start_probability") && err.contains("1.5"),
        "{err}"
    );
}

#[test]
fn evaluation_reports_the_final_head_height_and_the_falls() {
    use robocraft_env::fall_recovery::evaluate;
    use robocraft_env::fall_recovery::evaluation_episode;
    let mut c = config(true);
    c.episode_seconds = 1.0;
    let r = robot();
    let standing = r.profile.standing_head_height;
    // Fast joint swings: some episodes end by the termination rule.
    let policy = |obs: &[f32]| -> Vec<f32> {
        let s = if obs[16] > 0.0 { 6.0 } else { -6.0 };
        vec![s, -s, s, -s, s]
    };
    let mut env = FallRecoveryEnv::new(vec![r.clone()], c.clone()).unwrap();
    let summary = evaluate(&mut env, Some(r.clone()), 6, 5, policy).unwrap();
    // The same episodes stepped by hand.
    let (mut ratio, mut ended) = (0.0, 0);
    for i in 0..6 {
        let (seed, fall) = evaluation_episode(5, i);
        let options = FallResetOptions {
            robot: Some(r.clone()),
            fall: Some(fall),
            ..Default::default()
        };
        let (mut obs, _) = env.reset(Some(seed), Some(&options)).unwrap();
        loop {
            let step = env.step(&policy(&obs)).unwrap();
            if step.done() {
                ratio += step.info.get("head_height").unwrap() / standing / 6.0;
                ended += step.terminated as usize;
                break;
            }
            obs = step.obs;
        }
    }
    assert!((summary.mean_final_head_ratio - ratio).abs() < 1e-12);
    assert!(summary.mean_final_head_ratio.abs() < 1.5, "{summary:?}");
    assert!(summary.mean_final_head_ratio != 0.0, "{summary:?}");
    assert!(ended > 0, "the swinging policy should end some episodes");
    assert_eq!(summary.terminated_rate, ended as f64 / 6.0);
    // Without the termination rule nothing ends early.
    c.terminate = false;
    let mut env = FallRecoveryEnv::new(vec![r.clone()], c).unwrap();
    let free = evaluate(&mut env, Some(r), 6, 5, policy).unwrap();
    assert_eq!(free.terminated_rate, 0.0);
}

#[test]
fn an_episodes_last_info_names_its_design_and_start() {
    // Two designs of different heights: the final head ratio must be over
    // the standing height of the design `robot_index` names.
    let mut c = config(true);
    c.episode_seconds = 0.5;
    c.falls.pool_size = 3;
    c.falls.standing_start_probability = 0.5;
    let mut env = FallRecoveryEnv::from_names(&["bez1", "sigmaban"], c).unwrap();
    env.reset(Some(3), None).unwrap();
    let (mut seen, mut starts) = ([false; 2], [false; 2]);
    for _ in 0..12 {
        let (_, first) = env.reset(None, None).unwrap();
        let last = loop {
            let step = env.step(&[0.5; 5]).unwrap();
            if step.done() {
                break step.info;
            }
        };
        let k = last.get("robot_index").expect("robot_index") as usize;
        let standing = env.pool()[k].profile.standing_head_height;
        assert_eq!(
            last.get("head_ratio"),
            Some(last.get("head_height").unwrap() / standing)
        );
        assert_eq!(last.get("standing_start"), first.get("standing_start"));
        seen[k] = true;
        starts[last.get("standing_start").unwrap() as usize] = true;
    }
    assert_eq!(seen, [true; 2], "both designs drawn");
    assert_eq!(starts, [true; 2], "both kinds of start");
    // A robot chosen through the options is not a pool draw.
    let options = FallResetOptions {
        robot: Some(env.pool()[1].clone()),
        fall: None,
        ..Default::default()
    };
    env.reset(Some(0), Some(&options)).unwrap();
    let last = loop {
        let step = env.step(&[0.0; 5]).unwrap();
        if step.done() {
            break step.info;
        }
    };
    assert_eq!(last.get("robot_index"), None);
    assert!(last.get("success").is_some());
}

#[test]
fn leant_standing_starts_sit_on_the_negative_side() {
    // A deep crouch with the hips folded, tipped back 30° and settled 0.1 s,
    // starts sitting: head between lying and standing, trunk pitched back.
    // Settled the full 2 s it tips over and lies on that side.
    for name in ["bez2", "wolfgang"] {
        let start = |settle: Option<f64>| {
            let mut c = FallRecoveryConfig {
                randomization: RandomizationConfig::off(),
                ..Default::default()
            };
            c.falls.standing_start_probability = 1.0;
            c.falls.standing_crouch = [0.8, 0.8];
            c.falls.standing_hip_flex = [0.5, 0.5];
            c.falls.standing_lean_deg = [-30.0, -30.0];
            c.falls.standing_settle_seconds = settle;
            c.falls.pool_size = 1;
            let mut env = FallRecoveryEnv::from_names(&[name], c).unwrap();
            let standing = env.pool()[0].profile.standing_head_height;
            let (obs, info) = env.reset(Some(0), None).unwrap();
            let pitch = (obs[observation::RPY.start + 1] as f64).to_degrees();
            (info.scalars["head_height"] / standing, pitch)
        };
        let (head, pitch) = start(Some(0.1));
        assert!(
            (0.4..0.8).contains(&head) && (-45.0..-20.0).contains(&pitch),
            "{name}: sitting start at head ratio {head}, pitch {pitch}°"
        );
        let (head, pitch) = start(None);
        assert!(
            head < 0.3 && pitch < -60.0,
            "{name}: settled 2 s, head ratio {head}, pitch {pitch}°"
        );
    }
}

#[test]
fn bad_sitting_start_settings_are_named() {
    let e = setting_error(|c| c.falls.standing_lean_deg = [-100.0, 0.0]);
    assert!(
        e.contains("falls.standing_lean_deg") && e.contains("-100"),
        "{e}"
    );
    let e = setting_error(|c| c.falls.standing_hip_flex = [1.0, 0.5]);
    assert!(
        e.contains("falls.standing_hip_flex") && e.contains("[1, 0.5]"),
        "{e}"
    );
    let e = setting_error(|c| c.falls.standing_settle_seconds = Some(-0.1));
    assert!(
        e.contains("falls.standing_settle_seconds") && e.contains("-0.1"),
        "{e}"
    );
}

#[test]
fn a_policy_with_the_wrong_number_of_actions_is_an_error() {
    use robocraft_env::fall_recovery::evaluate_batched;
    let mut c = config(false);
    c.episode_seconds = 0.5;
    let r = robot();
    for extra in [-1i64, 1] {
        let mut venv = VectorEnv::fall_recovery(std::slice::from_ref(&r), &c, 2, 1).unwrap();
        let mut wrong = |_: &[f32], n: usize| vec![0.0f32; (n as i64 * 5 + extra) as usize];
        let e = evaluate_batched(&mut venv, &mut wrong, r.clone(), 2, 1, c.episode_seconds)
            .unwrap_err()
            .to_string();
        assert!(e.contains("action values for 2 observations"), "{e}");
    }
}

#[test]
fn episode_length_and_control_period_have_physical_bounds() {
    // Each of these looped for billions of steps before.
    let e = setting_error(|c| c.episode_seconds = 1e9);
    assert!(e.contains("episode_seconds") && e.contains("3600"), "{e}");
    let e = setting_error(|c| c.episode_seconds = 1e300);
    assert!(e.contains("episode_seconds"), "{e}");
    let e = setting_error(|c| c.control_dt = 1e-9);
    assert!(e.contains("control_dt") && e.contains("0.001"), "{e}");
    let e = setting_error(|c| c.episode_seconds = 1e-9);
    assert!(e.contains("at least one control period"), "{e}");
    // The longest allowed is accepted.
    let mut ok = config(false);
    ok.episode_seconds = 3600.0;
    assert!(FallRecoveryEnv::new(vec![robot()], ok).is_ok());
}

#[test]
fn bundled_robots_with_servo_ranges_past_pi_stay_in_the_observation_space() {
    // bez1's and bez2's shoulder pitch servos reach -225°: driving the arms
    // there must keep the observations in the declared space (Gymnasium's
    // env checker warns otherwise).
    for name in ["bez1", "bez2"] {
        let mut c = FallRecoveryConfig::default();
        c.falls.pool_size = 2;
        c.terminate = false;
        let mut env = FallRecoveryEnv::from_names(&[name], c).unwrap();
        let (obs, _) = env.reset(Some(0), None).unwrap();
        assert!(env.observation_space().contains(&obs), "{name}: {obs:?}");
        let shoulder_down = [0.0, -6.0, 0.0, 0.0, 0.0];
        let mut lowest = f32::INFINITY;
        for _ in 0..40 {
            let s = env.step(&shoulder_down).unwrap();
            assert!(
                env.observation_space().contains(&s.obs),
                "{name}: {:?}",
                s.obs
            );
            lowest = lowest.min(s.obs[observation::TARGETS.start + 1]);
        }
        assert!(
            lowest < -std::f32::consts::PI,
            "{name}: the shoulder target stopped at {lowest}"
        );
    }
}
