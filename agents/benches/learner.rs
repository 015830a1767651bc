//! `cargo bench -p robocraft-agents`: the learner figures of
//! `robocraft bench learner` (see `robocraft_agents::bench`).
//! Set `BENCH_SECONDS` to change the time per learner and round
//! (default 3), `BENCH_THREADS` the thread count (default: every core),
//! `BENCH_CANDLE=0` to skip the slow candle reference.

fn main() {
    let env = |k: &str| std::env::var(k).ok();
    let opts = robocraft_agents::bench::BenchOptions {
        seconds: env("BENCH_SECONDS")
            .and_then(|s| s.parse().ok())
            .unwrap_or(3.0),
        threads: env("BENCH_THREADS")
            .and_then(|s| s.parse().ok())
            .unwrap_or(0),
        candle: env("BENCH_CANDLE").map(|s| s != "0").unwrap_or(true),
        ..Default::default()
    };
    match robocraft_agents::bench::learner_bench(&opts) {
        Ok(r) => print!("{r}"),
        Err(e) => {
            eprintln!("learner benchmark failed: {e}");
            std::process::exit(1);
        }
    }
}
