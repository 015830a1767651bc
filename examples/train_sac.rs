//! Trains SAC on one robot's fall recovery with a small budget and prints
//! the learning curve: the mean return of the training episodes and the
//! deterministic policy's J(π, ψ) and get-ups on a fixed set of 8 falls,
//! every 1000 steps, and at the end the robot and how often it got up.
//!
//! ```text
//! cargo run --release --example train_sac -- [robot] [steps] [sac|crossq]
//! ```
//! `robot` is a bundled robot name, `uhg:<name>` or a profile path (default
//! sigmaban); `steps` the env-step budget (default 10000). The networks are
//! smaller than the paper's ([256, 256]) and episodes last 5 s, so that the
//! run takes minutes on two cores; `robocraft train` runs the paper's setup.

use robocraft_agents::run::evaluate_on_robot;
use robocraft_agents::{Agent, AgentConfig, Algorithm, PolicyHandle, Trainer, TrainerConfig};
use robocraft_env::fall_recovery::{EvalSummary, FallRecoveryConfig};
use robocraft_env::robots;
use robocraft_env::vector::VectorEnv;

mod common;

/// Falls of the deterministic policy's evaluation.
const EVAL_FALLS: usize = 8;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let robot = common::robot_name(args.next().unwrap_or_else(|| "sigmaban".into()));
    let steps: u64 = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10_000);
    let algorithm: Algorithm = args.next().unwrap_or_else(|| "sac".into()).parse()?;

    let env_config = FallRecoveryConfig {
        episode_seconds: 5.0,
        ..FallRecoveryConfig::default()
    };
    let pool = robots::compile_pool(std::slice::from_ref(&robot))?;
    let envs = VectorEnv::fall_recovery(&pool, &env_config, 4, 0)?;
    let mut eval_envs = VectorEnv::fall_recovery(&pool, &env_config, 4, 0)?;
    let mut config = AgentConfig::for_algorithm(algorithm);
    config.actor_hidden = vec![256, 256];
    config.critic_hidden = vec![256, 256];
    let space = envs.action_space().clone();
    let agent = Agent::new(
        config,
        envs.observation_space().dim(),
        space.low.clone(),
        space.high.clone(),
    )?;
    let trainer_config = TrainerConfig {
        learning_starts: 1000,
        buffer_size: 200_000,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(agent, envs, trainer_config)?;

    let evaluate =
        |trainer: &Trainer<_>, envs: &mut _| -> Result<EvalSummary, Box<dyn std::error::Error>> {
            let policy = PolicyHandle::from_agent(trainer.agent(), 0);
            let design = pool[0].clone();
            Ok(evaluate_on_robot(
                &policy,
                design,
                EVAL_FALLS,
                0,
                envs,
                &env_config,
            )?)
        };
    // "3/8": of the evaluation's falls, how many the robot got up from.
    let got_up = |e: &EvalSummary| {
        let n = (e.success_rate * e.episodes as f64).round();
        format!("{n}/{}", e.episodes)
    };
    println!(
        "{algorithm} on {}: {steps} env steps, 4 envs, episodes of {} s",
        common::describe_robot(&robot)?,
        env_config.episode_seconds
    );
    println!(
        "{:>8} {:>12} {:>10} {:>7} {:>8} {:>10}",
        "steps", "train return", "eval J", "got up", "alpha", "steps/s"
    );
    let mut eval = evaluate(&trainer, &mut eval_envs)?;
    println!(
        "{:>8} {:>12} {:>10.2} {:>7} {:>8} {:>10}",
        0,
        "-",
        eval.mean_return,
        got_up(&eval),
        "-",
        "-"
    );
    let start = std::time::Instant::now();
    while trainer.env_steps() < steps {
        trainer.run_steps(1000.min(steps - trainer.env_steps()), &mut |_| {})?;
        let episodes = trainer.take_episodes();
        let train_return = if episodes.is_empty() {
            "-".to_string()
        } else {
            format!(
                "{:.2}",
                episodes.iter().map(|e| e.ret).sum::<f64>() / episodes.len() as f64
            )
        };
        eval = evaluate(&trainer, &mut eval_envs)?;
        println!(
            "{:>8} {:>12} {:>10.2} {:>7} {:>8.3} {:>10.0}",
            trainer.env_steps(),
            train_return,
            eval.mean_return,
            got_up(&eval),
            trainer.agent().ent_coef(),
            trainer.env_steps() as f64 / start.elapsed().as_secs_f64()
        );
    }
    println!(
        "{robot} after {} env steps: the deterministic policy got up from {} falls \
         (mean return {:.2}, {:.0} steps per episode)",
        trainer.env_steps(),
        got_up(&eval).replace('/', " of "),
        eval.mean_return,
        eval.mean_length
    );
    Ok(())
}
