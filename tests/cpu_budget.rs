//! `robocraft train --cpu-budget MINUTES`: a run stops, with a checkpoint
//! and its final files, once it has spent its CPU time (all sessions
//! together), records what it spent in every checkpoint, and carries on
//! from there when given a larger budget. CrossQ and PPO.

mod common;

use std::path::Path;
use std::process::Command;

use common::{exe, text};
use robocraft_agents::run::{SPENT_FILE, Spent};

/// A run of `algorithm` (its config section, `[agent]` and `[trainer]`
/// or `[ppo]`) on bez1, the same for both algorithms but for that section:
/// 10⁷ env steps and checkpoints, which no budget here reaches.
fn config(algorithm: &str) -> String {
    format!(
        "robots = [\"bez1\"]
total_steps = 10000000
num_envs = 2
env_threads = 1
checkpoint_every = 1000000
eval_episodes = 1
{algorithm}[env]
episode_seconds = 1.0
[env.falls]
pool_size = 4
settle_seconds = 0.5
"
    )
}

/// CrossQ's section of [`config`].
const CROSSQ: &str = "[agent]
actor_hidden = [32, 32]
critic_hidden = [32, 32]
batch_size = 32
threads = 1
[trainer]
learning_starts = 100
buffer_size = 20000
";

/// PPO's section of [`config`].
const PPO: &str = "[ppo]
n_steps = 100
batch_size = 50
n_epochs = 2
actor_hidden = [32, 32]
value_hidden = [32, 32]
";

fn train(dir: &Path, minutes: &str, extra: &[&str]) -> (bool, String) {
    let out = Command::new(exe())
        .args(["train", "--config", "cfg.toml", "--out", "run"])
        .arg(format!("--cpu-budget={minutes}"))
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap();
    (out.status.success(), text(&out))
}

/// The newest checkpoint's step and what the run had spent at it.
fn latest(dir: &Path) -> (u64, Spent) {
    let ckpts = dir.join("run/checkpoints");
    let name = std::fs::read_to_string(ckpts.join("latest")).unwrap();
    let step = name.trim().trim_start_matches("step_").parse().unwrap();
    (step, Spent::load(&ckpts.join(name.trim())).unwrap())
}

fn stops_on_its_budget_and_carries_on(config: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("cfg.toml"), config).unwrap();

    // 0.05 CPU minutes: 3 s of training, far short of 1e7 steps.
    let (ok, text) = train(dir, "0.05", extra);
    assert!(ok, "{text}");
    assert!(
        text.contains("spent its CPU budget") && text.contains("of 10000000"),
        "{text}"
    );
    let (step, spent) = latest(dir);
    assert!(step > 0 && step < 10_000_000, "stopped at {step}");
    assert!(
        spent.cpu_seconds >= 3.0 && spent.cpu_seconds < 60.0,
        "{spent:?}: a 3 s budget stops soon after 3 s of CPU"
    );
    assert!(spent.wall_seconds > 0.0);
    assert!(
        dir.join("run/checkpoints")
            .join(format!("step_{step:010}"))
            .join(SPENT_FILE)
            .is_file()
    );
    assert!(dir.join("run/final").is_dir() && dir.join("run/eval.json").is_file());

    // The same budget again: nothing left to spend, no new step.
    let (ok, text) = train(dir, "0.05", extra);
    assert!(ok, "{text}");
    assert_eq!(latest(dir).0, step, "{text}");

    // A larger budget resumes from the checkpoint and counts the first session.
    let (ok, text) = train(dir, "0.1", extra);
    assert!(ok, "{text}");
    let (step2, spent2) = latest(dir);
    assert!(step2 > step, "{step2} after {step}: {text}");
    assert!(
        spent2.cpu_seconds >= 6.0 && spent2.cpu_seconds >= spent.cpu_seconds + 2.0,
        "{spent2:?} after {spent:?}"
    );

    // A sealed record edited by hand is refused.
    let ckpt = dir
        .join("run/checkpoints")
        .join(format!("step_{step2:010}"));
    let edited = std::fs::read_to_string(ckpt.join(SPENT_FILE))
        .unwrap()
        .replacen("\"cpu_seconds\": ", "\"cpu_seconds\": 1", 1);
    std::fs::write(ckpt.join(SPENT_FILE), edited).unwrap();
    let (ok, text) = train(dir, "1", extra);
    assert!(!ok && text.contains(SPENT_FILE), "{text}");
}

#[test]
fn a_crossq_run_stops_on_its_cpu_budget_and_carries_on() {
    if common::skip_without("bez1") {
        return;
    }
    stops_on_its_budget_and_carries_on(&config(CROSSQ), &[]);
}

#[test]
fn a_ppo_run_stops_on_its_cpu_budget_and_carries_on() {
    if common::skip_without("bez1") {
        return;
    }
    stops_on_its_budget_and_carries_on(&config(PPO), &["--algorithm", "ppo"]);
}

#[test]
fn a_budget_out_of_range_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("cfg.toml"), config(CROSSQ)).unwrap();
    for bad in ["0", "-2", "inf", "NaN"] {
        let (ok, text) = train(tmp.path(), bad, &[]);
        assert!(!ok, "{bad}: {text}");
        assert!(text.contains("cpu_budget_minutes"), "{bad}: {text}");
        assert!(!tmp.path().join("run/checkpoints").exists());
    }
}
