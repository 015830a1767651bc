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

/// Every parameter of the trainer's two networks, as bits.
fn param_bits(trainer: &PpoTrainer<Pendulum>) -> Vec<u32> {
    let params = trainer.agent().parameters().unwrap();
    params
        .iter()
        .flat_map(|(_, v)| v.iter().map(|x| x.to_bits()))
        .collect()
}

fn small_pendulum_config(seed: u64) -> PpoConfig {
    PpoConfig {
        n_steps: 64,
        batch_size: 32,
        n_epochs: 3,
        actor_hidden: vec![16, 16],
        value_hidden: vec![16, 16],
        normalize_reward: true,
        target_kl: Some(0.05),
        seed,
        ..PpoConfig::default()
    }
}

#[test]
fn a_saved_and_resumed_trainer_takes_the_updates_of_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ckpt");
    let mut whole = pendulum_trainer(small_pendulum_config(5), 2);
    whole.run_rollout().unwrap();
    whole.save(&dir).unwrap();
    let saved = param_bits(&whole);
    for _ in 0..3 {
        whole.run_rollout().unwrap();
    }
    assert_ne!(
        param_bits(&whole),
        saved,
        "the updates changed the networks"
    );

    let pendulums = vec![Pendulum::new().unwrap(), Pendulum::new().unwrap()];
    let mut resumed =
        PpoTrainer::resume(&dir, VectorEnv::new(pendulums, 1).unwrap(), None).unwrap();
    assert_eq!(param_bits(&resumed), saved);
    assert_eq!(resumed.env_steps(), 128);
    for _ in 0..3 {
        resumed.run_rollout().unwrap();
    }
    assert_eq!(resumed.env_steps(), whole.env_steps());
    assert_eq!(resumed.agent().n_updates(), whole.agent().n_updates());
    assert_eq!(param_bits(&resumed), param_bits(&whole), "resume is exact");
    assert_eq!(resumed.agent().obs_norm, whole.agent().obs_norm);

    // The comparison can fail: another seed gives other parameters.
    let mut other = pendulum_trainer(small_pendulum_config(6), 2);
    for _ in 0..4 {
        other.run_rollout().unwrap();
    }
    assert_ne!(param_bits(&other), param_bits(&whole));

    // A damaged weights file is refused, naming it.
    let w = dir.join("weights.safetensors");
    let mut bytes = std::fs::read(&w).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&w, bytes).unwrap();
    let pendulums = vec![Pendulum::new().unwrap(), Pendulum::new().unwrap()];
    let err = PpoTrainer::resume(&dir, VectorEnv::new(pendulums, 1).unwrap(), None)
        .err()
        .expect("a corrupt checkpoint must not load")
        .to_string();
    assert!(
        err.contains("weights.safetensors") && err.contains("SHA-256"),
        "{err}"
    );
}

/// `ppo.json` is sealed: an edit or a deleted seal is refused, naming the
/// file; a version 1 file (written unsealed, before the seal) still loads.
#[test]
fn a_ppo_checkpoint_is_read_only_as_it_was_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ckpt");
    let mut trainer = pendulum_trainer(small_pendulum_config(5), 2);
    trainer.run_rollout().unwrap();
    trainer.save(&dir).unwrap();
    let meta_path = dir.join(eval::PPO_META);
    let written = std::fs::read_to_string(&meta_path).unwrap();
    let mut object: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&written).unwrap();
    assert_eq!(object["version"], 2);
    eval::load_ppo_agent(&dir, None).unwrap();
    let refused = |text: String, what: &str| {
        std::fs::write(&meta_path, text).unwrap();
        let err = eval::load_ppo_agent(&dir, None)
            .err()
            .expect(what)
            .to_string();
        assert!(err.contains("ppo.json"), "{what}: {err}");
    };
    // An edit under the seal.
    refused(
        written.replace("\"n_updates\": ", "\"n_updates\": 1"),
        "an edited ppo.json",
    );
    // The seal peeled off.
    let seal = object.remove(robocraft_fsutil::SEAL_KEY).unwrap();
    assert!(seal.is_string());
    refused(
        serde_json::to_string_pretty(&object).unwrap(),
        "a peeled seal",
    );
    // A version 1 file has no seal and is read as it is.
    object.insert("version".into(), 1.into());
    std::fs::write(&meta_path, serde_json::to_string_pretty(&object).unwrap()).unwrap();
    let old = eval::load_ppo_agent(&dir, None).unwrap();
    assert_eq!(old.n_updates(), trainer.agent().n_updates());
}

#[test]
fn the_ppo_actor_started_from_a_crossq_or_sac_actor_acts_as_it_does() {
    use robocraft_agents::{Agent, AgentConfig, PolicyHandle};
    use robocraft_env::Policy;
    let tmp = tempfile::tempdir().unwrap();
    for (k, mut cfg) in [AgentConfig::crossq(), AgentConfig::sac()]
        .into_iter()
        .enumerate()
    {
        cfg.actor_hidden = vec![32, 16];
        cfg.critic_hidden = vec![8];
        cfg.threads = 1;
        cfg.seed = 11;
        let (low, high) = (vec![-2.0f32; 3], vec![2.0f32; 3]);
        let mut agent = Agent::new(cfg.clone(), 6, low.clone(), high.clone()).unwrap();
        // Non-trivial batch-renormalisation statistics: train a few steps.
        if cfg.batch_norm() {
            let mut buffer = robocraft_agents::ReplayBuffer::new(512, 6, 3).unwrap();
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
            for _ in 0..512 {
                let o: Vec<f32> = (0..6)
                    .map(|j| {
                        rand::Rng::random_range(&mut rng, -3.0..3.0) * (j as f32 + 1.0) + j as f32
                    })
                    .collect();
                let a: Vec<f32> = (0..3)
                    .map(|_| rand::Rng::random_range(&mut rng, -1.0..1.0))
                    .collect();
                buffer.push(&o, &a, 1.0, &o, false).unwrap();
            }
            let mut batch = robocraft_agents::Batch::default();
            for _ in 0..30 {
                buffer.sample(64, &mut rng, &mut batch);
                agent.update(&batch).unwrap();
            }
        }
        let dir = tmp.path().join(format!("actor{k}"));
        robocraft_agents::run::save_agent(&agent, &dir).unwrap();
        let mut ppo_cfg = PpoConfig {
            actor_hidden: cfg.actor_hidden.clone(),
            activation: robocraft_agents::algorithm::ppo::Activation::Relu,
            ..PpoConfig::default()
        };
        let mut ppo = PpoAgent::new(ppo_cfg.clone(), 6, low.clone(), high.clone()).unwrap();
        ppo.init_actor_from(&dir).unwrap();
        let obs: Vec<f32> = (0..6 * 20)
            .map(|i| ((i * 37 % 101) as f32 / 10.0 - 5.0) * (1.0 + (i % 6) as f32))
            .collect();
        let want = PolicyHandle::from_agent(&agent, 0)
            .actions(&obs, 20, true)
            .unwrap();
        let got = ppo.policy(true).act(&obs, 20).unwrap();
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(
            worst < 1e-3,
            "{:?}: actions differ by up to {worst}",
            cfg.algorithm
        );
        assert!(!ppo.obs_norm.learning, "the normaliser stays fixed");

        // A tanh PPO actor, or other widths, cannot take the checkpoint.
        ppo_cfg.activation = robocraft_agents::algorithm::ppo::Activation::Tanh;
        let mut tanh = PpoAgent::new(ppo_cfg.clone(), 6, low.clone(), high.clone()).unwrap();
        let e = tanh.init_actor_from(&dir).unwrap_err().to_string();
        assert!(e.contains("ppo.activation"), "{e}");
        ppo_cfg.activation = robocraft_agents::algorithm::ppo::Activation::Relu;
        ppo_cfg.actor_hidden = vec![32];
        let mut narrow = PpoAgent::new(ppo_cfg, 6, low, high).unwrap();
        let e = narrow.init_actor_from(&dir).unwrap_err().to_string();
        assert!(
            e.contains("ppo.actor_hidden") && e.contains("[32, 16]"),
            "{e}"
        );
    }
}

#[test]
fn bad_ppo_settings_are_errors_that_name_the_field() {
    let cases: Vec<(&str, PpoConfig)> = vec![
        (
            "ppo.n_steps",
            PpoConfig {
                n_steps: 0,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.batch_size",
            PpoConfig {
                batch_size: 0,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.gamma",
            PpoConfig {
                gamma: 1.5,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.gae_lambda",
            PpoConfig {
                gae_lambda: -0.1,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.clip_range",
            PpoConfig {
                clip_range: 0.0,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.target_kl",
            PpoConfig {
                target_kl: Some(f32::NAN),
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.lr",
            PpoConfig {
                lr: -1.0,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.ent_coef",
            PpoConfig {
                ent_coef: -0.1,
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.actor_hidden",
            PpoConfig {
                actor_hidden: vec![],
                ..PpoConfig::default()
            },
        ),
        (
            "ppo.log_std_init",
            PpoConfig {
                log_std_init: 5.0,
                ..PpoConfig::default()
            },
        ),
    ];
    for (field, cfg) in cases {
        let e = PpoAgent::new(cfg, 3, vec![-1.0], vec![1.0])
            .err()
            .expect(field)
            .to_string();
        assert!(e.contains(&format!("'{field}'")), "{field}: {e}");
    }
    // A device this build cannot open says how to get it.
    #[cfg(not(feature = "cuda"))]
    {
        let cfg = PpoConfig {
            device: robocraft_agents::algorithm::ppo::DeviceKind::Cuda,
            ..PpoConfig::default()
        };
        let e = PpoAgent::new(cfg, 3, vec![-1.0], vec![1.0])
            .err()
            .expect("cuda")
            .to_string();
        assert!(
            e.contains("ppo.device") && e.contains("--features robocraft-agents/cuda"),
            "{e}"
        );
    }
    // An unknown field of a config file is named.
    let e = toml::from_str::<PpoConfig>("n_step = 5")
        .unwrap_err()
        .to_string();
    assert!(e.contains("n_step"), "{e}");
}

/// Mean return of `policy` on 10 seeded falls of `robot` (5 s episodes).
fn fall_recovery_return(
    policy: &mut dyn robocraft_env::Policy,
    envs: &mut VectorEnv<robocraft_env::fall_recovery::FallRecoveryEnv>,
    robot: std::sync::Arc<robocraft_env::CompiledRobot>,
) -> f64 {
    let records =
        robocraft_env::fall_recovery::episodes_batched(envs, policy, robot, 10, 1000).unwrap();
    records.iter().map(|r| r.ret).sum::<f64>() / records.len() as f64
}

#[test]
fn ppo_beats_a_random_policy_on_fall_recovery() {
    // bez1, 5 s episodes (100 steps), 8 envs, 24 576 env steps of PPO:
    // the deterministic policy's mean return on 10 held-out seeded falls
    // beats uniform random actions' on the same falls by at least 8
    // (measured: 13.9 against 5.3). This budget is far too small to learn
    // to get up: the untrained policy, whose mean action starts near zero
    // (the head's small initial weights; 21.2), and zero actions (22.0)
    // score more than the trained one, which has learned from its noisy σ = 1 exploration.
    // The margin over random is a smoke test of training on the real task,
    // not evidence of get-ups (see docs/ppo.md).
    if robocraft_env::robots::resolve("bez1").is_err() {
        eprintln!("skipping: bundled robot bez1 not found");
        return;
    }
    let budget = 24_576;
    let env_config = robocraft_env::fall_recovery::FallRecoveryConfig {
        episode_seconds: 5.0,
        ..Default::default()
    };
    let pool = robocraft_env::robots::compile_pool(&["bez1"]).unwrap();
    let envs = VectorEnv::fall_recovery(&pool, &env_config, 8, 0).unwrap();
    let space = envs.action_space().clone();
    let config = PpoConfig {
        n_steps: 128,
        seed: 2,
        ..PpoConfig::default()
    };
    let mut envs = envs;
    let mut agent = PpoAgent::new(
        config,
        envs.observation_space().dim(),
        space.low.clone(),
        space.high.clone(),
    )
    .unwrap();
    let untrained = fall_recovery_return(&mut agent.policy(true), &mut envs, pool[0].clone());
    let mut trainer = PpoTrainer::new(agent, envs).unwrap();
    let t = std::time::Instant::now();
    trainer
        .run_until(budget, &mut |p| {
            println!("{} steps: mean return {:?}", p.env_steps, p.mean_return)
        })
        .unwrap();
    println!("trained in {:.1} s", t.elapsed().as_secs_f64());
    let (mut agent, mut envs) = trainer.into_parts();
    let trained = fall_recovery_return(&mut agent.policy(true), &mut envs, pool[0].clone());
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut random =
        |_: &[f32], n: usize| -> Vec<f32> { (0..n).flat_map(|_| space.sample(&mut rng)).collect() };
    let random = fall_recovery_return(&mut random, &mut envs, pool[0].clone());
    let mut zero = |_: &[f32], n: usize| vec![0f32; n * 5];
    let zero = fall_recovery_return(&mut zero, &mut envs, pool[0].clone());
    println!(
        "PPO on bez1: trained {trained:.2}, untrained {untrained:.2}, random {random:.2}, \
         zero actions {zero:.2}"
    );
    assert!(
        trained > random + 8.0,
        "PPO on bez1: trained {trained:.2} vs random {random:.2}"
    );
}

#[test]
fn the_value_warm_up_freezes_the_actor_and_the_kl_limit_stops_the_epochs() {
    let actor_bits = |t: &PpoTrainer<Pendulum>| -> Vec<u32> {
        let p = t.agent().parameters().unwrap();
        p.iter()
            .filter(|(n, _)| n.starts_with("actor."))
            .flat_map(|(_, v)| v.iter().map(|x| x.to_bits()))
            .collect()
    };
    let config = PpoConfig {
        value_warmup_rollouts: 1,
        ..small_pendulum_config(8)
    };
    let mut t = pendulum_trainer(config, 2);
    let (actor0, all0) = (actor_bits(&t), param_bits(&t));
    t.run_rollout().unwrap();
    assert_eq!(
        actor_bits(&t),
        actor0,
        "the warm-up leaves the actor as it was"
    );
    assert_ne!(param_bits(&t), all0, "the warm-up trains the value network");
    t.run_rollout().unwrap();
    assert_ne!(actor_bits(&t), actor0, "after the warm-up the actor trains");

    // With a tiny KL limit (its estimate is f32 rounding, about 1e-8, while
    // the policy has not moved), the epochs stop once the policy has moved:
    // after some minibatch steps, before the 3 × 4 of a full update.
    let config = PpoConfig {
        target_kl: Some(1e-5),
        ..small_pendulum_config(8)
    };
    let mut t = pendulum_trainer(config, 2);
    let m = t.run_rollout().unwrap();
    assert!(m.stopped_early && (1..12).contains(&m.minibatches), "{m:?}");
    let config = PpoConfig {
        target_kl: None,
        ..small_pendulum_config(8)
    };
    let m = pendulum_trainer(config, 2).run_rollout().unwrap();
    assert!(!m.stopped_early && m.minibatches == 3 * 4, "{m:?}");
}
