//! `robocraft grid` with the local backend, end to end: a tiny grid (one
//! robot × two searchers × finetuning on and off, seconds per cell) run to
//! its end; the same grid killed (SIGKILL) mid-run and run again, which
//! resumes every unfinished cell and ends with the same results; `grid
//! status` and `report GRID_DIR` on the way; bad grid files as clear errors.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{cells, exe, result_of, text};

/// One robot × two searchers × finetuning on and off.
fn tiny() -> String {
    common::tiny_grid(
        r#"
preset = "quick"
robots = ["bez1"]
searchers = ["evo", "cmaes"]
finetune = [true, false]
seeds = [0]
threads = 1
"#,
    )
}

fn grid(args: &[&str]) -> std::process::Output {
    Command::new(exe()).arg("grid").args(args).output().unwrap()
}

#[test]
fn tiny_grid_runs_survives_a_kill_resumes_and_collates() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("tiny.toml");
    std::fs::write(&file, tiny()).unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");

    // A: one run at a time (the learner gets both cores), to its end.
    let t = Instant::now();
    let out = grid(&[
        file.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
        "--jobs",
        "1",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    eprintln!(
        "tiny grid (4 cells, --jobs 1): {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let names: Vec<_> = cells(&a)
        .iter()
        .map(|p| p.file_name().unwrap().to_owned())
        .collect();
    assert_eq!(
        names,
        [
            "bez1-cmaes-ft-s0",
            "bez1-cmaes-noft-s0",
            "bez1-evo-ft-s0",
            "bez1-evo-noft-s0"
        ]
    );
    // Running it again does nothing: every cell is done.
    let out = grid(&[file.to_str().unwrap(), "--out", a.to_str().unwrap()]);
    assert!(text(&out).contains("4 done, 0 to run"), "{}", text(&out));

    // B: two at once (one learner thread each), killed once a cell has
    // started and none of the first two has finished.
    let mut child = Command::new(exe())
        .args([
            "grid",
            file.to_str().unwrap(),
            "--out",
            b.to_str().unwrap(),
            "--jobs",
            "2",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let started = |d: &Path| {
        d.join("cells")
            .read_dir()
            .is_ok_and(|mut r| r.any(|e| e.is_ok_and(|e| e.path().join("state.json").is_file())))
    };
    while !started(&b) {
        assert!(t.elapsed() < Duration::from_secs(60), "no cell started");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap();
    child.wait().unwrap();
    // Its children die with it (PR_SET_PDEATHSIG): no folder stays locked.
    std::thread::sleep(Duration::from_millis(500));
    let status = grid(&["status", b.to_str().unwrap()]);
    let status_text = text(&status);
    assert!(status.status.success(), "{status_text}");
    assert!(!status_text.contains("running"), "{status_text}");
    assert!(status_text.contains("interrupted"), "{status_text}");
    let unfinished = cells(&b)
        .iter()
        .filter(|c| c.join("state.json").is_file() && !c.join("result.json").is_file())
        .count();
    assert!(unfinished >= 1, "{status_text}");

    // The report of a part-finished grid marks what is missing.
    let rep = tmp.path().join("rep_b");
    let out = Command::new(exe())
        .args([
            "report",
            b.to_str().unwrap(),
            "--out",
            rep.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let md = std::fs::read_to_string(rep.join("grid_report.md")).unwrap();
    assert!(md.contains("have not finished"), "{md}");
    assert!(md.contains('—'), "{md}");

    // Run again: every unfinished cell resumes; the results are A's.
    let out = grid(&[
        file.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains(" resume "), "a started cell resumes: {log}");
    for (ca, cb) in cells(&a).iter().zip(cells(&b)) {
        assert_eq!(result_of(ca), result_of(&cb), "{}", cb.display());
    }
    let status = text(&grid(&["status", b.to_str().unwrap()]));
    assert!(status.contains("4 cells: 4 done"), "{status}");

    // The paper's tables and figure from the finished grid.
    let rep = tmp.path().join("rep_a");
    let out = Command::new(exe())
        .args([
            "report",
            a.to_str().unwrap(),
            "--out",
            rep.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    for f in [
        "table2.md",
        "table2.csv",
        "table3.md",
        "table3.csv",
        "fig4.md",
        "fig4.csv",
        "fig4.png",
    ] {
        assert!(rep.join(f).is_file(), "{f} missing");
    }
    let t2 = std::fs::read_to_string(rep.join("table2.csv")).unwrap();
    let lines: Vec<&str> = t2.lines().collect();
    assert_eq!(lines[0], "method,bez1,average_gain_percent");
    assert!(
        lines[1].starts_with("base,")
            && lines[2].starts_with("evo,")
            && lines[3].starts_with("cmaes,"),
        "{t2}"
    );
    let base: f64 = result_of(&a.join("cells/bez1-evo-ft-s0"))["evaluations"]["pi0_psi0"]
        .as_f64()
        .unwrap();
    let csv_base: f64 = lines[1].split(',').nth(1).unwrap().parse().unwrap();
    assert!((csv_base - base).abs() < 1e-3, "{t2}");
    let t3 = std::fs::read_to_string(rep.join("table3.csv")).unwrap();
    assert!(
        t3.starts_with("robot,best_searcher,base,pretrained,finetuned,ratio\nbez1,"),
        "{t3}"
    );
    let md = std::fs::read_to_string(rep.join("table2.md")).unwrap();
    assert!(md.contains("**"), "the best searcher is bold: {md}");
}

#[test]
fn bad_grid_files_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "robots = [\"bez9\"]\nsearchers = [\"evo\"]\n",
            "unknown robot",
            &["robots[0]", "bez9", "bez1"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\", \"gradient\"]\n",
            "unknown searcher",
            &["searchers = [", "'gradient'", "evo, bo, cmaes, rl"],
        ),
        (
            "robots = []\nsearchers = [\"evo\"]\n",
            "empty robots",
            &["robots = []", "empty"],
        ),
        (
            "robots = [\"bez1\"]\n",
            "no searchers",
            &["searchers", "(missing)"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\nseeds = []\n",
            "empty seeds",
            &["seeds = []"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\niterations = 3\n",
            "unknown key",
            &["iterations = 3", "unknown field `iterations`", "[override]"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\npreset = \"huge\"\n",
            "unknown preset",
            &[
                "preset = \"huge\"",
                "unknown preset",
                "quick, medium, paper",
            ],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\n[slurm]\nmem = \"lots\"\n",
            "bad mem",
            &["slurm.mem", "lots", "4G"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\n[slurm]\ngpus = 1\n",
            "unknown slurm key",
            &["gpus = 1", "unknown field `gpus`", "`cpus`, `mem`, `time`"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\nfinetune = [true, true]\n",
            "duplicate",
            &["finetune[1]", "twice"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\n[override]\niteratoins = 3\n",
            "unknown override key",
            &["[override]", "iteratoins"],
        ),
        (
            "robots = [\"bez1\"]\nsearchers = [\"evo\"]\n[override]\nseed = 3\n",
            "seed in override",
            &["override.seed", "seeds"],
        ),
    ];
    for (i, (body, what, needles)) in cases.iter().enumerate() {
        let file = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&file, body).unwrap();
        let out = grid(&[
            file.to_str().unwrap(),
            "--out",
            tmp.path().join(format!("g{i}")).to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(!out.status.success(), "{what}: accepted");
        assert!(
            err.contains(&format!("bad{i}.toml")),
            "{what}: names no file: {err}"
        );
        for n in *needles {
            assert!(err.contains(n), "{what}: {n:?} not in {err}");
        }
        assert!(!err.contains("panicked"), "{what}: {err}");
    }
    // A grid folder that is not one.
    let out = grid(&["status", tmp.path().to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a grid folder"));
}
