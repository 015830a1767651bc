//! End to end: `robocraft select` ranks candidates on held-out fall sets.
//! Its pooled figures must equal what `robocraft eval --baselines` reports
//! for each set on its own, weighted by the sets' episode counts, its
//! order must follow the rule, and bad input must fail before any
//! evaluation, naming the problem.

mod common;

use std::process::Command;

use common::{exe, small_policy};

const ROBOT: &str = "bez1";
const SECONDS: &str = "1.5";

fn run(args: &[&str]) -> std::process::Output {
    Command::new(exe()).args(args).output().unwrap()
}

fn stdout_of(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "robocraft {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `(policy, random)` mean returns and the policy's success share from
/// `robocraft eval --baselines`' report.
fn eval_figures(policy: &str, seed: &str, episodes: &str) -> (f64, f64, f64) {
    let out = stdout_of(&[
        "eval",
        "--policy",
        policy,
        "--robot",
        ROBOT,
        "--episodes",
        episodes,
        "--seed",
        seed,
        "--episode-seconds",
        SECONDS,
        "--envs",
        "2",
        "--baselines",
    ]);
    let field = |key: &str| -> Vec<f64> {
        out.lines()
            .filter_map(|l| l.trim().strip_prefix(key))
            .map(|rest| rest.split_whitespace().next().unwrap().parse().unwrap())
            .collect()
    };
    let returns = field("mean return");
    let success = field("get-up success");
    (returns[0], returns[1], success[0] / 100.0)
}

/// The ranking table's rows: (candidate, robots at target, get-ups, worst ratio, bez1 return).
fn rows(table: &str) -> Vec<(String, usize, usize, f64, f64)> {
    table
        .lines()
        .filter(|l| l.starts_with('|') && l.contains('`'))
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let ret = cells[6].split('/').next().unwrap().trim();
            (
                cells[2].trim_matches('`').to_string(),
                cells[3].parse().unwrap(),
                cells[4].parse().unwrap(),
                cells[5].trim_end_matches('×').parse().unwrap(),
                ret.parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn select_pools_the_sets_like_eval_and_ranks_by_the_rule() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    let a = small_policy(tmp.path(), "a", 1);
    let b = small_policy(tmp.path(), "b", 2);
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let md = tmp.path().join("ranking.md");
    let out = stdout_of(&[
        "select",
        a,
        b,
        "--sets",
        "5:3,6:2",
        "--robot",
        ROBOT,
        "--episode-seconds",
        SECONDS,
        "--envs",
        "2",
        "--target",
        "1.0",
        "--markdown",
        md.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(&md).unwrap();
    assert!(
        out.contains(&table),
        "the printed and written tables differ"
    );
    assert!(
        table.contains("Command: `robocraft select "),
        "the table does not record its command:\n{table}"
    );
    let ranked = rows(&table);
    assert_eq!(ranked.len(), 2, "{table}");

    for (name, at_target, get_ups, worst, ret) in &ranked {
        let (p5, r5, s5) = eval_figures(name, "5", "3");
        let (p6, r6, s6) = eval_figures(name, "6", "2");
        let pooled = (3.0 * p5 + 2.0 * p6) / 5.0;
        let random = (3.0 * r5 + 2.0 * r6) / 5.0;
        assert!(
            (ret - pooled).abs() < 0.011,
            "{name}: select's return {ret}, eval's pooled {pooled}"
        );
        assert!(
            (worst - pooled / random).abs() < 0.01 * worst + 0.006,
            "{name}: ratio {worst} vs {}",
            pooled / random
        );
        assert_eq!(*at_target, usize::from(pooled / random >= 1.0), "{name}");
        assert_eq!(
            *get_ups,
            ((3.0 * s5).round() + (2.0 * s6).round()) as usize,
            "{name}"
        );
        assert!(
            table.contains(&format!("| {random:.2} |")),
            "random baseline {random:.2} missing:\n{table}"
        );
    }
    let key = |r: &(String, usize, usize, f64, f64)| (r.1, r.2, r.3);
    let (first, second) = (key(&ranked[0]), key(&ranked[1]));
    assert!(
        first.0 > second.0
            || (first.0 == second.0
                && (first.1 > second.1 || (first.1 == second.1 && first.2 >= second.2))),
        "ranked out of order: {first:?} before {second:?}"
    );
}

#[test]
fn bad_input_fails_before_evaluating_and_names_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let a = small_policy(tmp.path(), "a", 1);
    let a = a.to_str().unwrap();
    let missing = tmp.path().join("nowhere");
    let missing = missing.to_str().unwrap();
    for (args, expect) in [
        (vec!["select", a, "--sets", "99"], "fall set '99'"),
        (vec!["select", a, "--sets", "99:0"], "at least 1"),
        (vec!["select", a, missing], "nowhere"),
        (vec!["select", a, "--target", "0"], "--target"),
        (
            vec!["select", a, "--robot", "no_such_robot"],
            "no_such_robot",
        ),
    ] {
        let out = run(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(
            !String::from_utf8_lossy(&out.stdout).contains(" on "),
            "{args:?} evaluated before failing"
        );
    }
}
