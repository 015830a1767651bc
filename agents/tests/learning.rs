//! SAC and CrossQ each learn the pendulum swing-up: with a fixed seed and a
//! budget of 6000 env steps (small [64, 64] networks), the deterministic
//! policy's mean return over 10 seeded episodes beats the random policy's
//! by at least 700 (random: about −1300; a swing-up that holds the pendulum
//! up: about −150) and is above −400.

use robocraft_agents::{Agent, AgentConfig, Algorithm, PolicyHandle, Trainer, TrainerConfig, eval};
use robocraft_env::Env;
use robocraft_env::tasks::Pendulum;
use robocraft_env::vector::VectorEnv;

const BUDGET: u64 = 6000;
const MARGIN: f64 = 700.0;

fn learn(algorithm: Algorithm) -> (f64, f64) {
    let mut cfg = AgentConfig::for_algorithm(algorithm);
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
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(agent, venv, tc).unwrap();
    trainer.run_steps(BUDGET, &mut |_| {}).unwrap();
    assert_eq!(trainer.env_steps(), BUDGET);
    let mut eval_env = Pendulum::new().unwrap();
    let policy = PolicyHandle::from_agent(trainer.agent(), 0);
    let trained =
        eval::mean(&eval::episode_returns(&mut eval_env, &policy, 10, 10_000, true).unwrap());
    let random = eval::mean(&eval::random_returns(&mut eval_env, 10, 10_000).unwrap());
    println!("{algorithm}: trained {trained:.1}, random {random:.1}");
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
