//! In-process A/B of the learner: CrossQ updates of the `agents` crate at a
//! base commit (`agents_base`) and of the work tree, cycle by cycle (see
//! README.md). Each agent runs on its own two-thread pool, which sleeps
//! while the other agent's cycle runs.
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// A CrossQ agent at the paper's width, 2 threads, from either crate.
macro_rules! make {
    ($k:ident) => {{
        let mut cfg = $k::AgentConfig::for_algorithm($k::Algorithm::CrossQ);
        cfg.actor_hidden = vec![512, 512, 256];
        cfg.critic_hidden = vec![512, 512, 256];
        cfg.batch_size = 256;
        cfg.threads = 2;
        $k::Agent::new(cfg, 27, vec![-1.0; 5], vec![1.0; 5]).unwrap()
    }};
}

/// One policy-delay cycle (3 updates) of `agent` on batches from `buf`;
/// its wall time in seconds.
macro_rules! cycle {
    ($agent:ident, $buf:ident, $rng:ident, $batch:ident) => {{
        let t = Instant::now();
        for _ in 0..3 {
            $buf.sample(256, &mut $rng, &mut $batch);
            $agent.update(&$batch).unwrap();
        }
        t.elapsed().as_secs_f64()
    }};
}

/// The actor's and both critics' parameters of `agent`, one after the other.
macro_rules! params {
    ($agent:ident) => {{
        let mut p = $agent.actor().params().to_vec();
        for c in $agent.critics() {
            p.extend_from_slice(c.params());
        }
        p
    }};
}

fn main() {
    use agents_base as base;
    use robocraft_agents as new;
    let secs: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let mut a = make!(base);
    let mut b = make!(new);
    let bufa = base::ReplayBuffer::uniform_noise(20_000, (27, 5), 0.01, 0).unwrap();
    let bufb = new::ReplayBuffer::uniform_noise(20_000, (27, 5), 0.01, 0).unwrap();
    let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
    let (mut ba, mut bb) = (base::Batch::default(), new::Batch::default());
    let mut cyc_a = || cycle!(a, bufa, ra, ba);
    let mut cyc_b = || cycle!(b, bufb, rb, bb);
    for _ in 0..4 {
        cyc_a();
        cyc_b();
    }
    let start = Instant::now();
    let mut ratios = Vec::new();
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    let mut k = 0;
    while ratios.len() < 10 || start.elapsed().as_secs_f64() < secs {
        // ABBA order, so that a drift in speed hits both alike.
        let (x, y) = if k % 2 == 0 {
            let x = cyc_a();
            let y = cyc_b();
            (x, y)
        } else {
            let y = cyc_b();
            let x = cyc_a();
            (x, y)
        };
        ta.push(x);
        tb.push(y);
        // Above 1: the work tree's cycle was the quicker.
        ratios.push(x / y);
        k += 1;
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let q = |v: &Vec<f64>, f: f64| v[((v.len() - 1) as f64 * f) as usize];
    let mr = med(&mut ratios);
    let (qa, qb) = (q(&ratios, 0.25), q(&ratios, 0.75));
    let (ma, mb) = (med(&mut ta), med(&mut tb));
    let fa = ta[..ta.len() / 5].iter().sum::<f64>() / (ta.len() / 5) as f64;
    let fb = tb[..tb.len() / 5].iter().sum::<f64>() / (tb.len() / 5) as f64;
    println!(
        "{} cycle pairs: speed-up new/base median {:.3} (quartiles {:.3}-{:.3}); new faster in {} of {}",
        ratios.len(),
        mr,
        qa,
        qb,
        ratios.iter().filter(|r| **r > 1.0).count(),
        ratios.len()
    );
    println!(
        "  median cycle: base {:.1} ms, new {:.1} ms (ratio {:.3}); fastest fifth: base {:.1} ms, new {:.1} ms (ratio {:.3})",
        ma * 1e3,
        mb * 1e3,
        ma / mb,
        fa * 1e3,
        fb * 1e3,
        fa / fb
    );
    // Both agents saw the same batches, so a change that keeps the numerics
    // leaves their parameters equal bit for bit.
    let (pa, pb) = (params!(a), params!(b));
    let differ = pa.iter().zip(&pb).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
    let max = pa.iter().zip(&pb).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    if pa.len() == pb.len() && differ == 0 {
        println!("  parameters after {} updates each: bit-identical", 3 * (4 + ratios.len()));
    } else {
        println!(
            "  parameters after {} updates each: {differ} of {} differ (largest difference {max:e})",
            3 * (4 + ratios.len()),
            pa.len().max(pb.len())
        );
    }
}
