//! Setting a policy's exploration noise: `Agent::set_log_std` makes every
//! log σ output the given constant and leaves the means, hence the
//! deterministic policy, exactly as they were; `Agent::set_ent_coef` sets α;
//! `Agent::set_anchor` holds the means near where they were;
//! `Agent::finetuning` applies a finetuning's settings as one value, as
//! the setters one by one do, and puts the training modes back; frozen
//! critic statistics stay as they were while the critics train.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::nn::MlpCache;
use robocraft_agents::{Agent, AgentConfig, Algorithm, Batch, FinetuneSettings, ReplayBuffer};

fn small_agent(o: usize, a: usize) -> Agent {
    let mut config = AgentConfig::for_algorithm(Algorithm::CrossQ);
    config.actor_hidden = vec![16, 16];
    config.critic_hidden = vec![16, 16];
    config.batch_size = 32;
    config.threads = 1;
    config.lr = 3e-3;
    // Renormalisation from the start, as in a finetuning of a trained policy.
    config.brn.warmup_steps = 0;
    Agent::new(config, o, vec![-1.0; a], vec![1.0; a]).unwrap()
}

/// The actor's pre-squash means on `obs` (rows × act_dim).
fn means(agent: &Agent, obs: &[f32], rows: usize) -> Vec<f32> {
    let a = agent.act_dim();
    let mut cache = MlpCache::default();
    agent.actor().forward_eval(obs, rows, &mut cache, 1);
    cache
        .output()
        .chunks(2 * a)
        .flat_map(|r| r[..a].to_vec())
        .collect()
}

/// Root-mean-square distance between two equally long vectors.
fn rms(x: &[f32], y: &[f32]) -> f32 {
    (x.iter().zip(y).map(|(p, q)| (p - q).powi(2)).sum::<f32>() / x.len() as f32).sqrt()
}

#[test]
fn set_log_std_fixes_sigma_and_keeps_the_means() {
    let (o, a, rows) = (7, 3, 16);
    let mut agent = small_agent(o, a);
    let obs: Vec<f32> = (0..rows * o)
        .map(|i| ((i * 37 % 23) as f32 - 11.0) / 4.0)
        .collect();
    let outputs = |agent: &Agent| {
        let mut cache = MlpCache::default();
        agent.actor().forward_eval(&obs, rows, &mut cache, 1);
        cache.output().to_vec()
    };
    let before = outputs(&agent);
    let spread = before
        .chunks(2 * a)
        .map(|r| r[a])
        .fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    assert!(
        spread.1 - spread.0 > 1e-3,
        "a fresh actor's log σ should vary with the observation: {spread:?}"
    );
    agent.set_log_std(-2.0);
    let after = outputs(&agent);
    for (b, f) in before.chunks(2 * a).zip(after.chunks(2 * a)) {
        assert_eq!(b[..a], f[..a], "the means must not move");
        assert!(f[a..].iter().all(|&s| s == -2.0), "log σ: {:?}", &f[a..]);
    }
    agent.set_ent_coef(0.01);
    assert!(
        (agent.ent_coef() - 0.01).abs() < 1e-7,
        "{}",
        agent.ent_coef()
    );
}

#[test]
fn an_anchor_holds_the_means_where_they_were() {
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    let probe: Vec<f32> = (0..64 * o)
        .map(|i| ((i * 37 % 23) as f32 - 11.0) / 8.0)
        .collect();
    // The same 300 seeded updates with no anchor, a weak one and a strong one.
    let drift = |weight: Option<f32>| {
        let mut agent = small_agent(o, a);
        let start = means(&agent, &probe, 64);
        // As a finetuning does: the means move only through the weights.
        agent.set_actor_stats_frozen(true);
        agent.set_anchor(weight);
        let (mut rng, mut batch) = (ChaCha8Rng::seed_from_u64(5), Batch::default());
        for _ in 0..300 {
            buf.sample(32, &mut rng, &mut batch);
            agent.update(&batch).unwrap();
        }
        rms(&means(&agent, &probe, 64), &start)
    };
    let (free, weak, strong) = (drift(None), drift(Some(0.1)), drift(Some(100.0)));
    assert!(free > 0.05, "the critics should move a free actor: {free}");
    assert!(
        strong < 0.25 * free && strong < weak,
        "drift of the means: free {free}, weight 0.1 {weak}, weight 100 {strong}"
    );
}

#[test]
fn frozen_critic_statistics_stay_while_the_critics_train() {
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    let critics = |agent: &Agent| -> (Vec<f32>, Vec<f32>) {
        let [c0, c1] = agent.critics();
        (
            [c0.params(), c1.params()].concat(),
            [c0.stats(), c1.stats()].concat(),
        )
    };
    for frozen in [false, true] {
        let mut agent = small_agent(o, a);
        let (params, stats) = critics(&agent);
        agent.set_critic_stats_frozen(frozen);
        let (mut rng, mut batch) = (ChaCha8Rng::seed_from_u64(3), Batch::default());
        for _ in 0..50 {
            buf.sample(32, &mut rng, &mut batch);
            agent.update(&batch).unwrap();
        }
        let (params_after, stats_after) = critics(&agent);
        assert_ne!(params_after, params, "the critics train (frozen {frozen})");
        assert_eq!(
            stats_after == stats,
            frozen,
            "critic statistics (frozen {frozen})"
        );
    }
}

/// The actor's and critics' parameters, all of them, in order.
fn parameters(agent: &Agent) -> Vec<f32> {
    let mut p = agent.actor().params().to_vec();
    for c in agent.critics() {
        p.extend_from_slice(c.params());
    }
    p
}

#[test]
fn finetuning_settings_are_the_setters_in_one_value_and_their_modes_are_put_back() {
    let (o, a) = (6, 2);
    let buf = ReplayBuffer::uniform_noise(500, (o, a), 0.1, 1).unwrap();
    let settings = FinetuneSettings {
        actor_lr: 1e-4,
        critic_lr: 2e-3,
        log_std: Some(-2.0),
        ent_coef: Some(0.01),
        freeze_actor_stats: true,
        freeze_critic_stats: false,
        anchor: Some(3.0),
        actor_frozen: true,
    };
    let run = |agent: &mut Agent, updates: usize, seed: u64| {
        let (mut rng, mut batch) = (ChaCha8Rng::seed_from_u64(seed), Batch::default());
        for _ in 0..updates {
            buf.sample(32, &mut rng, &mut batch);
            agent.update(&batch).unwrap();
        }
    };
    // One by one, as the co-design learner did: a critic warm-up, the
    // actor thawed, then the modes reset by hand.
    let mut by_hand = small_agent(o, a);
    by_hand.set_learning_rates(1e-4, 2e-3);
    by_hand.set_actor_stats_frozen(true);
    by_hand.set_log_std(-2.0);
    by_hand.set_ent_coef(0.01);
    by_hand.set_anchor(Some(3.0));
    by_hand.set_actor_frozen(true);
    run(&mut by_hand, 20, 1);
    by_hand.set_actor_frozen(false);
    run(&mut by_hand, 40, 2);
    by_hand.set_actor_frozen(false);
    by_hand.set_actor_stats_frozen(false);
    by_hand.set_anchor(None);
    // As one value.
    let mut one = small_agent(o, a);
    let start = parameters(&one);
    {
        let mut lent = one.finetuning(&settings);
        assert!(lent.actor_frozen() && lent.actor_stats_frozen());
        run(&mut lent, 20, 1);
        lent.set_actor_frozen(false);
        run(&mut lent, 40, 2);
    }
    assert!(
        !one.actor_frozen() && !one.actor_stats_frozen(),
        "modes put back"
    );
    assert_ne!(parameters(&one), start, "the finetuning trained");
    assert_eq!(
        parameters(&one),
        parameters(&by_hand),
        "the same finetuning"
    );
    assert_eq!(one.ent_coef(), by_hand.ent_coef());
    // After it, both learn alike: the same learning rates kept, the same
    // modes and no anchor.
    run(&mut by_hand, 10, 3);
    run(&mut one, 10, 3);
    assert_eq!(
        parameters(&one),
        parameters(&by_hand),
        "the same agent afterwards"
    );

    // Modes set before a finetuning are what it puts back.
    one.set_critic_stats_frozen(true);
    drop(one.finetuning(&FinetuneSettings {
        freeze_critic_stats: false,
        ..settings
    }));
    assert!(
        one.critic_stats_frozen(),
        "frozen critic statistics put back"
    );
    one.set_critic_stats_frozen(false);
    one.set_actor_frozen(true);
    drop(one.finetuning(&FinetuneSettings {
        actor_frozen: false,
        freeze_actor_stats: false,
        freeze_critic_stats: false,
        anchor: None,
        ..settings
    }));
    assert!(one.actor_frozen() && !one.actor_stats_frozen());
}
