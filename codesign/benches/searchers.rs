//! Timing of the searchers (issue 6 targets): one ask + tell round of 10
//! candidates at d = 40 for the evolutionary searcher and CMA-ES (target
//! ≤ 1 ms), and for Bayesian optimisation holding 3000 observations at d = 40
//! (target ≤ 1 s). Also the RL searcher, for reference.
//!
//! Run with `cargo bench -p robocraft-codesign --bench searchers`.
//!
//! Means are given as wall-clock time and as the CPU time of the
//! benchmarking thread (Linux `/proc/thread-self/schedstat`), since on a
//! shared machine the wall clock also counts time spent waiting for a core.
//! That CPU clock advances in scheduler ticks, so single short rounds are
//! reported by wall clock only, as the 99th percentile (the maximum mostly
//! measures preemption by other processes).

use std::hint::black_box;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robocraft_codesign::search::test_functions::TestFunction;
use robocraft_codesign::search::{Searcher, SearcherConfig, SearcherKind, make_searcher};

const DIM: usize = 40;
const BATCH: usize = 10;

/// One ask + tell round of `BATCH` candidates on the 40-D sphere.
fn round(s: &mut dyn Searcher, f: TestFunction) {
    let xs = s.ask(BATCH).unwrap();
    let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
    s.tell(black_box(&xs), &scores).unwrap();
}

/// CPU time consumed so far by the calling thread (zero where unavailable).
fn thread_cpu() -> Duration {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .map(Duration::from_nanos)
        .unwrap_or_default()
}

/// Wall-clock and CPU time of one piece of work.
#[derive(Debug, Clone, Copy, Default)]
struct Timing {
    wall: Duration,
    cpu: Duration,
}

impl Timing {
    fn of(work: impl FnOnce()) -> Timing {
        let (wall, cpu) = (Instant::now(), thread_cpu());
        work();
        Timing {
            wall: wall.elapsed(),
            cpu: thread_cpu().saturating_sub(cpu),
        }
    }
}

/// Mean timing and 99th-percentile wall-clock time of a round over
/// `rounds` rounds, after `warmup` rounds.
fn time_rounds(s: &mut dyn Searcher, warmup: usize, rounds: usize) -> (Timing, Duration) {
    let f = TestFunction::Sphere { dim: DIM };
    for _ in 0..warmup {
        round(s, f);
    }
    let mut walls = Vec::with_capacity(rounds);
    let mut total = Timing::default();
    for _ in 0..rounds {
        let t = Timing::of(|| round(s, f));
        total.wall += t.wall;
        total.cpu += t.cpu;
        walls.push(t.wall);
    }
    let mean = Timing {
        wall: total.wall / rounds as u32,
        cpu: total.cpu / rounds as u32,
    };
    walls.sort();
    let p99 = walls[(walls.len() * 99 / 100).min(walls.len() - 1)];
    (mean, p99)
}

fn scale(unit: &str) -> f64 {
    if unit == "ms" { 1e3 } else { 1e6 }
}

/// `wall X, cpu Y` in the given unit.
fn show(t: Timing, unit: &str) -> String {
    format!(
        "wall {:8.1} {unit}, cpu {:8.1} {unit}",
        t.wall.as_secs_f64() * scale(unit),
        t.cpu.as_secs_f64() * scale(unit)
    )
}

/// A wall-clock duration in the given unit.
fn show_wall(d: Duration, unit: &str) -> String {
    format!("wall {:8.1} {unit}", d.as_secs_f64() * scale(unit))
}

fn main() {
    let config = SearcherConfig::default();
    println!("searcher benchmarks: one ask + tell round of {BATCH} candidates at d = {DIM}");

    for kind in [SearcherKind::EVO, SearcherKind::CMAES] {
        let mut s = make_searcher(kind, DIM, 1, &config).unwrap();
        let (mean, p99) = time_rounds(s.as_mut(), 200, 5000);
        println!(
            "{kind:>5}: mean {} per round; p99 round {} (5000 rounds; target ≤ 1000 µs)",
            show(mean, "µs"),
            show_wall(p99, "µs")
        );
    }

    // BO holding 3000 observations: told at once (untimed set-up), then rounds.
    let mut s = make_searcher(SearcherKind::BO, DIM, 1, &config).unwrap();
    let f = TestFunction::Sphere { dim: DIM };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let xs: Vec<Vec<f64>> = (0..3000)
        .map(|_| (0..DIM).map(|_| rng.random::<f64>()).collect())
        .collect();
    let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
    let t = Timing::of(|| s.tell(&xs, &scores).unwrap());
    println!(
        "   bo: set-up, telling 3000 observations (one row append each): {}",
        show(t, "ms")
    );
    // The warm-up round is the tail of the random initial design.
    let (mean, p99) = time_rounds(s.as_mut(), 1, 5);
    println!(
        "   bo: mean {} per round; p99 round {} (3010..3060 observations, 5 rounds; target ≤ 1000 ms)",
        show(mean, "ms"),
        show_wall(p99, "ms")
    );
    let state = s.state().unwrap();
    let t = Timing::of(|| {
        black_box(state.restore().unwrap());
    });
    println!(
        "   bo: restoring from state at 3060 observations (factor rebuilt): {}",
        show(t, "ms")
    );

    let mut s = make_searcher(SearcherKind::RL, DIM, 1, &config).unwrap();
    let (mean, p99) = time_rounds(s.as_mut(), 10, 100);
    println!(
        "   rl: mean {} per round; p99 round {} (100 rounds, {} updates per round)",
        show(mean, "ms"),
        show_wall(p99, "ms"),
        BATCH
            * config
                .typed::<robocraft_codesign::search::RlConfig>(SearcherKind::RL)
                .unwrap()
                .updates_per_observation
    );
}
