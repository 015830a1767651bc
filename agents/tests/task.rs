//! The task record of checkpoints: written, read back, carried through a
//! weights-only export, and used to pick (or refuse) the observation
//! convention of a run.

use robocraft_agents::TaskRecord;
use robocraft_agents::run::{checkpoint_observation, resolve_observation};
use robocraft_agents::run::{load_agent, read_agent_meta, save_agent, save_agent_weights};
use robocraft_agents::{Agent, AgentConfig};
use robocraft_env::fall_recovery::{FallRecoveryConfig, ObservationConvention};

fn agent() -> Agent {
    let mut c = AgentConfig::crossq();
    c.actor_hidden = vec![8];
    c.critic_hidden = vec![8];
    c.threads = 1;
    Agent::new(c, 27, vec![-1.0; 5], vec![1.0; 5]).unwrap()
}

#[test]
fn the_record_round_trips_and_old_checkpoints_count_as_delayed() {
    let tmp = tempfile::tempdir().unwrap();
    let old = tmp.path().join("old");
    save_agent(&agent(), &old).unwrap();
    assert!(read_agent_meta(&old).unwrap().task.is_none());
    assert!(
        !std::fs::read_to_string(old.join("agent.json"))
            .unwrap()
            .contains("\"task\""),
        "no record, no field: older builds still read the file"
    );
    assert_eq!(
        checkpoint_observation(&old).unwrap(),
        ObservationConvention::Delayed
    );

    let mut a = agent();
    let env = FallRecoveryConfig {
        episode_seconds: 5.0,
        ..FallRecoveryConfig::default()
    };
    a.set_task(Some(TaskRecord::of(&env)));
    let new = tmp.path().join("new");
    save_agent(&a, &new).unwrap();
    let back = load_agent(&new, None).unwrap();
    let record = back.task().unwrap();
    assert_eq!(record.observation, ObservationConvention::Reference);
    assert_eq!(record.episode_seconds, 5.0);
    // An export keeps it.
    let shipped = tmp.path().join("shipped");
    save_agent_weights(&back, &shipped).unwrap();
    assert_eq!(
        checkpoint_observation(&shipped).unwrap(),
        ObservationConvention::Reference
    );
}

#[test]
fn a_run_takes_the_checkpoints_convention_and_refuses_another() {
    let tmp = tempfile::tempdir().unwrap();
    let mut a = agent();
    let delayed = FallRecoveryConfig {
        observation: Some(ObservationConvention::Delayed),
        ..FallRecoveryConfig::default()
    };
    a.set_task(Some(TaskRecord::of(&delayed)));
    let dir = tmp.path().join("ckpt");
    save_agent(&a, &dir).unwrap();

    // Unset: the checkpoint's.
    let mut env = FallRecoveryConfig::default();
    assert_eq!(
        env.observation_convention(),
        ObservationConvention::Reference
    );
    assert_eq!(
        resolve_observation(&mut env, &dir, false).unwrap(),
        ObservationConvention::Delayed
    );
    assert_eq!(env.observation, Some(ObservationConvention::Delayed));

    // Another one asked for: refused, naming both and the way out.
    let mut env = FallRecoveryConfig {
        observation: Some(ObservationConvention::Reference),
        ..FallRecoveryConfig::default()
    };
    let e = resolve_observation(&mut env, &dir, false)
        .unwrap_err()
        .to_string();
    for part in [
        "observation = \"delayed\"",
        "observation = \"reference\"",
        "--allow-observation-mismatch",
        "ckpt",
    ] {
        assert!(e.contains(part), "{part} missing from: {e}");
    }
    // Allowed: the one asked for.
    assert_eq!(
        resolve_observation(&mut env, &dir, true).unwrap(),
        ObservationConvention::Reference
    );
}

#[test]
fn a_checkpoint_of_another_task_is_refused_before_any_step() {
    let tmp = tempfile::tempdir().unwrap();
    let mut c = AgentConfig::crossq();
    c.actor_hidden = vec![8];
    c.critic_hidden = vec![8];
    // A pendulum agent: 3-d observations, 1-d actions.
    let pendulum = Agent::new(c, 3, vec![-2.0], vec![2.0]).unwrap();
    let dir = tmp.path().join("pendulum");
    save_agent(&pendulum, &dir).unwrap();
    let e = resolve_observation(&mut FallRecoveryConfig::default(), &dir, true)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("3-d observations") && e.contains("27-d observations") && e.contains("pendulum"),
        "{e}"
    );
}
