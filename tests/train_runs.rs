//! `robocraft train` run folders under a hostile world (issue 22): two
//! writers started together on one folder (one runs, one is refused naming
//! the other), a SIGKILL mid-run followed by a resume whose TensorBoard
//! scalars and episode log equal an uninterrupted run's, and a resume that
//! finds its checkpoint although `checkpoints/latest` is missing or
//! dangling (and says so). Also `--backend` and `--device`: a candle run
//! chosen by the flag writes a checkpoint the fused path evaluates, and a
//! device this build lacks is refused naming its feature.

mod common;

use std::path::Path;
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use common::{exe, run_to_end, scalars, spawn, stderr, succeeded, wait};
use robocraft_agents::DeviceKind;
use robocraft_agents::run::tensorboard::read_dir_scalars;

/// A few seconds of training on bez1; `log_every` does not divide
/// `checkpoint_every`, so a checkpoint falls inside a loss-averaging window.
fn config(total_steps: u64) -> String {
    common::TinyTrain {
        total_steps,
        checkpoint_every: 120,
        buffer_size: 2000,
        log_every: 50,
        pool_size: 4,
    }
    .toml()
}

fn event_files(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        })
        .count()
}

#[test]
fn two_trains_started_together_on_one_folder_give_one_run_and_one_clear_error() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path().to_path_buf();
    std::fs::write(root.join("cfg.toml"), config(600)).unwrap();
    let barrier = Arc::new(Barrier::new(2));
    let handles: Vec<_> = (0..2)
        .map(|k| {
            let (barrier, root) = (barrier.clone(), root.clone());
            std::thread::spawn(move || {
                barrier.wait();
                let mut child = spawn(
                    &root,
                    &["train", "--config", "cfg.toml", "--out", "run"],
                    &format!("w{k}"),
                );
                let pid = child.id();
                (pid, wait(&mut child, 300))
            })
        })
        .collect();
    let results: Vec<(u32, Option<i32>)> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let winners: Vec<usize> = (0..2).filter(|&k| results[k].1 == Some(0)).collect();
    assert_eq!(
        winners.len(),
        1,
        "exactly one writer must run: {results:?}\n{}\n{}",
        stderr(&root, "w0"),
        stderr(&root, "w1")
    );
    let (w, l) = (winners[0], 1 - winners[0]);
    assert_eq!(
        results[l].1,
        Some(1),
        "the second writer exits with an error"
    );
    let e = stderr(&root, &format!("w{l}"));
    assert!(
        e.contains(&format!("in use by process {}", results[w].0)) && e.contains("run.lock"),
        "the error names the holder's pid: {e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    // One run in the folder: one event file, the final checkpoint, the lock released.
    let run = root.join("run");
    assert_eq!(event_files(&run), 1, "one session wrote events");
    assert!(run.join("final/agent.json").is_file());
    assert!(
        run.join("checkpoints/step_0000000600/trainer.json")
            .is_file()
    );
    assert_eq!(std::fs::read_to_string(run.join("run.lock")).unwrap(), "");
}

/// Trains into `root/<out>`, SIGKILLs the run once its first checkpoint
/// is named (and, with `after_flush`, once it has also flushed scalars of
/// later steps to disk), then resumes it to the end.
fn kill_and_resume(root: &Path, out: &str, after_flush: bool) {
    let args = ["train", "--config", "cfg.toml", "--out", out];
    let mut b = spawn(root, &args, &format!("{out}1"));
    let dir = root.join(out);
    let latest = dir.join("checkpoints/latest");
    let t = Instant::now();
    loop {
        if std::fs::read_to_string(&latest).is_ok_and(|s| s.trim() == "step_0000000120") {
            break;
        }
        assert!(
            b.try_wait().unwrap().is_none(),
            "the run ended before it could be killed: {}",
            stderr(root, &format!("{out}1"))
        );
        assert!(t.elapsed() < Duration::from_secs(300), "no checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    if after_flush {
        // The session flushes at its next log point (step 150) scalars the
        // resumed session writes again: the kill leaves records the resume
        // must drop.
        let events = |dir: &Path| -> u64 {
            std::fs::read_dir(dir)
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with("events.out."))
                .map(|e| e.metadata().map(|m| m.len()).unwrap_or(0))
                .sum()
        };
        let at_checkpoint = events(&dir);
        while events(&dir) == at_checkpoint
            && std::fs::read_to_string(&latest).is_ok_and(|s| s.trim() == "step_0000000120")
        {
            assert!(
                b.try_wait().unwrap().is_none(),
                "the run ended before it could be killed"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    b.kill().unwrap();
    b.wait().unwrap();
    assert!(
        !dir.join("final").exists(),
        "the kill came after the end of the run"
    );
    let past = read_dir_scalars(&dir)
        .unwrap_or_default()
        .iter()
        .filter(|r| r.step > 120)
        .count();
    println!("{out}: killed with {past} scalars past the checkpoint on disk");
    let e = run_to_end(root, &args, &format!("{out}2"), 300);
    assert!(e.contains("resuming from") && e.contains("at step"), "{e}");
    assert_eq!(event_files(&dir), 2);
}

fn assert_same_run(root: &Path, a: &str, b: &str) {
    let (whole, killed) = (scalars(&root.join(a)), scalars(&root.join(b)));
    assert!(whole.iter().any(|(t, _, _)| t == "train/critic_loss"));
    assert!(whole.iter().any(|(t, _, _)| t.starts_with("rollout/bez1/")));
    assert_eq!(
        whole.len(),
        killed.len(),
        "{b}: as many scalars after a kill and a resume as without"
    );
    for (x, y) in whole.iter().zip(&killed) {
        assert_eq!(x, y, "{b}: the first scalar that differs");
    }
    assert_eq!(
        std::fs::read_to_string(root.join(a).join("episodes.csv")).unwrap(),
        std::fs::read_to_string(root.join(b).join("episodes.csv")).unwrap(),
        "{b}: the episode logs differ"
    );
}

#[test]
fn a_killed_run_resumes_to_the_scalars_of_an_uninterrupted_one() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(480)).unwrap();
    run_to_end(
        root,
        &["train", "--config", "cfg.toml", "--out", "whole"],
        "whole",
        300,
    );
    // Killed at once: the checkpoint's own scalars must already be on disk.
    kill_and_resume(root, "at_checkpoint", false);
    assert_same_run(root, "whole", "at_checkpoint");
    // Killed later: the dead session's scalars past the checkpoint must go.
    kill_and_resume(root, "after_flush", true);
    assert_same_run(root, "whole", "after_flush");
}

/// A checkpoint cut short while being saved (a kill, a full disk: its
/// folder holds a partial temporary file and no trainer state) does not
/// hide the complete one below it.
#[test]
fn a_checkpoint_cut_short_while_saving_is_passed_over() {
    if common::skip_without("bez1") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(120)).unwrap();
    let train = |steps: &str, tag: &str| {
        let mut p = spawn(
            root,
            &[
                "train", "--config", "cfg.toml", "--steps", steps, "--out", "run",
            ],
            tag,
        );
        let code = wait(&mut p, 300);
        (code, stderr(root, tag))
    };
    let (code, e) = train("120", "first");
    assert_eq!(code, Some(0), "{e}");
    let cut = root.join("run/checkpoints/step_0000000240");
    std::fs::create_dir(&cut).unwrap();
    std::fs::write(cut.join(".replay.safetensors.tmp1-2-3"), vec![0u8; 4096]).unwrap();
    let (code, e) = train("240", "after_cut");
    assert_eq!(code, Some(0), "{e}");
    assert!(
        e.contains("at step 120") && e.contains("newer but incomplete"),
        "{e}"
    );
    assert!(
        cut.join("trainer.json").is_file(),
        "the step is saved again, whole"
    );
}

#[test]
fn a_resume_finds_the_newest_complete_checkpoint_without_latest() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(120)).unwrap();
    let train = |steps: &str, tag: &str| {
        run_to_end(
            root,
            &[
                "train", "--config", "cfg.toml", "--steps", steps, "--out", "run",
            ],
            tag,
            300,
        )
    };
    train("120", "first");
    std::fs::remove_file(root.join("run/checkpoints/latest")).unwrap();
    let e = train("240", "missing");
    assert!(
        e.contains("step_0000000120 at step 120") && e.contains("checkpoints/latest is missing"),
        "{e}"
    );
    assert!(
        root.join("run/checkpoints/step_0000000240/trainer.json")
            .is_file()
    );
    std::fs::write(root.join("run/checkpoints/latest"), "step_0000000999").unwrap();
    let e = train("360", "dangling");
    assert!(
        e.contains("at step 240") && e.contains("'step_0000000999', which does not exist"),
        "{e}"
    );
    let last = std::fs::read_to_string(root.join("run/checkpoints/latest")).unwrap();
    assert_eq!(last.trim(), "step_0000000360");

    // A hand-edited trainer.json does not verify (its seal no longer
    // matches), and with no older resume state the run refuses to start over.
    let meta = root.join("run/checkpoints/step_0000000360/trainer.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    v["state"]["env_steps"] = serde_json::json!(1000);
    std::fs::write(&meta, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let mut p = spawn(
        root,
        &[
            "train", "--config", "cfg.toml", "--steps", "480", "--out", "run",
        ],
        "edited",
    );
    let code = wait(&mut p, 300);
    let e = stderr(root, "edited");
    assert_eq!(code, Some(1), "{e}");
    assert!(
        e.contains("trainer.json") && e.contains("was changed after this program wrote it"),
        "{e}"
    );
}

#[test]
fn a_redirected_train_prints_plain_progress_lines() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(240)).unwrap();
    // stdout and stderr go to files: no terminal, so the bar is hidden.
    run_to_end(
        root,
        &["train", "--config", "cfg.toml", "--out", "run"],
        "plain",
        300,
    );
    let out = std::fs::read_to_string(root.join("plain.stdout")).unwrap();
    assert!(
        out.lines()
            .any(|l| l.starts_with("step 240/240:") && l.contains("steps/s")),
        "no plain progress line for the last step in:\n{out}"
    );
}

#[test]
fn a_candle_run_chosen_by_flag_writes_a_checkpoint_the_fused_path_evaluates() {
    if common::skip_without("bez1") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    // The config names no backend: the fused default, which the flag overrides.
    std::fs::write(root.join("cfg.toml"), config(240)).unwrap();
    let mut child = spawn(
        root,
        &[
            "train",
            "--config",
            "cfg.toml",
            "--out",
            "run",
            "--backend",
            "candle",
        ],
        "candle",
    );
    assert_eq!(wait(&mut child, 300), Some(0), "{}", stderr(root, "candle"));
    let saved = std::fs::read_to_string(root.join("run/config.toml")).unwrap();
    let saved: toml::Table = saved.parse().unwrap();
    assert_eq!(
        saved["agent"]["backend"].as_str(),
        Some("candle"),
        "the run's config.toml does not record the flag's backend: {saved}"
    );
    let out = std::fs::read_to_string(root.join("candle.stdout")).unwrap();
    let checkpoint = out
        .lines()
        .find_map(|l| l.strip_prefix("final checkpoint: "))
        .unwrap_or_else(|| panic!("no final checkpoint line in:\n{out}"));
    // `eval` loads the weights alone and acts on the fused CPU path.
    let eval = succeeded(
        std::process::Command::new(exe())
            .args(["eval", "--robot", "bez1", "--episodes", "2"])
            .args(["--episode-seconds", "0.5", "--policy", checkpoint])
            .current_dir(root)
            .output()
            .unwrap(),
    );
    let text = String::from_utf8_lossy(&eval.stdout);
    assert!(
        text.contains("mean return")
            && text
                .lines()
                .any(|l| l.split_whitespace().eq(["episodes", "2"])),
        "eval of the candle checkpoint printed no summary of its 2 episodes:\n{text}"
    );
}

#[test]
fn a_device_this_build_lacks_is_refused_naming_its_feature_and_build() {
    let tmp = tempfile::tempdir().unwrap();
    for (device, kind) in [("cuda", DeviceKind::Cuda), ("metal", DeviceKind::Metal)] {
        let Some(feature) = kind.missing_feature() else {
            eprintln!("skipping {device}: this build has it");
            continue;
        };
        let out = std::process::Command::new(exe())
            .args(["train", "--backend", "candle", "--device", device, "--out"])
            .arg(tmp.path().join(device))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--device {device}: {err}");
        assert!(
            err.contains("--device")
                && err.contains(&format!("`{feature}` feature"))
                && err.contains(&format!(
                    "cargo build --release -p robocraft --features robocraft-agents/{feature}"
                )),
            "--device {device}: the error does not name the flag, the feature and the build: {err}"
        );
        assert!(
            !tmp.path().join(device).exists(),
            "--device {device}: a refused run left a folder behind"
        );
    }
    // A device name that is none of candle's is refused by the parser.
    let out = std::process::Command::new(exe())
        .args(["train", "--device", "gpu", "--out"])
        .arg(tmp.path().join("gpu"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("'cpu', 'cuda' or 'metal'"),
        "{err}"
    );
}
