//! Unstable physics is an error naming the robot, its model and the step
//! (the default), or, with `on_unstable = "end_episode"`, ends the episode;
//! either way the next reset is clean.
//!
//! The test provokes MuJoCo's "The simulation is unstable" warning on
//! purpose. MuJoCo's own handler prints it straight to the process's
//! stdout (past the test harness's capture, so `make test` showed it with
//! nothing to say it was expected) and appends it to `MUJOCO_LOG.TXT`.
//! Here a log handler takes MuJoCo's messages instead, and the test checks
//! that the deliberate warning, and nothing else, arrived. The file holds
//! this one test: the handler is a process-wide setting, installed before
//! any thread uses MuJoCo.

use std::sync::{Arc, Mutex};

use mujoco_rs::prelude::*;
use robocraft_env::fall_recovery::{
    FallRecoveryConfig, FallRecoveryEnv, OnUnstable, RandomizationConfig,
};
use robocraft_env::{CompiledRobot, Env, EnvError, RobotProfile};

/// Every warning and error MuJoCo has sent this process since [`record`]
/// was installed.
static MESSAGES: Mutex<Vec<String>> = Mutex::new(Vec::new());

fn record(message: &MjLogMessage) {
    // mujoco-rs's hook turns every info topic on (compile times, ...);
    // MuJoCo's own handler would print none of them.
    if matches!(
        message.level(),
        MjtLogLevel::mjLOG_DEBUG | MjtLogLevel::mjLOG_INFO
    ) {
        return;
    }
    let text = format!("{:?}: {}", message.level(), message.subject());
    // A poisoned lock still holds the list; a panic here would abort.
    MESSAGES
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(text);
}

#[test]
fn unstable_physics_is_an_error_or_ends_the_episode_and_the_next_reset_is_clean() {
    // SAFETY: this file's only test, so no other thread uses MuJoCo yet.
    unsafe { set_log_handler(record) };
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let profile = RobotProfile::load(dir.join("mini_humanoid.toml")).unwrap();
    let robot = CompiledRobot::from_profile(Arc::new(profile)).unwrap();
    let mut config = FallRecoveryConfig {
        randomization: RandomizationConfig::off(),
        ..FallRecoveryConfig::default()
    };
    config.falls.pool_size = 8;
    assert_eq!(config.on_unstable, OnUnstable::Error, "the default");
    let mut strict = FallRecoveryEnv::new(vec![robot.clone()], config.clone()).unwrap();
    config.on_unstable = OnUnstable::EndEpisode;
    let mut env = FallRecoveryEnv::new(vec![robot.clone()], config).unwrap();
    env.reset(Some(6), None).unwrap();
    let before = MESSAGES.lock().unwrap().clone();
    assert!(
        before.is_empty(),
        "MuJoCo said before the test's step: {before:?}"
    );

    println!(
        "expected: MuJoCo's 'simulation is unstable' warning comes next, from this test's \
         deliberately diverging state (every joint velocity 1e9)"
    );
    env.data_mut().unwrap().qvel_mut().fill(1e9);
    let s = env.step(&[0.0; 5]).unwrap();
    assert!(s.info.unstable);
    assert!(s.truncated && !s.terminated);
    assert!(s.obs.iter().all(|v| v.is_finite()));
    let said = std::mem::take(&mut *MESSAGES.lock().unwrap());
    assert!(
        !said.is_empty()
            && said
                .iter()
                .all(|m| m.contains("The simulation is unstable")),
        "MuJoCo's messages on the diverging step: {said:?}"
    );

    let (obs, _) = env.reset(Some(6), None).unwrap();
    assert!(obs.iter().all(|v| v.is_finite()));
    let s = env.step(&[0.0; 5]).unwrap();
    assert!(!s.info.unstable);
    let after = MESSAGES.lock().unwrap().clone();
    assert!(after.is_empty(), "MuJoCo said after the reset: {after:?}");

    // The default: the diverging step is an error that names the robot, its
    // model hash and the step, and says how to end such episodes instead.
    println!("expected: the same warning once more, from the strict env");
    strict.reset(Some(6), None).unwrap();
    strict.step(&[0.0; 5]).unwrap();
    strict.data_mut().unwrap().qvel_mut().fill(1e9);
    let e = strict.step(&[0.0; 5]).unwrap_err();
    let text = e.to_string();
    match &e {
        EnvError::NonFinite {
            robot: name, hash, ..
        } => {
            assert_eq!(name, &robot.profile.name);
            assert!(robot.hash.starts_with(hash.as_str()) && hash.len() == 12);
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    assert!(
        text.contains("control step 2") && text.contains("on_unstable = \"end_episode\""),
        "{text}"
    );
    let _ = std::mem::take(&mut *MESSAGES.lock().unwrap());
    let (obs, _) = strict.reset(Some(6), None).unwrap();
    assert!(obs.iter().all(|v| v.is_finite()));
    assert!(strict.step(&[0.0; 5]).is_ok());
    let after = MESSAGES.lock().unwrap().clone();
    assert!(after.is_empty(), "MuJoCo said after the reset: {after:?}");
}
