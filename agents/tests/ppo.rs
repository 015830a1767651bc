//! PPO on candle: it learns the pendulum swing-up on a seeded budget (the
//! deterministic policy's mean return over 10 seeded episodes beats the
//! random policy's by at least 700 and is above −400: random scores about
//! −1200, a swing-up that holds the pendulum up about −150); a run
//! saved and resumed takes exactly the updates of one that never stopped;
//! GAE and the losses behave on hand-made cases; bad settings are errors
//! that name the field.

use robocraft_agents::algorithm::ppo::{PpoAgent, PpoConfig};
use robocraft_agents::run::{self as eval, PpoTrainer};
use robocraft_env::Env;
use robocraft_env::tasks::Pendulum;
use robocraft_env::vector::VectorEnv;

const MARGIN: f64 = 700.0;

/// The rl-zoo's PPO settings for Pendulum-v1 (γ 0.9, lr 1e-3, reward
/// normalisation) without gSDE, with rollouts of 4 × 256 steps instead of
/// 4 × 1024 (more, fresher updates on the small budget).
fn pendulum_config(seed: u64) -> PpoConfig {
    PpoConfig {
        n_steps: 256,
        batch_size: 64,
        n_epochs: 10,
        gamma: 0.9,
        gae_lambda: 0.95,
        lr: 1e-3,
        normalize_reward: true,
        seed,
        ..PpoConfig::default()
    }
}

fn pendulum_trainer(config: PpoConfig, envs: usize) -> PpoTrainer<Pendulum> {
    let pendulums: Vec<_> = (0..envs).map(|_| Pendulum::new().unwrap()).collect();
    let space = pendulums[0].action_space().clone();
    let agent = PpoAgent::new(config, 3, space.low.clone(), space.high.clone()).unwrap();
    PpoTrainer::new(agent, VectorEnv::new(pendulums, 1).unwrap()).unwrap()
}

#[test]
fn ppo_learns_the_pendulum_swing_up() {
    let budget = 100_000;
    let mut trainer = pendulum_trainer(pendulum_config(1), 4);
    let t = std::time::Instant::now();
    trainer
        .run_until(budget, &mut |p| {
            println!(
                "{} steps: mean return {:?} ({:.0} steps/s)",
                p.env_steps, p.mean_return, p.steps_per_second
            )
        })
        .unwrap();
    println!(
        "{:?} in {:.1} s",
        trainer.last_metrics(),
        t.elapsed().as_secs_f64()
    );
    let mut env = Pendulum::new().unwrap();
    let trained = eval::mean(
        &eval::episode_returns(&mut env, &mut trainer.agent_mut().policy(true), 10, 10_000)
            .unwrap(),
    );
    let random = eval::mean(&eval::random_returns(&mut env, 10, 10_000).unwrap());
    println!("PPO: trained {trained:.1}, random {random:.1}");
    assert!(
        trained > random + MARGIN && trained > -400.0,
        "PPO: trained {trained:.1} vs random {random:.1}"
    );
}
