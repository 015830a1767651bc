//! `robocraft train --algorithm ppo` run folders: a run SIGKILLed after its
//! first checkpoint and resumed ends with the same parameters (final
//! weights and Adam moments, byte for byte), TensorBoard scalars and
//! episode log as a run that was never stopped; a bad setting is an error
//! that names it.

mod common;

use std::time::{Duration, Instant};

use common::{ppo_train_args, run_to_end, run_to_exit, scalars, spawn, stderr};

/// A few seconds of PPO on bez1: rollouts of 2 × 100 steps, a checkpoint
/// every 400 steps (every second rollout).
fn config(total_steps: u64) -> String {
    format!(
        "robots = [\"bez1\"]
total_steps = {total_steps}
num_envs = 2
env_threads = 1
checkpoint_every = 400
eval_episodes = 0
[ppo]
n_steps = 100
batch_size = 50
n_epochs = 4
actor_hidden = [32, 32]
value_hidden = [32, 32]
normalize_reward = true
seed = 3
[env]
episode_seconds = 0.5
[env.falls]
pool_size = 4
settle_seconds = 0.5
"
    )
}

#[test]
fn a_killed_ppo_run_resumes_to_the_parameters_of_an_uninterrupted_one() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(4000)).unwrap();
    run_to_end(root, &ppo_train_args("cfg.toml", "whole"), "whole", 300);

    let mut b = spawn(root, &ppo_train_args("cfg.toml", "killed"), "killed1");
    let latest = root.join("killed/checkpoints/latest");
    let t = Instant::now();
    while !std::fs::read_to_string(&latest).is_ok_and(|s| s.trim() == "step_0000000400") {
        assert!(
            b.try_wait().unwrap().is_none(),
            "the run ended before it could be killed: {}",
            stderr(root, "killed1")
        );
        assert!(t.elapsed() < Duration::from_secs(300), "no checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    b.kill().unwrap();
    b.wait().unwrap();
    assert!(
        !root.join("killed/final").exists(),
        "the kill came after the end of the run"
    );
    let e = run_to_end(root, &ppo_train_args("cfg.toml", "killed"), "killed2", 300);
    assert!(e.contains("resuming from") && e.contains("at step"), "{e}");

    for file in ["weights.safetensors", "optimizer.safetensors"] {
        let whole = std::fs::read(root.join("whole/final").join(file)).unwrap();
        let killed = std::fs::read(root.join("killed/final").join(file)).unwrap();
        assert!(
            whole == killed,
            "final/{file} differs after a kill and a resume"
        );
    }
    let (whole, killed) = (scalars(&root.join("whole")), scalars(&root.join("killed")));
    for tag in [
        "train/approx_kl",
        "train/value_loss",
        "rollout/ep_return",
        "rollout/bez1/ep_return",
    ] {
        assert!(whole.iter().any(|(t, _, _)| t == tag), "no {tag} scalar");
    }
    assert_eq!(
        whole, killed,
        "the scalars differ after a kill and a resume"
    );
    assert_eq!(
        std::fs::read_to_string(root.join("whole/episodes.csv")).unwrap(),
        std::fs::read_to_string(root.join("killed/episodes.csv")).unwrap(),
    );
    // The comparison can fail: another seed trains other parameters.
    std::fs::write(
        root.join("cfg2.toml"),
        config(800).replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    run_to_end(
        root,
        &["train", "--config", "cfg2.toml", "--out", "other"],
        "other",
        300,
    );
    let other = std::fs::read(root.join("other/final/weights.safetensors")).unwrap();
    let step800 =
        std::fs::read(root.join("whole/checkpoints/step_0000000800/weights.safetensors")).unwrap();
    assert!(other != step800);
}

#[test]
fn a_bad_ppo_setting_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    std::fs::write(
        root.join("bad.toml"),
        config(400).replace("n_epochs = 4", "n_epochs = 0"),
    )
    .unwrap();
    let (code, e) = run_to_exit(
        root,
        &["train", "--config", "bad.toml", "--out", "run"],
        "bad",
        60,
    );
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("ppo.n_epochs") && e.contains("1..="), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    let (code, e) = run_to_exit(
        root,
        &["train", "--algorithm", "pop", "--out", "run2"],
        "unknown",
        60,
    );
    // A name the algorithm registry does not hold: clap's usage error.
    assert_eq!(code, Some(2), "{e}");
    assert!(e.contains("'pop'") && e.contains("crossq, sac, ppo"), "{e}");
}

/// A PPO run folder makes the resume checks a CrossQ one does (the code is
/// shared): fewer steps than the run has done, other settings, a
/// `config.toml` edited since the checkpoint and a deleted one are each
/// refused with an error that says which, and nothing is trained.
#[test]
fn a_ppo_run_folder_refuses_a_resume_that_would_mix_settings() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(400)).unwrap();
    run_to_end(root, &ppo_train_args("cfg.toml", "run"), "train", 300);
    let other = config(400).replace("seed = 3", "seed = 4");
    std::fs::write(root.join("short.toml"), config(200)).unwrap();
    std::fs::write(root.join("other.toml"), &other).unwrap();
    let refused = |cfg: &str, tag: &str| {
        let (code, e) = run_to_exit(root, &ppo_train_args(cfg, "run"), tag, 60);
        assert_eq!(code, Some(1), "{tag}: {e}");
        e
    };
    let e = refused("short.toml", "short");
    assert!(e.contains("already at step 400"), "{e}");
    let e = refused("other.toml", "other");
    assert!(
        e.contains("other settings") && e.contains("ppo.seed: 3 in the run, 4 now"),
        "{e}"
    );
    // The folder's own config.toml edited to the other settings.
    std::fs::write(root.join("run/config.toml"), &other).unwrap();
    let e = refused("other.toml", "edited");
    assert!(
        e.contains("edited after checkpoint") && e.contains("ppo.seed"),
        "{e}"
    );
    std::fs::remove_file(root.join("run/config.toml")).unwrap();
    let e = refused("cfg.toml", "deleted");
    assert!(e.contains("config.toml was deleted"), "{e}");
    let latest = std::fs::read_to_string(root.join("run/checkpoints/latest")).unwrap();
    assert_eq!(latest.trim(), "step_0000000400", "nothing was trained");
}

/// A PPO checkpoint runs where a SAC or CrossQ one does: `eval` loads it
/// (its observation convention checked from `ppo.json`), and two of its
/// checkpoints, of other weights, score differently on the same falls.
#[test]
fn eval_runs_a_ppo_checkpoint() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    std::fs::write(root.join("cfg.toml"), config(800)).unwrap();
    run_to_end(root, &ppo_train_args("cfg.toml", "run"), "train", 300);
    let mut returns = Vec::new();
    for (tag, ckpt) in [
        ("final", "run/final"),
        ("early", "run/checkpoints/step_0000000400"),
    ] {
        let csv = format!("{tag}.csv");
        run_to_end(
            root,
            &[
                "eval",
                "--policy",
                ckpt,
                "--robot",
                "bez1",
                "--episodes",
                "3",
                "--seed",
                "11",
                "--episodes-csv",
                &csv,
            ],
            tag,
            300,
        );
        let text = std::fs::read_to_string(root.join(&csv)).unwrap();
        assert_eq!(text.lines().count(), 4, "a header and 3 episodes: {text}");
        returns.push(text);
    }
    assert_ne!(returns[0], returns[1], "other weights, other episodes");
    // A convention the checkpoint was not trained with is refused, as for CrossQ.
    let (code, e) = run_to_exit(
        root,
        &[
            "eval",
            "--policy",
            "run/final",
            "--robot",
            "bez1",
            "--episodes",
            "1",
            "--observation",
            "delayed",
        ],
        "mismatch",
        120,
    );
    assert_ne!(code, Some(0), "{e}");
    assert!(e.contains("observation") && e.contains("delayed"), "{e}");
    // Co-design finetunes SAC/CrossQ policies only, and says so.
    let (code, e) = run_to_exit(
        root,
        &["codesign", "--policy", "run/final", "--out", "cd"],
        "codesign",
        120,
    );
    assert_ne!(code, Some(0), "{e}");
    assert!(
        e.contains("PPO checkpoint") && e.contains("run/final"),
        "{e}"
    );
    assert!(!root.join("cd").exists(), "nothing written");
}
