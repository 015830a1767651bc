//! SAC and CrossQ each learn the pendulum swing-up: with a fixed seed and a
//! budget of 6000 env steps (small [64, 64] networks), the deterministic
//! policy's mean return over 10 seeded episodes beats the random policy's
//! by at least 700 (random: about −1300; a swing-up that holds the pendulum
//! up: about −150) and is above −400. The same holds with learning
//! overlapped with simulation (`overlap`) and with two updates per env step.
//! Overlapped training takes the same steps whether the vector env steps on
//! the learner's thread pool or on its own workers. CrossQ on the candle
//! backend (CPU) learns it on the same budget and margin.

use robocraft_agents::run as eval;
use robocraft_agents::{
    Agent, AgentConfig, Algorithm, Backend, PolicyHandle, Trainer, TrainerConfig,
};
use robocraft_env::Env;
use robocraft_env::tasks::Pendulum;
use robocraft_env::vector::VectorEnv;

const BUDGET: u64 = 6000;
const MARGIN: f64 = 700.0;

fn learn(algorithm: Algorithm) -> (f64, f64) {
    learn_with(algorithm, TrainerConfig::default())
}

fn learn_with(algorithm: Algorithm, base: TrainerConfig) -> (f64, f64) {
    learn_on(algorithm, Backend::Fused, base)
}

fn learn_on(algorithm: Algorithm, backend: Backend, base: TrainerConfig) -> (f64, f64) {
    let mut cfg = AgentConfig::for_algorithm(algorithm);
    cfg.backend = backend;
    cfg.actor_hidden = vec![64, 64];
    cfg.critic_hidden = vec![64, 64];
    cfg.threads = 1;
    cfg.seed = 7;
    let env = Pendulum::new().unwrap();
    let space = env.action_space().clone();
    let agent = Agent::new(cfg, 3, space.low.clone(), space.high.clone()).unwrap();
    let venv = VectorEnv::new(vec![env], 1).unwrap();
    let tc = TrainerConfig {
        learning_starts: 500,
        seed: 7,
        ..base
    };
    let mut trainer = Trainer::new(agent, venv, tc).unwrap();
    trainer.run_steps(BUDGET, &mut |_| {}).unwrap();
    assert_eq!(trainer.env_steps(), BUDGET);
    let mut eval_env = Pendulum::new().unwrap();
    let policy = PolicyHandle::from_agent(trainer.agent(), 0);
    let trained =
        eval::mean(&eval::episode_returns(&mut eval_env, &mut policy.clone(), 10, 10_000).unwrap());
    let random = eval::mean(&eval::random_returns(&mut eval_env, 10, 10_000).unwrap());
    println!("{algorithm} ({backend}): trained {trained:.1}, random {random:.1}");
    (trained, random)
}

#[test]
fn sac_learns_the_pendulum_swing_up() {
    let (trained, random) = learn(Algorithm::Sac);
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "SAC: trained {trained:.1} vs random {random:.1}"
    );
}

#[test]
fn crossq_learns_the_pendulum_swing_up() {
    let (trained, random) = learn(Algorithm::CrossQ);
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "CrossQ: trained {trained:.1} vs random {random:.1}"
    );
}

#[test]
fn crossq_on_the_candle_backend_learns_the_pendulum_swing_up() {
    let (trained, random) = learn_on(Algorithm::CrossQ, Backend::Candle, TrainerConfig::default());
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "CrossQ on candle: trained {trained:.1} vs random {random:.1}"
    );
}

#[test]
fn crossq_learns_with_learning_overlapped_with_simulation() {
    let overlapped = TrainerConfig {
        overlap: true,
        ..TrainerConfig::default()
    };
    let (trained, random) = learn_with(Algorithm::CrossQ, overlapped);
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "CrossQ, overlap on: trained {trained:.1} vs random {random:.1}"
    );
}

/// Parameters after a short overlapped CrossQ run on `envs` pendulums
/// stepped by `env_threads` vector-env threads, learning on
/// `learner_threads`.
fn overlapped_params(envs: usize, env_threads: usize, learner_threads: usize) -> Vec<u32> {
    let mut cfg = AgentConfig::for_algorithm(Algorithm::CrossQ);
    cfg.actor_hidden = vec![32, 32];
    cfg.critic_hidden = vec![32, 32];
    cfg.batch_size = 32;
    cfg.threads = learner_threads;
    cfg.seed = 3;
    let pendulums: Vec<_> = (0..envs).map(|_| Pendulum::new().unwrap()).collect();
    let space = pendulums[0].action_space().clone();
    let agent = Agent::new(cfg, 3, space.low.clone(), space.high.clone()).unwrap();
    let venv = VectorEnv::new(pendulums, env_threads).unwrap();
    let tc = TrainerConfig {
        learning_starts: 100,
        overlap: true,
        seed: 3,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(agent, venv, tc).unwrap();
    trainer.run_steps(300, &mut |_| {}).unwrap();
    let agent = trainer.agent();
    assert!(agent.n_updates() > 0);
    [agent.actor(), &agent.critics()[0], &agent.critics()[1]]
        .iter()
        .flat_map(|m| m.params().iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn overlap_learns_the_same_on_the_learners_pool_as_on_env_workers() {
    // A learner of two threads steps the envs as tasks of its own pool
    // beside the update; a one-thread learner leaves them to the vector
    // env's workers. Either way, on any worker count: the same transitions
    // and updates, so the same parameters bit for bit.
    let on_pool = overlapped_params(2, 1, 2);
    for (env_threads, learner_threads) in [(2, 2), (1, 1), (2, 1)] {
        assert_eq!(
            overlapped_params(2, env_threads, learner_threads),
            on_pool,
            "{env_threads} env thread(s), {learner_threads} learner thread(s)"
        );
    }
    // And a run that differs (another env count) does differ: the
    // comparison can fail.
    assert_ne!(overlapped_params(1, 1, 2), on_pool);
}

#[test]
fn sac_learns_with_two_updates_per_env_step() {
    let utd2 = TrainerConfig {
        updates_per_step: 2.0,
        ..TrainerConfig::default()
    };
    let (trained, random) = learn_with(Algorithm::Sac, utd2);
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "SAC, 2 updates per env step: trained {trained:.1} vs random {random:.1}"
    );
}

#[test]
fn pendulum_task_matches_its_equations() {
    let mut env = Pendulum::new().unwrap();
    let (obs, _) = env.reset(Some(3), None).unwrap();
    let (th, thdot) = env.state();
    assert!((obs[0] as f64 - th.cos()).abs() < 1e-6 && (obs[2] as f64 - thdot).abs() < 1e-6);
    // Seeded resets repeat; other seeds differ.
    assert_eq!(env.reset(Some(3), None).unwrap().0, obs);
    assert_ne!(env.reset(Some(4), None).unwrap().0, obs);

    // θ̈ = 15 sin θ + 3u: the velocity change over one 50 ms step matches
    // the equation at the starting state (to first order in dt).
    for (seed, u) in [(0u64, 0.0f32), (5, 1.5), (9, -2.0)] {
        let mut e = Pendulum::new().unwrap();
        e.reset(Some(seed), None).unwrap();
        let (th, thdot) = e.state();
        let step = e.step(&[u]).unwrap();
        let (_, thdot1) = e.state();
        let acc = 15.0 * th.sin() + 3.0 * u as f64;
        let measured = (thdot1 - thdot) / 0.05;
        assert!(
            (measured - acc).abs() < 0.15 * acc.abs().max(1.0) + 1.0,
            "θ={th:.3}, u={u}: measured θ̈ {measured:.3}, equation {acc:.3}"
        );
        // Reward of the state before the step.
        let wrapped = (th + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        let want = -(wrapped * wrapped + 0.1 * thdot * thdot + 0.001 * (u as f64).powi(2));
        assert!((step.reward - want).abs() < 1e-9);
    }
    // 200 steps, truncated, never terminated; bad actions are errors.
    let mut e = Pendulum::new().unwrap();
    e.reset(Some(1), None).unwrap();
    let mut n = 0;
    loop {
        let s = e.step(&[0.5]).unwrap();
        n += 1;
        assert!(!s.terminated);
        if s.truncated {
            break;
        }
    }
    assert_eq!(n, 200);
    assert!(
        e.step(&[0.0]).is_err(),
        "stepping after the end is an error"
    );
    e.reset(None, None).unwrap();
    assert!(e.step(&[f32::NAN]).is_err());
    assert!(e.step(&[0.0, 1.0]).is_err());
}
