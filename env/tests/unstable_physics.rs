//! Unstable physics ends the episode, and the next reset is clean.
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
use robocraft_env::fall_recovery::{FallRecoveryConfig, FallRecoveryEnv, RandomizationConfig};
use robocraft_env::{CompiledRobot, Env, RobotProfile};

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
fn unstable_physics_ends_the_episode_and_the_next_reset_is_clean() {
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
    let mut env = FallRecoveryEnv::new(vec![robot], config).unwrap();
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
}
