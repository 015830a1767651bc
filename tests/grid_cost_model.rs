//! The grid's cost model times the learner at the networks of the π0 the
//! grid finetunes: `grid --dry-run` on a grid naming a small policy
//! measures and prints that policy's widths and minibatch, keeps them in
//! `rates.json`, and measures again when the rates there are for other
//! networks.

mod common;

use std::path::Path;
use std::process::Command;

fn dry_run(grid: &Path, out: &Path) -> String {
    let o = common::succeeded(
        Command::new(common::exe())
            .args(["grid"])
            .arg(grid)
            .arg("--out")
            .arg(out)
            .arg("--dry-run")
            .output()
            .unwrap(),
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read_rates(rates: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(rates).unwrap()).unwrap()
}

/// Sets `rates.json`'s `key` to `value` (a stand-in for rates kept from another run).
fn set_rate(rates: &Path, key: &str, value: serde_json::Value) {
    let mut r = read_rates(rates);
    r[key] = value;
    std::fs::write(rates, serde_json::to_string(&r).unwrap()).unwrap();
}

#[test]
fn the_cost_model_times_the_learner_at_the_grid_policys_networks() {
    let Some(dir) = common::tempdir_for("bez1") else {
        return;
    };
    let policy = common::small_policy(dir.path(), "pi0", 0);
    let grid = dir.path().join("grid.toml");
    std::fs::write(
        &grid,
        format!(
            "preset = \"paper\"\nrobots = [\"bez1\"]\nsearchers = [\"evo\"]\nfinetune = [true]\nseeds = [0]\npolicy = \"{}\"\n",
            policy.display()
        ),
    )
    .unwrap();
    let out = dir.path().join("grid");
    let text = dry_run(&grid, &out);
    assert!(
        text.contains("CrossQ update ([64, 64], batch 64)"),
        "the learner line does not name the policy's networks:\n{text}"
    );
    let rates = out.join("rates.json");
    let learner = read_rates(&rates)["learner"].clone();
    assert_eq!(learner["hidden"], serde_json::json!([64, 64]), "{learner}");
    assert_eq!(learner["batch_size"], 64, "{learner}");

    // Rates kept for other networks (here the paper's) are not reused.
    set_rate(
        &rates,
        "learner",
        serde_json::json!({"hidden": [512, 512, 256], "batch_size": 256}),
    );
    set_rate(&rates, "update_1_s", serde_json::json!(123.0));
    let again = dry_run(&grid, &out);
    assert!(
        again.contains("CrossQ update ([64, 64], batch 64)"),
        "{again}"
    );
    let r2 = read_rates(&rates);
    assert_eq!(r2["learner"]["hidden"], serde_json::json!([64, 64]));
    assert_ne!(
        r2["update_1_s"],
        serde_json::json!(123.0),
        "stale rates reused"
    );

    // Rates for the same networks are reused as they are.
    set_rate(&rates, "update_1_s", serde_json::json!(0.5));
    let reused = dry_run(&grid, &out);
    assert!(
        reused.contains("CrossQ update ([64, 64], batch 64) 500.0 ms on 1 thread"),
        "{reused}"
    );
}
