//! The critics converge to the true soft action value, and stay under the
//! bound that the rewards, γ and α allow, on a task where that value is
//! known in closed form ([`KnownValue`]): reward 1 every step, termination
//! with probability p, truncation after 10 steps, γ = 0.9.
//!
//! True value: `Q = (1 + γ(1 − p) α H) / (1 − γ(1 − p))`, with α fixed at
//! 0.5 (or learnt) and the policy near its largest entropy (the reward does
//! not depend on the action, so the actor maximises its entropy: `H → ln
//! 2`). See `SHORT` and `LONG` for what a wrong learner would learn.

use std::sync::{Arc, Mutex};

use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_agents::{Agent, AgentConfig, Algorithm, EntCoefLoss, Trainer, TrainerConfig};
use robocraft_env::Env;
use robocraft_env::tasks::{KnownValue, KnownValueConfig};
use robocraft_env::vector::VectorEnv;

const GAMMA: f32 = 0.9;
const ALPHA: f32 = 0.5;
/// A short horizon (termination probability, relative tolerance): episodes
/// end after 2 steps on average, so that the true value (about 2.1) is
/// mostly the first reward and the entropy bonus; dropping the bonus gives
/// 1.82 (−12 %), ignoring terminations 13.
const SHORT: (f64, f64) = (0.5, 0.05);
/// A long horizon, where truncations matter: true value about 8.7;
/// stopping the bootstrap at truncations gives about 6 (−30 %), ignoring
/// terminations 12.8. The minimum of two noisy critics in the target
/// biases the estimate down by a few per cent a step of horizon, which
/// adds up here (measured: −6 % for SAC, −10 % for CrossQ; at the short
/// horizon −1 % and −1 to −2 %), hence the wider tolerance.
const LONG: (f64, f64) = (0.05, 0.15);

/// Every scalar a trainer logs, kept in memory.
#[derive(Clone, Default)]
struct Recorder(Arc<Mutex<Vec<(String, u64, f64)>>>);

impl ScalarSink for Recorder {
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        self.0.lock().unwrap().push((tag.to_string(), step, value));
    }
    fn flush(&mut self) {}
}

impl Recorder {
    /// The values logged under `tag`, in order.
    fn series(&self, tag: &str) -> Vec<(u64, f64)> {
        let all = self.0.lock().unwrap();
        all.iter()
            .filter(|(t, _, _)| t == tag)
            .map(|&(_, s, v)| (s, v))
            .collect()
    }
}

/// Reward 1 a step, termination with probability `p`, truncation after 10 steps.
fn task(p: f64) -> KnownValue {
    KnownValue::new(KnownValueConfig {
        reward: 1.0,
        p_terminate: p,
        max_steps: 10,
        ..KnownValueConfig::default()
    })
    .unwrap()
}

/// [64, 64] networks at γ = `GAMMA`, α from `ALPHA` (learnt or fixed), one thread.
fn agent_config(algorithm: Algorithm, learn_alpha: bool, seed: u64) -> AgentConfig {
    let mut cfg = AgentConfig::for_algorithm(algorithm);
    cfg.actor_hidden = vec![64, 64];
    cfg.critic_hidden = vec![64, 64];
    cfg.gamma = GAMMA;
    cfg.ent_coef_init = ALPHA;
    cfg.learn_ent_coef = learn_alpha;
    cfg.threads = 1;
    cfg.seed = seed;
    cfg
}

/// Trains `algorithm` on the known-value task and returns the log and the
/// true soft value of the learnt policy (from its last logged entropy).
fn train(algorithm: Algorithm, learn_alpha: bool, p: f64, steps: u64) -> (Recorder, f64) {
    let cfg = agent_config(algorithm, learn_alpha, 11);
    let env = task(p);
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let agent = Agent::new(cfg, obs_dim, space.low.clone(), space.high.clone()).unwrap();
    let venv = VectorEnv::new(vec![env, task(p)], 1).unwrap();
    let tc = TrainerConfig {
        learning_starts: 200,
        log_every: 100,
        seed: 11,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(agent, venv, tc).unwrap();
    let log = Recorder::default();
    trainer.set_logger(Some(Box::new(log.clone())));
    trainer.run_steps(steps, &mut |_| {}).unwrap();
    let entropy = log.series("train/entropy").last().unwrap().1;
    let alpha = trainer.agent().ent_coef() as f64;
    let truth = task(p).soft_q(GAMMA as f64, alpha, entropy);
    (log, truth)
}

/// Trains on the task with termination probability `p` and checks the
/// critics' final mean Q against the true soft value within `tolerance`
/// (relative), and every logged mean Q against its ceiling.
fn check(algorithm: Algorithm, learn_alpha: bool, p: f64, tolerance: f64) {
    let (log, truth) = train(algorithm, learn_alpha, p, 8000);
    let q = log.series("train/mean_q");
    let (last_step, last_q) = *q.last().unwrap();
    println!(
        "{algorithm}, p {p}: mean Q {last_q:.3} at step {last_step}, true soft value {truth:.3}"
    );
    assert!(
        (last_q - truth).abs() < tolerance * truth,
        "{algorithm}, p {p}: mean Q {last_q:.3} at step {last_step}, true soft value {truth:.3}"
    );
    // Never above the bound, once learning has started.
    let high = log.series("train/q_bound_high");
    assert_eq!(high.len(), q.len(), "a bound for every mean Q");
    for ((s, v), (_, b)) in q.iter().zip(&high) {
        assert!(
            v <= b,
            "{algorithm}: mean Q {v:.3} above its bound {b:.3} at step {s}"
        );
    }
}

#[test]
fn crossq_critics_learn_the_known_soft_value() {
    check(Algorithm::CrossQ, false, SHORT.0, SHORT.1);
    check(Algorithm::CrossQ, false, LONG.0, LONG.1);
}

#[test]
fn sac_critics_learn_the_known_soft_value() {
    check(Algorithm::Sac, false, SHORT.0, SHORT.1);
    check(Algorithm::Sac, false, LONG.0, LONG.1);
}

#[test]
fn crossq_critics_learn_the_known_soft_value_with_alpha_learnt() {
    check(Algorithm::CrossQ, true, SHORT.0, SHORT.1);
}

#[test]
fn the_logged_bound_is_the_ceiling_the_rewards_allow() {
    // Every reward is 1 and α H ≤ α ln 2: the closed form's ceiling.
    let (log, _) = train(Algorithm::CrossQ, false, LONG.0, 1000);
    let ceiling =
        (1.0 + GAMMA as f64 * ALPHA as f64 * std::f64::consts::LN_2) / (1.0 - GAMMA as f64);
    let (_, b) = *log.series("train/q_bound_high").last().unwrap();
    assert!(
        (b - ceiling).abs() < 1e-3 * ceiling,
        "bound {b:.4}, ceiling {ceiling:.4}"
    );
    let (_, low) = *log.series("train/q_bound_low").last().unwrap();
    assert!(low <= 1.0, "floor {low:.4}");
}

#[test]
fn critics_out_of_their_range_are_warned_about() {
    // Critics that learnt Q ≈ 6.9 on rewards of 1, moved to a task whose
    // rewards are all 0 (soft values of at most 0.31): the first log
    // point finds them far outside, and the trainer says so.
    let cfg = agent_config(Algorithm::CrossQ, false, 0);
    let space = task(LONG.0).action_space().clone();
    let agent = Agent::new(cfg, 3, space.low.clone(), space.high.clone()).unwrap();
    let tc = TrainerConfig {
        learning_starts: 200,
        log_every: 100,
        seed: 5,
        ..TrainerConfig::default()
    };
    let venv = VectorEnv::new(vec![task(LONG.0)], 1).unwrap();
    let mut first = Trainer::new(agent, venv, tc.clone()).unwrap();
    first.run_steps(2000, &mut |_| {}).unwrap();
    let (agent, _, _) = first.into_parts();
    let zero = || {
        KnownValue::new(KnownValueConfig {
            reward: 0.0,
            ..KnownValueConfig::default()
        })
        .unwrap()
    };
    let venv = VectorEnv::new(vec![zero()], 1).unwrap();
    let mut second = Trainer::new(
        agent,
        venv,
        TrainerConfig {
            learning_starts: 0,
            ..tc
        },
    )
    .unwrap();
    second.set_logger(Some(Box::new(Recorder::default())));
    let warnings = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = warnings.clone();
    second.set_warning_hook(Some(Box::new(move |m: &str| {
        sink.lock().unwrap().push(m.to_string())
    })));
    second.run_steps(300, &mut |_| {}).unwrap();
    let warnings = warnings.lock().unwrap();
    assert!(
        warnings.first().is_some_and(|w| w.contains("left")
            && w.contains("γ 0.9")
            && w.contains("overestimate")),
        "warnings: {warnings:?}"
    );
}

/// `ln α` and the number of α steps after about 1200 CrossQ updates (α and
/// the actor every third, policy delay 3) from α = 1 on the known-value
/// task, where the actor maximises its entropy and so stays above the
/// target (−1) all along: every step on `log α` points down.
fn log_alpha_after_400_steps(loss: EntCoefLoss) -> (f64, u64) {
    let mut cfg = AgentConfig::for_algorithm(Algorithm::CrossQ);
    cfg.actor_hidden = vec![32, 32];
    cfg.critic_hidden = vec![32, 32];
    cfg.gamma = GAMMA;
    cfg.ent_coef_loss = loss;
    cfg.threads = 1;
    cfg.seed = 2;
    let space = task(LONG.0).action_space().clone();
    let agent = Agent::new(cfg, 3, space.low.clone(), space.high.clone()).unwrap();
    let venv = VectorEnv::new(vec![task(LONG.0)], 1).unwrap();
    let tc = TrainerConfig {
        learning_starts: 100,
        seed: 2,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(agent, venv, tc).unwrap();
    trainer.run_steps(1300, &mut |_| {}).unwrap();
    let updates = trainer.agent().n_updates();
    (
        (trainer.agent().ent_coef() as f64).ln(),
        updates.div_ceil(3),
    )
}

#[test]
fn the_log_form_of_the_entropy_loss_moves_log_alpha_at_adams_full_rate() {
    // SB3's and sbx 0.28's loss, log α (H − H_target): a gradient of
    // constant sign and slowly changing size, so Adam steps log α by about
    // its learning rate (1e-3) each time: ln α ≈ −0.4 after 400 steps.
    let (log_form, steps) = log_alpha_after_400_steps(EntCoefLoss::Log);
    let full_rate = -1e-3 * steps as f64;
    assert!(
        (log_form - full_rate).abs() < 0.05 * full_rate.abs(),
        "log form: ln α = {log_form:.4} after {steps} steps, Adam's full rate {full_rate:.4}"
    );
    // The α form's gradient shrinks with α: slower.
    let (alpha_form, _) = log_alpha_after_400_steps(EntCoefLoss::Alpha);
    println!("ln α after 400 steps: log form {log_form:.4}, α form {alpha_form:.4}");
    assert!(
        alpha_form > log_form + 0.01,
        "α form {alpha_form:.4}, log form {log_form:.4}"
    );
}
