//! The fused passes' invariants: the joint forward pass against two
//! separate passes, the row- and thread-split passes against one pass,
//! Adam and the update on any thread count, and the batch independence of
//! acting. (The fused passes against candle's autograd: the unit tests of
//! `algorithm/candle/nets.rs` and `tests/backends.rs`.)

mod common;

use common::{random, random_batch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::nn::brn::BrnConfig;
use robocraft_agents::nn::{Adam, AdamConfig, Mlp, MlpCache, MlpSpec, Mode, SplitEvalCache};
use robocraft_agents::{Agent, AgentConfig, PolicyHandle, ReplayBuffer};

fn spec(batch_norm: bool) -> MlpSpec {
    MlpSpec {
        input: 7,
        hidden: vec![24, 16],
        output: 3,
        batch_norm,
    }
}

#[test]
fn joint_forward_equals_two_separate_passes_in_eval_mode() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut net = Mlp::new(spec(true), BrnConfig::default(), &mut rng);
    // Give the running statistics some history first.
    let mut cache = MlpCache::default();
    for _ in 0..5 {
        net.forward(
            &random(32 * 7, &mut rng, 3.0),
            32,
            Mode::Train,
            &mut cache,
            1,
        );
    }
    let (a, b) = (random(16 * 7, &mut rng, 1.0), random(16 * 7, &mut rng, 1.0));
    let joint: Vec<f32> = a.iter().chain(&b).copied().collect();
    let mut cj = MlpCache::default();
    net.forward_eval(&joint, 32, &mut cj, 1);
    let (mut ca, mut cb) = (MlpCache::default(), MlpCache::default());
    net.forward_eval(&a, 16, &mut ca, 1);
    net.forward_eval(&b, 16, &mut cb, 1);
    let separate: Vec<f32> = ca.output().iter().chain(cb.output()).copied().collect();
    assert_eq!(
        cj.output(),
        &separate[..],
        "eval mode: joint and separate passes differ"
    );

    // In training mode they differ: the joint pass normalises with the
    // statistics of both halves together, which is the point of CrossQ's joint pass.
    let mut n2 = net.clone();
    net.forward(&joint, 32, Mode::Train, &mut cj, 1);
    n2.forward(&a, 16, Mode::Train, &mut ca, 1);
    assert_ne!(&cj.output()[..16 * 3], ca.output());
}

/// An actor-shaped network (27 inputs, [96, 64], 10 outputs) with BRN,
/// after three training passes on random batches, so that its running
/// statistics are away from their initial values.
fn actor_sized_net(brn: BrnConfig, rng: &mut ChaCha8Rng) -> Mlp {
    let spec = MlpSpec {
        input: 27,
        hidden: vec![96, 64],
        output: 10,
        batch_norm: true,
    };
    let mut net = Mlp::new(spec, brn, rng);
    let mut cache = MlpCache::default();
    for _ in 0..3 {
        let x = random(64 * 27, rng, 2.0);
        net.forward(&x, 64, Mode::Train, &mut cache, 1);
    }
    net
}

#[test]
fn eval_pass_split_by_rows_equals_one_pass_on_any_thread_count() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let net = actor_sized_net(BrnConfig::default(), &mut rng);
    // 37 rows: blocks of unequal length on 2 and 3 threads.
    let rows = 37;
    let x = random(rows * 27, &mut rng, 2.0);
    let mut whole = MlpCache::default();
    net.forward_eval(&x, rows, &mut whole, 1);
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut split = SplitEvalCache::default();
        pool.install(|| net.forward_eval_split(&x, rows, &mut split, threads));
        assert_eq!(
            split.output(),
            whole.output(),
            "{threads} thread(s): the split pass differs from one pass"
        );
    }
}

#[test]
fn eval_pass_beside_train_pass_equals_one_after_the_other() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let brn = BrnConfig {
        warmup_steps: 2,
        ..BrnConfig::default()
    };
    let start = actor_sized_net(brn, &mut rng);
    let (eval_x, train_x) = (
        random(40 * 27, &mut rng, 2.0),
        random(33 * 27, &mut rng, 2.0),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for keep_stats in [false, true] {
        // One after the other: the eval pass first, then the train pass.
        let mut seq = start.clone();
        let (mut seq_eval, mut seq_train) = (SplitEvalCache::default(), MlpCache::default());
        seq.forward_eval_split(&eval_x, 40, &mut seq_eval, 1);
        let stats_before = seq.stats().to_vec();
        seq.forward(&train_x, 33, Mode::Train, &mut seq_train, 2);
        assert_ne!(
            seq.stats(),
            &stats_before[..],
            "the train pass moved no statistics"
        );
        if keep_stats {
            seq.stats_mut().copy_from_slice(&stats_before);
        }
        // Side by side.
        let mut both = start.clone();
        let (mut eval, mut train) = (SplitEvalCache::default(), MlpCache::default());
        let mut scratch = Vec::new();
        pool.install(|| {
            both.forward_eval_beside_train(
                (&eval_x, 40, &mut eval),
                (&train_x, 33, &mut train),
                keep_stats,
                &mut scratch,
            )
        });
        let tag = format!("keep_stats={keep_stats}");
        assert_eq!(eval.output(), seq_eval.output(), "{tag}: eval outputs");
        assert_eq!(train.output(), seq_train.output(), "{tag}: train outputs");
        assert_eq!(both.stats(), seq.stats(), "{tag}: running statistics");
        assert_eq!(both.bn_steps(), seq.bn_steps(), "{tag}: BRN clock");
        // The same backward pass from either train cache.
        let d = random(33 * 10, &mut rng, 1.0);
        let (mut g_seq, mut g_both) = (vec![0f32; seq.num_params()], vec![0f32; both.num_params()]);
        seq.backward(&mut seq_train, &d, Some(&mut g_seq), None, 1);
        both.backward(&mut train, &d, Some(&mut g_both), None, 1);
        assert_eq!(g_both, g_seq, "{tag}: gradients");
    }
}

#[test]
fn adam_steps_the_same_on_any_thread_count() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let n = 1001;
    let start = random(n, &mut rng, 1.0);
    let grads: Vec<Vec<f32>> = (0..3).map(|_| random(n, &mut rng, 1.0)).collect();
    let run = |threads: usize| {
        let mut opt = Adam::new(AdamConfig::default(), n);
        let mut p = start.clone();
        for g in &grads {
            opt.step_on(&mut p, g, threads);
        }
        (p, opt)
    };
    let (one, opt_one) = run(1);
    assert_ne!(one, start, "the steps moved nothing");
    for threads in [2, 3] {
        let (p, opt) = run(threads);
        assert_eq!(p, one, "{threads} threads: parameters differ");
        assert_eq!(opt, opt_one, "{threads} threads: moments differ");
    }
}

#[test]
fn updates_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        let mut cfg = AgentConfig::crossq();
        // Large enough to run on several threads (over a million multiply-adds per pass).
        cfg.actor_hidden = vec![256, 128];
        cfg.critic_hidden = vec![256, 128];
        cfg.threads = threads;
        let mut agent = Agent::new(cfg, 9, vec![-1.0; 3], vec![1.0; 3]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut out = Vec::new();
        for _ in 0..4 {
            out.push(agent.update(&random_batch(&mut rng, 64, 9, 3)).unwrap());
        }
        (
            out,
            agent.actor().params().to_vec(),
            agent.critics()[1].params().to_vec(),
        )
    };
    assert!(
        run(1) == run(2),
        "one and two threads give different updates"
    );
}

#[test]
fn acting_is_independent_of_the_batch() {
    let mut cfg = AgentConfig::crossq();
    cfg.threads = 1;
    let agent = Agent::new(
        cfg,
        27,
        vec![-std::f32::consts::TAU; 5],
        vec![std::f32::consts::TAU; 5],
    )
    .unwrap();
    let policy = PolicyHandle::from_agent(&agent, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let obs = random(16 * 27, &mut rng, 1.0);
    let all = policy.actions(&obs, 16, true).unwrap();
    for i in 0..16 {
        let one = policy.actions(&obs[i * 27..(i + 1) * 27], 1, true).unwrap();
        assert_eq!(
            &one[..],
            &all[i * 5..(i + 1) * 5],
            "row {i} acts differently alone and in a batch"
        );
    }
    assert!(all.iter().all(|a| a.abs() <= std::f32::consts::TAU));
    // Wrong shapes are errors, not panics.
    assert!(policy.actions(&obs[..20], 1, true).is_err());
    let _ = ReplayBuffer::new(1, 27, 5).unwrap();
}
