//! Checkpoint averaging: every network's parameters and running statistics
//! are the element-wise mean, the newest checkpoint's counters are kept,
//! and checkpoints that cannot be averaged (too few, other networks or
//! action bounds, missing) give clear errors.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robocraft_agents::run as checkpoint;
use robocraft_agents::run::average_checkpoints;
use robocraft_agents::{Agent, AgentConfig, Algorithm, Batch, ReplayBuffer};

fn config(algorithm: Algorithm, hidden: usize) -> AgentConfig {
    let mut c = AgentConfig::for_algorithm(algorithm);
    c.actor_hidden = vec![hidden, hidden];
    c.critic_hidden = vec![hidden, hidden];
    c.batch_size = 16;
    c.threads = 1;
    c.brn.warmup_steps = 2;
    c.brn.ramp_steps = 2;
    c
}

fn buffer(o: usize, a: usize) -> ReplayBuffer {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut buf = ReplayBuffer::new(200, o, a).unwrap();
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    for _ in 0..200 {
        let (ob, ac, nb, r) = (v(o), v(a), v(o), v(1)[0]);
        buf.push(&ob, &ac, r, &nb, false).unwrap();
    }
    buf
}

/// Each network's parameters and statistics, in the order the agent lists them.
fn tensors(agent: &Agent) -> Vec<Vec<f32>> {
    let mut nets = vec![agent.actor()];
    nets.extend(agent.critics());
    nets.extend(agent.targets().into_iter().flatten());
    nets.iter()
        .flat_map(|n| [n.params().to_vec(), n.stats().to_vec()])
        .collect()
}

/// Three checkpoints of one agent, 5 updates apart.
fn three_checkpoints(algorithm: Algorithm, root: &std::path::Path) -> (Vec<PathBuf>, Vec<Agent>) {
    let (o, a) = (5, 2);
    let buf = buffer(o, a);
    let mut agent = Agent::new(config(algorithm, 8), o, vec![-1.0; a], vec![1.0; a]).unwrap();
    let (mut rng, mut batch) = (ChaCha8Rng::seed_from_u64(1), Batch::default());
    let mut dirs = Vec::new();
    for k in 0..3 {
        for _ in 0..5 {
            buf.sample(16, &mut rng, &mut batch);
            agent.update(&batch).unwrap();
        }
        let dir = root.join(format!("c{k}"));
        checkpoint::save_agent(&agent, &dir).unwrap();
        dirs.push(dir);
    }
    let loaded = dirs
        .iter()
        .map(|d| checkpoint::load_agent(d, None).unwrap())
        .collect();
    (dirs, loaded)
}

#[test]
fn every_network_is_the_element_wise_mean() {
    for algorithm in [Algorithm::CrossQ, Algorithm::Sac] {
        let dir = tempfile::tempdir().unwrap();
        let (dirs, agents) = three_checkpoints(algorithm, dir.path());
        let mean = average_checkpoints(&dirs).unwrap();
        let parts: Vec<_> = agents.iter().map(tensors).collect();
        let got = tensors(&mean);
        assert_eq!(got.len(), parts[0].len(), "{algorithm}");
        let mut moved = 0;
        for (t, mean_t) in got.iter().enumerate() {
            for (i, &m) in mean_t.iter().enumerate() {
                let want = (parts.iter().map(|p| f64::from(p[t][i])).sum::<f64>() / 3.0) as f32;
                assert_eq!(m.to_bits(), want.to_bits(), "{algorithm}: tensor {t}[{i}]");
                moved += usize::from(m != parts[2][t][i]);
            }
        }
        assert!(
            moved > 0,
            "{algorithm}: the mean equals the newest checkpoint"
        );
        // The newest checkpoint's counters and α are kept, and the mean acts.
        assert_eq!(mean.n_updates(), agents[2].n_updates());
        assert_eq!(mean.ent_coef(), agents[2].ent_coef());
        let act = mean.act(&[0.1; 5], 1, true).unwrap();
        assert!(
            act.iter().all(|x| x.is_finite() && x.abs() <= 1.0),
            "{act:?}"
        );
        // Saved and loaded back, it is the same agent.
        let out = dir.path().join("mean");
        checkpoint::save_agent(&mean, &out).unwrap();
        assert_eq!(tensors(&checkpoint::load_agent(&out, None).unwrap()), got);
        // A checkpoint averaged with itself is itself, bit for bit.
        let same = average_checkpoints(&[dirs[1].clone(), dirs[1].clone()]).unwrap();
        assert_eq!(tensors(&same), parts[1], "{algorithm}");
    }
}

#[test]
fn checkpoints_that_cannot_be_averaged_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (dirs, _) = three_checkpoints(Algorithm::CrossQ, dir.path());
    let e = average_checkpoints(&dirs[..1]).err().unwrap().to_string();
    assert!(e.contains("at least two"), "{e}");
    let wider = Agent::new(
        config(Algorithm::CrossQ, 12),
        5,
        vec![-1.0; 2],
        vec![1.0; 2],
    )
    .unwrap();
    let other = dir.path().join("wider");
    checkpoint::save_agent(&wider, &other).unwrap();
    let e = average_checkpoints(&[dirs[0].clone(), other.clone()])
        .err()
        .unwrap()
        .to_string();
    // The newest checkpoint sets the networks; the odd one out is named with both.
    assert!(
        e.contains("c0/agent.json")
            && e.contains("wider")
            && e.contains("[8, 8]")
            && e.contains("[12, 12]")
            && e.contains("same networks"),
        "{e}"
    );
    // Same networks, other action bounds.
    let bounds = Agent::new(config(Algorithm::CrossQ, 8), 5, vec![-2.0; 2], vec![2.0; 2]).unwrap();
    let other = dir.path().join("bounds");
    checkpoint::save_agent(&bounds, &other).unwrap();
    let e = average_checkpoints(&[dirs[0].clone(), other])
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("[-2.0, -2.0]") && e.contains("same networks"),
        "{e}"
    );
    let e = average_checkpoints(&[dirs[0].clone(), dir.path().join("missing")])
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("missing") && e.contains("not found"), "{e}");
}

#[test]
fn refreshed_statistics_follow_the_replayed_observations() {
    use robocraft_agents::run::refresh_actor_statistics;
    let (o, a) = (5, 2);
    // Observations with per-component means 0, 1, ..., 4 and variance 4/3 (uniform ±2).
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut buf = ReplayBuffer::new(2000, o, a).unwrap();
    for _ in 0..2000 {
        let ob: Vec<f32> = (0..o)
            .map(|k| k as f32 + rng.random_range(-2.0..2.0))
            .collect();
        buf.push(&ob, &[0.0; 2], 0.0, &ob, false).unwrap();
    }
    // Minibatches of 256 keep the running estimates' noise and bias small.
    let mut c = config(Algorithm::CrossQ, 8);
    c.batch_size = 256;
    let mut agent = Agent::new(c, o, vec![-1.0; a], vec![1.0; a]).unwrap();
    let (params, clock) = (agent.actor().params().to_vec(), agent.actor().bn_steps());
    let slot = |agent: &Agent, name: &str| -> Vec<f32> {
        let s = agent
            .actor()
            .stat_slots()
            .iter()
            .find(|s| s.name == name)
            .unwrap()
            .clone();
        agent.actor().stats()[s.range()].to_vec()
    };
    assert!(
        slot(&agent, "bn_in.mean").iter().all(|&m| m == 0.0),
        "fresh statistics"
    );
    refresh_actor_statistics(&mut agent, &buf, 1000, 0).unwrap();
    let (mean, var) = (slot(&agent, "bn_in.mean"), slot(&agent, "bn_in.var"));
    for k in 0..o {
        assert!(
            (mean[k] - k as f32).abs() < 0.1,
            "input mean {k}: {}",
            mean[k]
        );
        assert!(
            (var[k] - 4.0 / 3.0).abs() < 0.15,
            "input variance {k}: {}",
            var[k]
        );
    }
    assert_eq!(agent.actor().params(), &params[..], "parameters unchanged");
    assert_eq!(agent.actor().bn_steps(), clock, "BRN clock unchanged");
    // SAC has no statistics to refresh; bad buffers are clear errors.
    let mut sac = Agent::new(config(Algorithm::Sac, 8), o, vec![-1.0; a], vec![1.0; a]).unwrap();
    let before = sac.actor().params().to_vec();
    refresh_actor_statistics(&mut sac, &buf, 10, 0).unwrap();
    assert_eq!(sac.actor().params(), &before[..]);
    let empty = ReplayBuffer::new(10, o, a).unwrap();
    let e = refresh_actor_statistics(&mut agent, &empty, 10, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("non-empty"), "{e}");
    let wrong = ReplayBuffer::new(10, o + 1, a).unwrap();
    let mut wrong_filled = wrong;
    wrong_filled
        .push(&[0.0; 6], &[0.0; 2], 0.0, &[0.0; 6], false)
        .unwrap();
    let e = refresh_actor_statistics(&mut agent, &wrong_filled, 10, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("6 observations") && e.contains("takes 5"), "{e}");
}
