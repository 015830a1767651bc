//! `robocraft grid --backend slurm` on a real single-node Slurm cluster
//! (munge, slurmctld, slurmd from the distribution's packages, brought up by
//! `scripts/setup-slurm.sh`; the test is skipped, saying so, where that
//! cannot be done: not root, no packages; CI sets ROBOCRAFT_REQUIRE_SLURM
//! and fails instead). A tiny grid (2 robots × 2
//! searchers, seconds per cell) is submitted through the product, and every
//! cell's result.json must equal the local backend's for the same seeds;
//! then one array task is cancelled (scancel) mid-run, the grid is
//! submitted again, and the cancelled cell ends with the same result.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;

use common::{cells, exe, result_of, text};

/// Two robots × two searchers, finetuned, on the test cluster's partition.
fn tiny() -> String {
    let head = r#"
preset = "quick"
robots = ["bez1", "sigmaban"]
searchers = ["evo", "cmaes"]
finetune = [true]
seeds = [0]
threads = 1
"#;
    let slurm = r#"
[slurm]
cpus = 1
mem = "1G"
time = "00:10:00"
partition = "debug"
"#;
    format!("{}{slurm}", common::tiny_grid(head))
}

/// Brings the cluster up; `false` (with a message) where it cannot be, a
/// failure where `ROBOCRAFT_REQUIRE_SLURM` is set (CI).
fn cluster() -> bool {
    let up = try_cluster();
    assert!(
        up || std::env::var_os("ROBOCRAFT_REQUIRE_SLURM").is_none(),
        "ROBOCRAFT_REQUIRE_SLURM is set and no Slurm cluster came up"
    );
    up
}

fn try_cluster() -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/setup-slurm.sh");
    match Command::new(&script).output() {
        Ok(o) if o.status.success() => true,
        Ok(o) => {
            eprintln!(
                "skipping the Slurm test: {} could not set up a cluster:\n{}",
                script.display(),
                text(&o)
            );
            false
        }
        Err(e) => {
            eprintln!(
                "skipping the Slurm test: cannot run {}: {e}",
                script.display()
            );
            false
        }
    }
}

fn submit(file: &Path, dir: &Path) -> String {
    let out = Command::new(exe())
        .args([
            "grid",
            file.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .args(["--backend", "slurm", "--submit"])
        .output()
        .unwrap();
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    t.lines()
        .find_map(|l| l.strip_prefix("submitted job "))
        .unwrap_or_else(|| panic!("no job id in: {t}"))
        .trim()
        .to_string()
}

fn status(dir: &Path) -> String {
    let out = Command::new(exe())
        .args(["grid", "status", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    text(&out)
}

fn wait_done(dir: &Path, n: usize, limit: Duration) {
    let t = Instant::now();
    loop {
        let s = status(dir);
        if s.contains(&format!("{n} cells: {n} done")) {
            return;
        }
        assert!(t.elapsed() < limit, "not done after {limit:?}:\n{s}");
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn in_queue(task: &str) -> bool {
    let out = Command::new("squeue")
        .args([
            "-h",
            "-r",
            "-o",
            "%i",
            "-j",
            task.split('_').next().unwrap(),
        ])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.trim() == task)
}

#[test]
fn slurm_grid_matches_local_and_survives_scancel() {
    let t_all = Instant::now();
    if !cluster() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("tiny.toml");
    std::fs::write(&file, tiny()).unwrap();

    // The reference: the local backend on the same grid.
    let local = tmp.path().join("local");
    let t = Instant::now();
    let out = Command::new(exe())
        .args([
            "grid",
            file.to_str().unwrap(),
            "--out",
            local.to_str().unwrap(),
            "--jobs",
            "2",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    eprintln!(
        "tiny grid, local backend (--jobs 2): {:.1} s",
        t.elapsed().as_secs_f64()
    );

    // The same grid as a Slurm job array.
    let slurm = tmp.path().join("slurm");
    let t = Instant::now();
    let job = submit(&file, &slurm);
    assert!(slurm.join("slurm/array-0001.sbatch").is_file());
    assert!(
        std::fs::read_to_string(slurm.join("slurm/jobs.json"))
            .unwrap()
            .contains(&job)
    );
    wait_done(&slurm, 4, Duration::from_secs(120));
    eprintln!(
        "tiny grid, Slurm backend (job {job}): {:.1} s",
        t.elapsed().as_secs_f64()
    );
    for (a, b) in cells(&local).iter().zip(cells(&slurm)) {
        assert_eq!(result_of(a), result_of(&b), "{}", b.display());
    }

    // Cancel one array task mid-run, submit again: only what needs running runs.
    let again = tmp.path().join("again");
    let job = submit(&file, &again);
    let victim = again.join("cells/bez1-evo-ft-s0");
    let task = format!("{job}_0");
    let t = Instant::now();
    while !victim.join("state.json").is_file() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "task {task} never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1000));
    let out = Command::new("scancel").arg(&task).output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let t = Instant::now();
    while in_queue(&task) {
        assert!(t.elapsed() < Duration::from_secs(30), "{task} still queued");
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        !victim.join("result.json").is_file(),
        "{task} finished before it was cancelled; the test needs a longer cell"
    );
    let s = status(&again);
    assert!(
        s.contains("bez1-evo-ft-s0") && s.contains("interrupted"),
        "{s}"
    );
    let job2 = submit(&file, &again);
    assert_ne!(job, job2);
    let cells2 = std::fs::read_to_string(again.join("slurm/array-0002.cells")).unwrap();
    assert!(cells2.contains("bez1-evo-ft-s0"), "{cells2}");
    wait_done(&again, 4, Duration::from_secs(120));
    let log = std::fs::read_to_string(again.join("logs/bez1-evo-ft-s0.log")).unwrap();
    assert!(log.contains(&format!("== slurm job {job2}_")), "{log}");
    for (a, b) in cells(&local).iter().zip(cells(&again)) {
        assert_eq!(result_of(a), result_of(&b), "{}", b.display());
    }
    eprintln!("whole Slurm test: {:.1} s", t_all.elapsed().as_secs_f64());
}
