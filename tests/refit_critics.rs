//! `robocraft refit-critics`: the distilled π0's critics
//! (`assets/policy_distilled`, the shipped policy before the one trained from
//! scratch), fitted under α = 1 and a σ that was never trained, are refitted to the exploration
//! the co-design presets finetune with; its actor acts as before, and bad
//! input is a clear error that writes nothing.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{eval_figures, exe, small_policy, succeeded, text};

fn refit(args: &[&str], checkpoint: &Path, out: &Path) -> Output {
    Command::new(exe())
        .arg("refit-critics")
        .arg(checkpoint)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn distilled_critics_move_towards_the_soft_values_and_the_actor_acts_as_before() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let distilled = robocraft_env::robots::assets_dir().join("policy_distilled");
    let out = tmp.path().join("refit");
    let args = [
        "--robots", "bez1", "--steps", "2000", "--envs", "4", "--seed", "3",
    ];
    let run = succeeded(refit(&args, &distilled, &out));
    let said = text(&run);
    assert!(
        said.contains("log σ -2") && said.contains("α 0.01"),
        "{said}"
    );

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("refit.json")).unwrap()).unwrap();
    let curve = summary["curve"].as_array().unwrap();
    assert!(curve.len() >= 5, "{summary}");
    let at = |p: &serde_json::Value, key: &str| p[key].as_f64().unwrap();
    let (first, last) = (&curve[0], &curve[curve.len() - 1]);
    // bez1's rewards are below 1.2 a step: with γ = 0.99 and α = 0.01 no
    // soft value is above 1.2 / 0.01 = 120, and none is far below 0. The
    // distilled π0's critics start far below it (they value α = 1's entropy
    // bonus, about −500 here); the refit must carry them towards it.
    assert!(
        at(first, "mean_q") < -200.0,
        "the distilled critics' first mean Q: {summary}"
    );
    assert!(
        at(last, "mean_q") > at(first, "mean_q") + 150.0
            && at(last, "critic_loss") < at(first, "critic_loss") / 5.0,
        "the critics did not move towards the policy's values: {summary}"
    );

    // The actor is untouched: the same deterministic figures.
    assert_eq!(eval_figures(&distilled), eval_figures(&out));
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let policy = small_policy(tmp.path(), "p", 1);
    let out = tmp.path().join("out");
    let cases: [(&[&str], &Path, &str); 4] = [
        (&["--steps", "0"], &out, "--steps 0: must be in 1..="),
        (
            &["--explore-log-std", "5"],
            &out,
            "--explore-log-std 5: must be",
        ),
        (&["--robots", "no_such_robot"], &out, "no_such_robot"),
        (&[], &policy, "is the same path as the checkpoint"),
    ];
    for (args, to, expected) in cases {
        let o = refit(args, &policy, to);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(expected), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "finished work").unwrap();
    let o = refit(&["--steps", "8"], &policy, &out);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--force"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "finished work"
    );
}
