//! `robocraft bench learner`'s profile of an update, on small networks: the
//! steps it times must account for every matrix product the update makes,
//! and for nearly all of its wall time.

use robocraft_agents::run::bench::{BenchOptions, learner_bench};

#[test]
fn the_update_steps_account_for_its_products_and_its_time() {
    let opts = BenchOptions {
        threads: 2,
        seconds: 0.05,
        candle: false,
        candle_device: robocraft_agents::DeviceKind::Cpu,
        hidden: vec![64, 64],
        batch_size: 32,
        obs_dim: 7,
        act_dim: 2,
        act_rows: 4,
    };
    let bench = learner_bench(&opts).unwrap();
    let steps: Vec<&str> = bench.phases.iter().map(|p| p.phase.as_str()).collect();
    assert_eq!(
        steps,
        [
            "next actions (actor, eval)",
            "critics forward (train)",
            "critics backward + Adam",
            "actor forward (train)",
            "critics forward (eval)",
            "critics backward to actions",
            "actor backward + Adam",
        ],
        "every step of a CrossQ update, in the order it runs"
    );
    // Every product runs inside a step: the steps' work is the products'.
    let in_steps: f64 = bench.phases.iter().map(|p| p.gflop_per_update).sum();
    let products = bench.profiled_gflop_per_update();
    assert!(
        (in_steps - products).abs() <= 1e-9 * products.max(1e-12) + 1e-15,
        "steps {in_steps} GFLOP, products {products} GFLOP per update"
    );
    assert!(products > 0.0);
    // The steps run one after another inside the update.
    let steps_ms: f64 = bench.phases.iter().map(|p| p.ms_per_update).sum();
    let update_ms = bench.profiled_update_s * 1e3;
    assert!(
        steps_ms <= update_ms && steps_ms >= 0.5 * update_ms,
        "steps {steps_ms} ms of a {update_ms} ms update"
    );
    assert!(bench.phases.iter().all(|p| p.ms_per_update > 0.0));
    assert!(bench.to_string().contains("critics backward + Adam"));
}
