//! Parity of the `reference` observation convention with the public
//! reference env, on states and actions recorded from it (see
//! `tests/fixtures/README.md`): every one of the 27 entries must match to
//! 1e-5 at every step (at the reset, all but the trunk angles, gyro and head height,
//! which the reference reads one substep stale), on the reference models in `../shared/robots/uhg`
//! (skipped with a message where that folder is absent).

use std::sync::Arc;

use robocraft_env::fall_recovery::{
    FallRecoveryConfig, FallRecoveryEnv, FallResetOptions, ObservationConvention,
    RandomizationConfig, SettledState,
};
use robocraft_env::{Env, robots};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    robot: String,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    ctrl: Vec<f64>,
    qacc_warmstart: Vec<f64>,
    obs: Vec<Vec<f64>>,
    actions: Vec<Vec<f32>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
}

fn fixture() -> Fixture {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/reference_observation.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn config(convention: ObservationConvention) -> FallRecoveryConfig {
    FallRecoveryConfig {
        observation: Some(convention),
        randomization: RandomizationConfig::off(),
        episode_seconds: 5.0,
        ..FallRecoveryConfig::default()
    }
}

/// Replays a case; returns, per step (reset first), our observation.
fn replay(case: &Case, convention: ObservationConvention) -> Vec<(Vec<f32>, f64, bool)> {
    let mut env =
        FallRecoveryEnv::from_names(&[format!("uhg:{}", case.robot)], config(convention)).unwrap();
    let start = Arc::new(SettledState {
        qpos: case.qpos.clone(),
        qvel: case.qvel.clone(),
        ctrl: case.ctrl.clone(),
    });
    let options = FallResetOptions {
        start: Some(start),
        ..Default::default()
    };
    let (obs, _) = env.reset(Some(0), Some(&options)).unwrap();
    // The reference's reset ends with a physics step; its solver warm start
    // carries into the first step, so give ours the same.
    env.data_mut()
        .unwrap()
        .qacc_warmstart_mut()
        .copy_from_slice(&case.qacc_warmstart);
    let mut out = vec![(obs, 0.0, false)];
    for a in &case.actions {
        let s = env.step(a).unwrap();
        out.push((s.obs, s.reward, s.terminated));
    }
    out
}

/// Entries of the reset's observation that the comparison skips: the
/// reference's reset ends with a physics step, and MuJoCo computes sensors
/// and site positions before it integrates, so its trunk angles, gyro and
/// head height at reset are those of the state one substep earlier, while
/// ours are of the start state. After the first step its histories hold no
/// reset value any more.
const STALE_AT_RESET: std::ops::Range<usize> = 15..22;

/// The largest error of our observations against the fixture's, scaled by
/// max(1, |value|), with where it is.
fn worst(case: &Case, ours: &[(Vec<f32>, f64, bool)]) -> (f64, usize, usize) {
    let mut w = (0.0, 0, 0);
    for (t, (theirs, (mine, _, _))) in case.obs.iter().zip(ours).enumerate() {
        for (i, (a, b)) in theirs.iter().zip(mine).enumerate() {
            if t == 0 && STALE_AT_RESET.contains(&i) {
                continue;
            }
            let e = (a - *b as f64).abs() / a.abs().max(1.0);
            if e > w.0 {
                w = (e, t, i);
            }
        }
    }
    w
}

#[test]
fn reference_convention_matches_the_reference_env() {
    if robots::reference_dir().is_none() {
        eprintln!("skipping the reference parity: ../shared/robots/uhg is absent");
        return;
    }
    let fixture = fixture();
    assert_eq!(fixture.cases.len(), 6);
    let mut below_feet = 0;
    for (k, case) in fixture.cases.iter().enumerate() {
        let ours = replay(case, ObservationConvention::Reference);
        assert_eq!(ours.len(), case.obs.len(), "case {k}: step count");
        let (e, t, i) = worst(case, &ours);
        assert!(
            e <= 1e-5,
            "case {k} ({}): observation entry {i} at step {t} differs by {e:.3e} (ours {}, reference {})",
            case.robot,
            ours[t].0[i],
            case.obs[t][i]
        );
        for (t, ((_, r, done), (rr, rd))) in ours[1..]
            .iter()
            .zip(case.rewards.iter().zip(&case.terminated))
            .enumerate()
        {
            assert_eq!(done, rd, "case {k}: termination at step {}", t + 1);
            // The reference's height reward aims at 0.9999 m, ours at 1 m.
            assert!(
                (r - rr).abs() < 5e-3,
                "case {k}: reward at step {}: {r} vs {rr}",
                t + 1
            );
        }
        below_feet += case.obs.iter().filter(|o| o[21] == -10.0).count();
    }
    // The fixture exercises the head-below-the-feet rule.
    assert!(below_feet > 0);
}

#[test]
fn delayed_convention_differs_from_the_reference_env() {
    // The check above can fail: the other convention, on the same states
    // and actions, is far from the fixture.
    if robots::reference_dir().is_none() {
        eprintln!("skipping the reference parity: ../shared/robots/uhg is absent");
        return;
    }
    let fixture = fixture();
    let case = &fixture.cases[0];
    let ours = replay(case, ObservationConvention::Delayed);
    let (e, _, _) = worst(case, &ours);
    assert!(
        e > 1e-2,
        "the delayed convention matched the reference ({e:.3e})"
    );
}
