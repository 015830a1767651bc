//! Design-space benchmark: applying a point and compiling it, per robot, and
//! the cost of a reset on a cached morphology against a plain reset.
//!
//! `cargo bench -p robocraft-env --bench design_space` (robots: every one
//! that resolves, or those named in `$ROBOCRAFT_BENCH_ROBOTS`, comma-separated).
//! Targets (issue 5): apply + compile ≤ 20 ms on a bundled robot; a reset on
//! a cached morphology no slower than a plain reset.

use std::sync::Arc;
use std::time::{Duration, Instant};

use robocraft_env::fall_recovery::{FallId, FallRecoveryConfig, FallRecoveryEnv, FallResetOptions};
use robocraft_env::morphology::{DesignSpace, MorphologyCache};
use robocraft_env::{CompiledRobot, Env, robots};

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Mean and minimum of a set of durations, in ms.
fn summary(t: &[Duration]) -> (f64, f64) {
    let mean = t.iter().map(|d| ms(*d)).sum::<f64>() / t.len() as f64;
    let min = t.iter().map(|d| ms(*d)).fold(f64::INFINITY, f64::min);
    (mean, min)
}

/// Points spread over the box, reproducibly (a simple LCG: no extra crate).
fn points(space: &DesignSpace, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            let u: Vec<f64> = (0..space.dim())
                .map(|_| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (s >> 11) as f64 / (1u64 << 53) as f64
                })
                .collect();
            space.from_unit(&u).unwrap()
        })
        .collect()
}

fn bench_apply_compile(name: &str, robot: &Arc<CompiledRobot>) -> Arc<DesignSpace> {
    let space = Arc::new(DesignSpace::for_robot(robot).unwrap());
    let n = if robot.model.ffi().nmesh > 0 { 4 } else { 20 };
    // One warm-up (file cache, MuJoCo's first-use costs).
    space.compile(&space.initial()).unwrap();
    let (mut apply, mut total) = (Vec::new(), Vec::new());
    for p in points(&space, n, 7) {
        let t = Instant::now();
        let spec = space.spec_for(&p).unwrap();
        apply.push(t.elapsed());
        drop(spec);
        let t = Instant::now();
        space.compile(&p).unwrap();
        total.push(t.elapsed());
    }
    let (a_mean, a_min) = summary(&apply);
    let (t_mean, t_min) = summary(&total);
    println!(
        "{name:<14} {:>3} params  load+apply {a_mean:7.2} ms (min {a_min:6.2})   load+apply+compile {t_mean:8.2} ms (min {t_min:7.2})   [{n} points]",
        space.dim()
    );
    space
}

fn bench_reset(name: &str, robot: &Arc<CompiledRobot>, space: &Arc<DesignSpace>) {
    let mut config = FallRecoveryConfig::default();
    config.falls.pool_size = 4;
    let cache = MorphologyCache::new(space.clone());
    let point = points(space, 1, 11).remove(0);
    let fall = |i: u64| {
        Some(FallId {
            seed: 0,
            index: i % 4,
        })
    };
    let plain = |i: u64| FallResetOptions {
        robot: None,
        fall: fall(i),
        ..Default::default()
    };
    // The first reset on a new morphology compiles it and settles its fall.
    let mut cached_env = FallRecoveryEnv::new(vec![robot.clone()], config.clone()).unwrap();
    let t = Instant::now();
    cached_env
        .reset(
            Some(0),
            Some(&FallResetOptions::on(
                cache.get_or_compile(&point).unwrap(),
                fall(0),
            )),
        )
        .unwrap();
    let first = t.elapsed();
    // A plain env whose pool is that same morphology: the same model and the
    // same falls, so the two differ only by going through the cache.
    let morph = cache.get_or_compile(&point).unwrap();
    let mut plain_env = FallRecoveryEnv::new(vec![morph], config).unwrap();
    for i in 0..4 {
        plain_env.reset(Some(i), Some(&plain(i))).unwrap();
        cached_env
            .reset(
                Some(i),
                Some(&FallResetOptions::on(
                    cache.get_or_compile(&point).unwrap(),
                    fall(i),
                )),
            )
            .unwrap();
    }
    let (blocks, per_block) = (10u64, 50u64);
    let (mut t_plain, mut t_cached) = (Duration::ZERO, Duration::ZERO);
    // Interleaved blocks, so that both see the same machine load.
    for b in 0..blocks {
        let t = Instant::now();
        for i in 0..per_block {
            plain_env
                .reset(Some(b * per_block + i), Some(&plain(i)))
                .unwrap();
        }
        t_plain += t.elapsed();
        let t = Instant::now();
        for i in 0..per_block {
            let options = FallResetOptions::on(cache.get_or_compile(&point).unwrap(), fall(i));
            cached_env
                .reset(Some(b * per_block + i), Some(&options))
                .unwrap();
        }
        t_cached += t.elapsed();
    }
    // Switching between two morphologies every episode copies a model each time.
    let other = points(space, 2, 13).remove(1);
    cache.get_or_compile(&other).unwrap();
    let rounds = 100u64;
    let t = Instant::now();
    for i in 0..rounds {
        let p = if i % 2 == 0 { &point } else { &other };
        cached_env
            .reset(
                Some(i),
                Some(&FallResetOptions::on(
                    cache.get_or_compile(p).unwrap(),
                    fall(i),
                )),
            )
            .unwrap();
    }
    let switching = t.elapsed();
    let n = (blocks * per_block) as f64;
    println!(
        "{name:<14} reset: plain {:7.1} µs   cached morphology {:7.1} µs   alternating two morphologies {:7.1} µs   first on a new morphology {:7.1} ms   (compiles: {})",
        t_plain.as_secs_f64() * 1e6 / n,
        t_cached.as_secs_f64() * 1e6 / n,
        switching.as_secs_f64() * 1e6 / rounds as f64,
        ms(first),
        cache.stats().compiles
    );
}

fn main() {
    let names: Vec<String> = match std::env::var("ROBOCRAFT_BENCH_ROBOTS") {
        Ok(list) => list
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect(),
        Err(_) => robots::available()
            .into_iter()
            .filter(|n| n != "uhg:bez2")
            .collect(),
    };
    if names.is_empty() {
        println!(
            "no robots resolve here (no bundled robots, no reference folder): nothing to measure"
        );
        return;
    }
    println!("design space: apply + compile per point (target <= 20 ms on a bundled robot)");
    let mut spaces = Vec::new();
    for name in &names {
        let robot = robots::compile(name).unwrap();
        let space = bench_apply_compile(name, &robot);
        spaces.push((name, robot, space));
    }
    println!("\nreset on a cached morphology vs a plain reset (target: cached no slower)");
    for (name, robot, space) in &spaces {
        bench_reset(name, robot, space);
    }
}
