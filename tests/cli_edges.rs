//! Sharp edges of the command line (issue 46): output into a closed pipe
//! ends the process quietly instead of panicking, and `codesign` without a
//! run folder is refused instead of starting a run into `./runs/`; a
//! grid whose Slurm tasks were cancelled before they started says
//! `cancelled`, not `pending`; `bench --help` lists only what `robocraft
//! bench` runs; `video --out x.mp4` without ffmpeg fails before it simulates;
//! `--help` lists every registered searcher, preset and algorithm with its
//! line, and a name no registry holds is a usage error listing them.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

#[test]
fn output_into_a_closed_pipe_is_not_a_panic() {
    if common::skip_without("bez1") {
        return;
    }
    // `space` prints 60+ lines; `head -1` closes the pipe after the first.
    let script = format!(
        "'{}' space --robot bez1 2>err.txt | head -1 >/dev/null; echo \"${{PIPESTATUS[0]}}\"",
        common::exe()
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new("bash")
        .args(["-c", &script])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let status = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let err = std::fs::read_to_string(tmp.path().join("err.txt")).unwrap();
    assert!(!err.contains("panicked"), "{err}");
    // 0 where the output fitted the pipe's buffer, 141 (SIGPIPE) where not: never 101.
    assert!(status == "0" || status == "141", "exit {status}: {err}");
}

#[test]
fn codesign_without_a_run_folder_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(common::exe())
        .args(["codesign", "--robot", "bez1"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--out DIR") && err.contains("--resume DIR"),
        "{err}"
    );
    assert!(!tmp.path().join("runs").exists(), "a run folder was made");
}

/// Writes an executable shell script `name` into `dir`.
fn script(dir: &Path, name: &str, body: &str) {
    let path = dir.join(name);
    std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// The `grid status` table of `dir` with the Slurm commands of `bin` first on PATH.
fn grid_status(bin: &Path, dir: &Path) -> String {
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let out = common::succeeded(
        Command::new(common::exe())
            .args(["grid", "status", dir.to_str().unwrap()])
            .env("PATH", path)
            .output()
            .unwrap(),
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `sbatch`, `squeue` and `sacct` are scripts here that answer as Slurm
/// does after `scancel` of a whole array none of whose tasks had started:
/// squeue no longer knows the job; sacct is off (the cluster of
/// scripts/setup-slurm.sh), then on, listing the never-started tasks as one
/// range line (`4242_[0-3]|CANCELLED by 1000`, recorded from Slurm 23).
#[test]
fn cancelled_slurm_cells_are_called_cancelled() {
    if common::skip_without("bez1") || common::skip_without("sigmaban") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    script(&bin, "sbatch", "echo 4242");
    script(
        &bin,
        "squeue",
        "echo 'slurm_load_jobs error: Invalid job id specified' >&2; exit 1",
    );
    script(
        &bin,
        "sacct",
        "echo 'sacct: error: Slurm accounting storage is disabled' >&2; exit 1",
    );
    let grid = tmp.path().join("grid.toml");
    std::fs::write(
        &grid,
        "preset = \"quick\"\nrobots = [\"bez1\", \"sigmaban\"]\nsearchers = [\"evo\", \"cmaes\"]\n\
         finetune = [true]\nseeds = [0]\nthreads = 1\n",
    )
    .unwrap();
    let dir = tmp.path().join("g");
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let out = common::succeeded(
        Command::new(common::exe())
            .args([
                "grid",
                grid.to_str().unwrap(),
                "--out",
                dir.to_str().unwrap(),
            ])
            .args(["--backend", "slurm", "--submit"])
            .env("PATH", &path)
            .output()
            .unwrap(),
    );
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("submitted job 4242"),
        "{out:?}"
    );
    let s = grid_status(&bin, &dir);
    assert!(s.contains("4 cells: 4 cancelled"), "{s}");
    assert!(s.contains("4242_3 LEFT_QUEUE"), "{s}");
    assert!(!s.contains("pending"), "{s}");

    // A task that started (its log says so) and left the queue was not
    // cancelled before it started: it is not called cancelled.
    let log = dir.join("logs/bez1-evo-ft-s0.log");
    assert!(
        log.parent().unwrap().is_dir(),
        "no logs/ in {}",
        dir.display()
    );
    std::fs::write(
        &log,
        "== slurm job 4242_0 (restart 0) on node at 2026-01-01T00:00:00Z\n",
    )
    .unwrap();
    let s = grid_status(&bin, &dir);
    assert!(s.contains("4 cells: 3 cancelled, 1 pending"), "{s}");

    // With accounting on, sacct's word is taken.
    script(&bin, "sacct", "echo '4242_[0-3]|CANCELLED by 1000'");
    let s = grid_status(&bin, &dir);
    assert!(s.contains("4 cells: 4 cancelled"), "{s}");
    assert!(s.contains("4242_0 CANCELLED"), "{s}");
}

/// Every benchmark `robocraft bench --help` lists runs as `robocraft bench
/// NAME`, the top-level help names no benchmark that only `cargo bench`
/// runs, and the bench help says how to run those.
#[test]
fn bench_help_lists_only_its_own_benchmarks() {
    let run = |args: &[&str]| {
        let out = common::succeeded(Command::new(common::exe()).args(args).output().unwrap());
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let help = run(&["bench", "--help"]);
    let listed: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != "help")
        .collect();
    assert!(
        listed.contains(&"env") && listed.contains(&"learner"),
        "{help}"
    );
    for name in &listed {
        run(&["bench", name, "--help"]);
    }
    for other in ["searchers", "design_space"] {
        assert!(!listed.contains(&other), "{help}");
        assert!(help.contains("cargo bench -p"), "{help}");
        assert!(help.contains(&format!("--bench {other}")), "{help}");
    }
    let top = run(&["--help"]);
    let line = top
        .lines()
        .find(|l| l.trim_start().starts_with("bench "))
        .unwrap();
    assert!(
        !line.contains("searchers") && !line.contains("design space"),
        "{line}"
    );
}

/// Without ffmpeg on the PATH, an MP4 is refused at once, saying what to
/// install, before the episode is simulated and drawn (minutes at 640 × 480).
#[test]
fn mp4_without_ffmpeg_fails_before_rendering() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let empty = tmp.path().join("bin");
    std::fs::create_dir(&empty).unwrap();
    let started = std::time::Instant::now();
    let out = Command::new(common::exe())
        .args(["video", "--robot", "bez1", "--out", "x.mp4"])
        .env("PATH", &empty)
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let seconds = started.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("ffmpeg") && err.contains("x.mp4") && err.contains(".gif"),
        "{err}"
    );
    assert!(!tmp.path().join("x.mp4").exists());
    // Loading the robot and the policy takes well under a second; a
    // simulated and drawn episode takes tens of seconds.
    assert!(seconds < 5.0, "refused only after {seconds:.1} s");
}

/// `robocraft <args>`: exit code, stdout and stderr.
fn robocraft(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(common::exe()).args(args).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A registry entry's name and its line for `--help`.
type NameAndLine = (&'static str, &'static str);

#[test]
fn help_and_usage_errors_read_the_registries() {
    let registries: [(&str, &str, Vec<NameAndLine>); 3] = [
        (
            "codesign",
            "--searcher",
            robocraft_codesign::search::REGISTRY
                .iter()
                .map(|s| (s.name, s.about))
                .collect(),
        ),
        (
            "codesign",
            "--preset",
            robocraft_codesign::PRESETS
                .iter()
                .map(|p| (p.name, p.about))
                .collect(),
        ),
        (
            "train",
            "--algorithm",
            robocraft_agents::ALGORITHMS
                .iter()
                .map(|a| (a.name, a.about))
                .collect(),
        ),
    ];
    for (command, flag, entries) in registries {
        let (code, help, _) = robocraft(&[command, "--help"]);
        assert_eq!(code, Some(0));
        // clap wraps long lines: compare with the whitespace collapsed.
        let flat = help.split_whitespace().collect::<Vec<_>>().join(" ");
        for (name, about) in &entries {
            let line = format!("- {name}: {about}");
            let line = line.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(
                flat.contains(&line),
                "{command} --help lacks {line:?}:\n{help}"
            );
        }
        let (code, _, err) = robocraft(&[command, flag, "nonesuch", "--out", "x"]);
        let names: Vec<&str> = entries.iter().map(|(n, _)| *n).collect();
        assert_eq!(code, Some(2), "{command} {flag} nonesuch: {err}");
        assert!(
            err.contains("'nonesuch'") && err.contains(&names.join(", ")),
            "{command} {flag} nonesuch: {err}"
        );
    }
}
