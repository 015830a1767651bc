//! A run whose newest checkpoint lost its replay buffer (deleted or
//! damaged): `robocraft train` refuses to start it over and names
//! `--refill-buffer`; with it the run resumes from that checkpoint's
//! networks, optimisers and counters, lets the policy refill the buffer for
//! the given steps without updating, then trains on and checkpoints a full
//! state again.

mod common;

use std::path::Path;
use std::process::Command;

use common::{exe, text};

/// Trains bez1 on 2 envs to `total` env steps (updates from step 40 on,
/// one per env step, a checkpoint every 120 steps): success and output.
fn train(dir: &Path, total: u64, extra: &[&str]) -> (bool, String) {
    let config = common::TinyTrain {
        total_steps: total,
        checkpoint_every: 120,
        buffer_size: 2000,
        log_every: 200,
        pool_size: 4,
    };
    std::fs::write(dir.join("cfg.toml"), config.toml()).unwrap();
    let out = Command::new(exe())
        .args(["train", "--config", "cfg.toml", "--out", "run"])
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap();
    (out.status.success(), text(&out))
}

/// The update count the command printed ("trained N env steps (U updates").
fn updates(text: &str) -> u64 {
    let at = text.find(" updates,").expect(text);
    let head = &text[..at];
    head[head.rfind('(').unwrap() + 1..].parse().unwrap()
}

/// Updates the trainer owes over vector steps (2 envs, one update per env
/// step) that end in (from, to], once the step reached is at least `start`.
fn owed(from: u64, to: u64, start: u64) -> u64 {
    (from + 2..=to).step_by(2).filter(|s| *s >= start).count() as u64 * 2
}

#[test]
fn a_lost_or_damaged_buffer_resumes_only_with_refill_buffer_and_refills_before_updating() {
    if common::skip_without("bez1") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (ok, text) = train(dir, 120, &[]);
    assert!(ok, "{text}");
    assert_eq!(updates(&text), owed(0, 120, 40), "{text}");
    let ckpt = dir.join("run/checkpoints/step_0000000120");
    let replay = ckpt.join("replay.safetensors");
    std::fs::remove_file(&replay).unwrap();

    let (ok, text) = train(dir, 240, &[]);
    assert!(
        !ok,
        "a run without its buffer must not resume silently: {text}"
    );
    assert!(text.contains("--refill-buffer"), "{text}");

    let (ok, text) = train(dir, 240, &["--refill-buffer", "0"]);
    assert!(!ok && text.contains("refill_buffer"), "{text}");

    let (ok, text) = train(dir, 240, &["--refill-buffer", "60"]);
    assert!(ok, "{text}");
    assert!(text.contains("missing or damaged"), "{text}");
    // None while 60 steps refill the buffer, one per env step after.
    let before = owed(0, 120, 40);
    assert_eq!(updates(&text), before + owed(120, 240, 180), "{text}");
    let next = dir.join("run/checkpoints/step_0000000240");
    assert!(next.join("replay.safetensors").is_file());

    // A damaged buffer (not deleted): the same, and the next resume from a
    // full checkpoint is exact again and needs no flag.
    let bytes = std::fs::read(next.join("replay.safetensors")).unwrap();
    let mut bad = bytes.clone();
    let k = bad.len() - 8;
    bad[k] ^= 0xff;
    std::fs::write(next.join("replay.safetensors"), bad).unwrap();
    let (ok, text) = train(dir, 360, &[]);
    assert!(!ok && text.contains("--refill-buffer"), "{text}");
    let (ok, text) = train(dir, 360, &["--refill-buffer", "120"]);
    assert!(ok, "{text}");
    let refilled = before + owed(120, 240, 180) + owed(240, 360, 360);
    assert_eq!(updates(&text), refilled, "updates only at step 360: {text}");
    let (ok, text) = train(dir, 480, &[]);
    assert!(ok, "{text}");
    assert_eq!(updates(&text), refilled + owed(360, 480, 0), "{text}");
}

#[test]
fn refill_buffer_is_refused_for_ppo() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("cfg.toml"), "[ppo]\nn_steps = 64\n").unwrap();
    let out = Command::new(exe())
        .args(common::ppo_train_args("cfg.toml", "run"))
        .args(["--refill-buffer", "100"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("PPO keeps no replay buffer"),
        "{err}"
    );
}
