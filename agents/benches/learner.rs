//! `cargo bench -p robocraft-agents`: the learner figures of
//! `robocraft bench learner` (see `robocraft_agents::run::bench`).
//! Set `BENCH_SECONDS` to change the time per learner and round
//! (default 3), `BENCH_THREADS` the thread count (default: every core),
//! `BENCH_CANDLE=0` to skip the slow candle reference.
//!
//! Run by `cargo test --all-targets` (which does not pass `--bench`), it
//! does a smoke run on small networks instead, in well under a second.

fn main() {
    let env = |k: &str| std::env::var(k).ok();
    let full = std::env::args().any(|a| a == "--bench");
    let mut opts = robocraft_agents::run::bench::BenchOptions {
        seconds: env("BENCH_SECONDS")
            .and_then(|s| s.parse().ok())
            .unwrap_or(3.0),
        threads: env("BENCH_THREADS")
            .and_then(|s| s.parse().ok())
            .unwrap_or(0),
        candle: env("BENCH_CANDLE").map(|s| s != "0").unwrap_or(true),
        ..Default::default()
    };
    if !full {
        opts.seconds = 0.02;
        opts.hidden = vec![32, 32];
        opts.batch_size = 32;
    }
    match robocraft_agents::run::bench::learner_bench(&opts) {
        Ok(r) => print!("{r}"),
        Err(e) => {
            eprintln!("learner benchmark failed: {e}");
            std::process::exit(1);
        }
    }
}
