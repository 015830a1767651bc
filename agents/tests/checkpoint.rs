//! Checkpoints: exact resume (the next updates of a resumed agent or
//! trainer equal the uninterrupted run's, bit for bit), and clear errors
//! for corrupt, incomplete or mismatched checkpoints.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::run::{self as checkpoint, Restore};
use robocraft_agents::{
    Agent, AgentConfig, Algorithm, Batch, ReplayBuffer, Trainer, TrainerConfig, UpdateMetrics,
};
use robocraft_env::Env;
use robocraft_env::tasks::Pendulum;
use robocraft_env::vector::VectorEnv;

fn small_config(algorithm: Algorithm, hidden: Vec<usize>) -> AgentConfig {
    let mut c = AgentConfig::for_algorithm(algorithm);
    c.actor_hidden = hidden.clone();
    c.critic_hidden = hidden;
    c.batch_size = 32;
    c.threads = 1;
    c.seed = 3;
    // Leave the BRN warm-up early so that the renormalisation corrections are in play.
    c.brn.warmup_steps = 4;
    c.brn.ramp_steps = 4;
    c
}

/// Everything numeric an agent holds, for bitwise comparison.
fn fingerprint(agent: &Agent) -> Vec<u32> {
    let mut v: Vec<u32> = Vec::new();
    let mut nets = vec![agent.actor()];
    nets.extend(agent.critics().iter());
    if let Some(t) = agent.targets() {
        nets.extend(t.iter());
    }
    for n in nets {
        v.extend(n.params().iter().map(|x| x.to_bits()));
        v.extend(n.stats().iter().map(|x| x.to_bits()));
        v.push(n.bn_steps() as u32);
    }
    v.push(agent.ent_coef().to_bits());
    v.push(agent.n_updates() as u32);
    v
}

fn updates(
    agent: &mut Agent,
    buf: &ReplayBuffer,
    rng: &mut ChaCha8Rng,
    n: usize,
) -> Vec<UpdateMetrics> {
    let mut batch = Batch::default();
    (0..n)
        .map(|_| {
            buf.sample(agent.config().batch_size, rng, &mut batch);
            agent.update(&batch).unwrap()
        })
        .collect()
}

fn agent_resume(algorithm: Algorithm) {
    let dir = tempfile::tempdir().unwrap();
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    let mut agent = Agent::new(
        small_config(algorithm, vec![16, 16]),
        o,
        vec![-1.0; a],
        vec![2.0; a],
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // 7 updates: crosses the policy delay and the BRN warm-up.
    updates(&mut agent, &buf, &mut rng, 7);
    checkpoint::save_agent(&agent, dir.path()).unwrap();
    let saved_rng = rng.clone();
    let m_a = updates(&mut agent, &buf, &mut rng, 4);

    let mut resumed = checkpoint::load_agent(dir.path(), Some(2)).unwrap();
    assert_eq!(resumed.n_updates(), 7);
    let mut rng = saved_rng;
    let m_b = updates(&mut resumed, &buf, &mut rng, 4);
    assert_eq!(
        m_a, m_b,
        "{algorithm}: the resumed updates report other losses"
    );
    assert!(
        fingerprint(&agent) == fingerprint(&resumed),
        "{algorithm}: resumed state differs"
    );
}

#[test]
fn resumed_crossq_updates_equal_the_uninterrupted_ones() {
    agent_resume(Algorithm::CrossQ);
}

#[test]
fn resumed_sac_updates_equal_the_uninterrupted_ones() {
    agent_resume(Algorithm::Sac);
}

fn pendulum_trainer(threads: usize) -> (Agent, VectorEnv<Pendulum>) {
    let envs: Vec<Pendulum> = (0..2).map(|_| Pendulum::new().unwrap()).collect();
    let space = envs[0].action_space().clone();
    let mut cfg = small_config(Algorithm::CrossQ, vec![32, 32]);
    cfg.threads = threads;
    let agent = Agent::new(cfg, 3, space.low.clone(), space.high.clone()).unwrap();
    (agent, VectorEnv::new(envs, 2).unwrap())
}

#[test]
fn resumed_training_run_matches_the_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let tc = TrainerConfig {
        learning_starts: 200,
        buffer_size: 5000,
        seed: 11,
        ..TrainerConfig::default()
    };
    let (agent, envs) = pendulum_trainer(1);
    let mut a = Trainer::new(agent, envs, tc).unwrap();
    a.run_steps(600, &mut |_| {}).unwrap();
    a.save(dir.path(), true).unwrap();
    a.run_steps(400, &mut |_| {}).unwrap();
    let eps_a: Vec<_> = a
        .take_episodes()
        .into_iter()
        .filter(|e| e.env_step > 600)
        .collect();

    // Resume with another thread count: the results do not depend on it.
    let (_, envs) = pendulum_trainer(1);
    let mut b = Trainer::resume(dir.path(), envs, Some(2)).unwrap();
    assert_eq!(b.env_steps(), 600);
    b.run_steps(400, &mut |_| {}).unwrap();
    let eps_b = b.take_episodes();
    assert_eq!(a.env_steps(), b.env_steps());
    assert_eq!(a.buffer(), b.buffer(), "the replay buffers differ");
    assert_eq!(eps_a, eps_b, "the episodes after the checkpoint differ");
    assert!(
        fingerprint(a.agent()) == fingerprint(b.agent()),
        "the agents differ after resuming"
    );
    assert_eq!(a.last_metrics(), b.last_metrics());
}

fn saved_agent(dir: &Path, hidden: Vec<usize>) -> Agent {
    let agent = Agent::new(
        small_config(Algorithm::CrossQ, hidden),
        3,
        vec![-2.0],
        vec![2.0],
    )
    .unwrap();
    checkpoint::save_agent(&agent, dir).unwrap();
    agent
}

fn err_text<T>(r: robocraft_agents::Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn corrupt_checkpoint_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    saved_agent(dir.path(), vec![8]);
    let w = dir.path().join("weights.safetensors");
    let mut bytes = std::fs::read(&w).unwrap();
    let last = bytes.len() - 3;
    bytes[last] ^= 0x40;
    std::fs::write(&w, &bytes).unwrap();
    let e = err_text(checkpoint::load_agent(dir.path(), None));
    assert!(
        e.contains("weights.safetensors") && e.contains("corrupt"),
        "{e}"
    );

    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let e = err_text(checkpoint::load_agent(dir.path(), None));
    assert!(
        e.contains("weights.safetensors") && e.contains("corrupt"),
        "{e}"
    );

    std::fs::write(dir.path().join("agent.json"), "{ not json").unwrap();
    let e = err_text(checkpoint::load_agent(dir.path(), None));
    assert!(e.contains("agent.json") && e.contains("malformed"), "{e}");

    let empty = tempfile::tempdir().unwrap();
    let e = err_text(checkpoint::load_agent(empty.path(), None));
    assert!(e.contains("agent.json") && e.contains("not found"), "{e}");
}

#[test]
fn mismatched_checkpoint_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    saved_agent(dir.path(), vec![8, 8]);
    let mut other = Agent::new(
        small_config(Algorithm::CrossQ, vec![4, 4]),
        3,
        vec![-2.0],
        vec![2.0],
    )
    .unwrap();
    let e = err_text(checkpoint::load_into(
        &mut other,
        dir.path(),
        Restore::Weights,
    ));
    assert!(
        e.contains("actor_hidden") && e.contains("[8, 8]") && e.contains("[4, 4]"),
        "{e}"
    );
    let mut sac = Agent::new(
        small_config(Algorithm::Sac, vec![8, 8]),
        3,
        vec![-2.0],
        vec![2.0],
    )
    .unwrap();
    let e = err_text(checkpoint::load_into(&mut sac, dir.path(), Restore::All));
    assert!(
        e.contains("algorithm") && e.contains("crossq") && e.contains("sac"),
        "{e}"
    );

    // A weights file of other networks under a description that claims these:
    // the tensor's name and both shapes are named.
    let small = tempfile::tempdir().unwrap();
    saved_agent(small.path(), vec![4, 8]);
    std::fs::copy(
        small.path().join("weights.safetensors"),
        dir.path().join("weights.safetensors"),
    )
    .unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("agent.json")).unwrap())
            .unwrap();
    let small_meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(small.path().join("agent.json")).unwrap())
            .unwrap();
    meta["files"]["weights.safetensors"] = small_meta["files"]["weights.safetensors"].clone();
    // Sealed again, as this program would write it: the shapes are what fail.
    meta.as_object_mut().unwrap().remove("sha256_of_the_rest");
    robocraft_fsutil::write_json_sealed(dir.path().join("agent.json"), &meta).unwrap();
    let e = err_text(checkpoint::load_agent(dir.path(), None));
    assert!(
        e.contains("actor.fc0.weight") && e.contains("[3, 4]") && e.contains("[3, 8]"),
        "{e}"
    );
}

#[test]
fn resuming_needs_the_replay_buffer() {
    let dir = tempfile::tempdir().unwrap();
    let (agent, envs) = pendulum_trainer(1);
    let mut t = Trainer::new(
        agent,
        envs,
        TrainerConfig {
            buffer_size: 1000,
            ..TrainerConfig::default()
        },
    )
    .unwrap();
    t.run_steps(50, &mut |_| {}).unwrap();
    t.save(dir.path(), false).unwrap();
    let (_, envs) = pendulum_trainer(1);
    let e = err_text(Trainer::resume(dir.path(), envs, None));
    assert!(
        e.contains("trainer.json") && e.contains("no replay buffer"),
        "{e}"
    );
    // The same folder still serves as an agent checkpoint.
    assert!(checkpoint::load_agent(dir.path(), None).is_ok());
}

/// A weights-only checkpoint (the shipped policy's form) holds the trained
/// networks, and finetuning from it runs exactly as finetuning from the
/// full checkpoint's networks with fresh optimisers ([`Restore::Weights`]).
#[test]
fn weights_only_checkpoint_finetunes_like_a_weights_restore() {
    let (full, light) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    let config = small_config(Algorithm::CrossQ, vec![16, 16]);
    let mut trained = Agent::new(config.clone(), o, vec![-1.0; a], vec![2.0; a]).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    updates(&mut trained, &buf, &mut rng, 7);
    checkpoint::save_agent(&trained, full.path()).unwrap();
    // Over a full save: the stale optimiser file must go.
    checkpoint::save_agent(&trained, light.path()).unwrap();
    checkpoint::save_agent_weights(&trained, light.path()).unwrap();
    assert!(!light.path().join("optimizer.safetensors").exists());

    let mut exported = checkpoint::load_agent(light.path(), Some(1)).unwrap();
    assert_eq!(exported.actor().params(), trained.actor().params());
    assert_eq!(exported.critics()[1].stats(), trained.critics()[1].stats());
    let mut reference = Agent::new(config, o, vec![-1.0; a], vec![2.0; a]).unwrap();
    checkpoint::load_into(&mut reference, full.path(), Restore::Weights).unwrap();
    assert!(fingerprint(&exported) == fingerprint(&reference));
    let mut rng_b = rng.clone();
    assert_eq!(
        updates(&mut exported, &buf, &mut rng, 4),
        updates(&mut reference, &buf, &mut rng_b, 4)
    );
    assert!(fingerprint(&exported) == fingerprint(&reference));

    // A full checkpoint whose optimiser file is lost is not taken for a
    // weights-only one.
    std::fs::remove_file(full.path().join("optimizer.safetensors")).unwrap();
    let e = err_text(checkpoint::load_agent(full.path(), None));
    assert!(e.contains("optimizer.safetensors"), "{e}");
}

#[test]
fn a_restored_snapshot_updates_on_as_the_agent_it_was_taken_of() {
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    for algorithm in [Algorithm::CrossQ, Algorithm::Sac] {
        let config = small_config(algorithm, vec![16, 16]);
        let mut agent = Agent::new(config.clone(), o, vec![-1.0; a], vec![2.0; a]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        updates(&mut agent, &buf, &mut rng, 5);
        let (snapshot, at) = (agent.snapshot(), fingerprint(&agent));
        let mut rng_after = rng.clone();
        let reference = updates(&mut agent, &buf, &mut rng, 4);
        assert!(
            fingerprint(&agent) != at,
            "{algorithm:?}: the updates changed nothing"
        );
        agent.restore_snapshot(&snapshot).unwrap();
        assert!(fingerprint(&agent) == at, "{algorithm:?}");
        // Optimisers and the update noise came back too: the same updates again.
        assert_eq!(
            updates(&mut agent, &buf, &mut rng_after, 4),
            reference,
            "{algorithm:?}"
        );

        let mut other = Agent::new(
            small_config(algorithm, vec![8]),
            o,
            vec![-1.0; a],
            vec![2.0; a],
        )
        .unwrap();
        let e = err_text(other.restore_snapshot(&snapshot));
        assert!(e.contains("other networks"), "{e}");
    }
}
