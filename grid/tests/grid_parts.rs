//! The grid's parts without running co-design: grid files into cells,
//! the Slurm script, the cost model's counts and scaling, and collation
//! into Table II / Table III / Fig. 4 from hand-made result.json files.

use std::path::Path;

use robocraft_codesign::search::SearcherKind;
use robocraft_codesign::{
    Accept, ArsConfig, CodesignConfig, FinetuneAlgorithm, FinetuneConfig, Preset,
};
use robocraft_grid::collate::{self, Collated, shares};
use robocraft_grid::cost::{Counts, EnvRates, LearnerShape, Rates, parse_learner_bench};
use robocraft_grid::{GridFolder, GridSpec, slurm};

const GRID: &str = r#"
preset = "quick"
robots = ["bez1", "sigmaban"]
searchers = ["evo", "bo"]
finetune = [true, false]
seeds = [0, 1]
[override]
iterations = 2
[slurm]
cpus = 4
mem = "8G"
time = "1-00:00:00"
partition = "long"
account = "proj-1"
extra = ["--qos=low"]
"#;

fn spec(dir: &Path, text: &str) -> GridSpec {
    let p = dir.join("grid.toml");
    std::fs::write(&p, text).unwrap();
    GridSpec::load(&p).unwrap()
}

#[test]
fn a_grid_file_expands_into_its_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let s = spec(tmp.path(), GRID);
    let cells = s.cells();
    assert_eq!(cells.len(), 2 * 2 * 2 * 2);
    assert_eq!(cells[0].name, "bez1-evo-ft-s0");
    assert_eq!(cells[1].name, "bez1-evo-ft-s1");
    assert_eq!(cells[2].name, "bez1-evo-noft-s0");
    assert_eq!(cells.last().unwrap().name, "sigmaban-bo-noft-s1");
    assert_eq!(s.threads, 4, "threads default to [slurm] cpus");
    assert!(s.override_toml().contains("threads = 4"));
    let folder = GridFolder::prepare(&s, &tmp.path().join("g")).unwrap();
    let c = folder.config_of(&cells[2]).unwrap();
    assert_eq!(
        (c.iterations, c.seed, c.finetune.enabled, c.threads),
        (2, 0, false, 4)
    );
    let args = folder.start_args(&cells[2]).join(" ");
    assert!(
        args.contains("--no-finetune") && args.contains("--preset quick"),
        "{args}"
    );
    // Reopened from grid.json.
    let again = GridFolder::open(&folder.root).unwrap();
    assert_eq!(again.cells(), folder.cells());
}

#[test]
fn a_profile_path_robot_gets_a_safe_distinct_name() {
    let tmp = tempfile::tempdir().unwrap();
    let examples =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/robots/my_robot/profile.toml");
    let text = format!(
        "robots = [{:?}, \"bez1\"]\nsearchers = [\"rl\"]\n",
        examples.display().to_string()
    );
    let s = spec(tmp.path(), &text);
    let name = &s.cells()[0].name;
    assert!(
        name.starts_with("my_robot.") && name.ends_with("-rl-ft-s0"),
        "{name}"
    );
    assert!(
        name.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    );
    assert!(Path::new(&s.cells()[0].robot_arg).is_absolute());
}

#[test]
fn the_slurm_script_has_the_resources_and_one_task_per_cell() {
    let tmp = tempfile::tempdir().unwrap();
    let s = spec(tmp.path(), GRID);
    let folder = GridFolder::prepare(&s, &tmp.path().join("g it's")).unwrap();
    let cells = &folder.cells()[..3];
    let a = slurm::write_array(&folder, Path::new("/opt/robocraft"), cells).unwrap();
    for line in [
        "#SBATCH --array=0-2",
        "#SBATCH --cpus-per-task=4",
        "#SBATCH --mem=8G",
        "#SBATCH --time=1-00:00:00",
        "#SBATCH --partition=long",
        "#SBATCH --account=proj-1",
        "#SBATCH --requeue",
        "#SBATCH --qos=low",
        "codesign --resume \"$CELL\"",
    ] {
        assert!(a.text.contains(line), "{line} not in\n{}", a.text);
    }
    assert!(
        a.text.contains("it'\\''s"),
        "a quote in the path is escaped:\n{}",
        a.text
    );
    assert_eq!(
        std::fs::read_to_string(&a.cells_file).unwrap(),
        "0\tbez1-evo-ft-s0\n1\tbez1-evo-ft-s1\n2\tbez1-evo-noft-s0\n"
    );
    let out = std::process::Command::new("bash")
        .arg("-n")
        .arg(&a.script)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "bash -n: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The next script gets the next number.
    let b = slurm::write_array(&folder, Path::new("/opt/robocraft"), cells).unwrap();
    assert!(b.script.ends_with("array-0002.sbatch"));
}

#[test]
fn cost_model_counts_and_scaling() {
    let paper = CodesignConfig::preset(Preset::PAPER, "bez1", SearcherKind::EVO);
    let c = Counts::of(&paper);
    // 100 × 3 × 10 samples + 99 × 5 re-scored, 10 falls each, + 4 × 200 finals.
    assert_eq!(c.episodes, ((3000 + 495) * 10 + 800) as f64);
    assert_eq!(
        c.updates,
        100.0 * (1e5 - paper.finetune.learning_starts as f64)
    );
    let mut noft = paper.clone();
    noft.finetune.enabled = false;
    assert_eq!(Counts::of(&noft).updates, 0.0);
    // A final finetuning on ψN, its checkpoints scored on their own falls
    // (3 of them: every 4000 env steps after the warm-up, and the end) and
    // guarded on ψN alone, adds its steps, updates and episodes.
    let mut last = paper.clone();
    last.final_finetune = Some(FinetuneConfig {
        steps: 10_000,
        learning_starts: 1000,
        critic_warmup: 1000,
        keep_best_every: 4000,
        keep_best_falls: 20,
        accept: Accept::IfBetter,
        guard_episodes: 50,
        ..FinetuneConfig::paper()
    });
    let with = Counts::of(&last);
    assert_eq!(with.updates - c.updates, 9000.0);
    assert_eq!(with.episodes - c.episodes, 3.0 * 20.0 + 2.0 * 50.0);
    let max_steps = paper.env.max_steps() as f64;
    assert_eq!(with.env_steps - c.env_steps, 10_000.0 + 160.0 * max_steps);
    // The same stage by ARS: whole iterations of 2 · 8 directions · 16
    // falls (three fit), no updates, judged at the first iteration end
    // past 2 iterations' steps and at the last.
    let per = 2.0 * 8.0 * 16.0 * max_steps;
    let mut ars = last.clone();
    if let Some(ft) = ars.final_finetune.as_mut() {
        ft.algorithm = FinetuneAlgorithm::Ars;
        ft.ars = Some(ArsConfig::default());
        ft.steps = 3 * per as u64 + 5;
        ft.keep_best_every = 2 * per as u64;
    }
    let by_search = Counts::of(&ars);
    assert_eq!(by_search.updates, c.updates);
    assert_eq!(by_search.episodes - c.episodes, 2.0 * 20.0 + 2.0 * 50.0);
    assert_eq!(
        by_search.env_steps - c.env_steps,
        3.0 * per + 140.0 * max_steps
    );
    let rates = Rates {
        env: vec![EnvRates {
            robot: "bez1".into(),
            step_s: 700e-6,
            reset_s: 0.05,
        }],
        update_1_s: 0.070,
        update_n_s: 0.036,
        update_n_threads: 2,
        act_s: 10e-6,
        cores: 2,
        env_speedup: 1.0,
        measured: 0,
        learner: LearnerShape::default(),
    };
    let e2 = rates.estimate(&paper, 2);
    let e16 = rates.estimate_on_node(&paper, 16);
    // Here, with the second core measured busy (1.0×), 2 threads are no faster on the env side.
    assert!(e2.env_s > rates.estimate_on_node(&paper, 2).env_s * 1.5);
    assert!(e16.wall_s() < e2.wall_s() / 3.0, "{e2:?} {e16:?}");
    // The bound without learner parallelism: the same env side, every update at its one-thread cost.
    let serial = rates.estimate_on_node_serial_learner(&paper, 16);
    assert_eq!(serial.env_s, e16.env_s);
    assert!((serial.learner_s - c.updates * 0.070).abs() < 1e-6);
    assert!(serial.wall_s() > e16.wall_s() * 2.0, "{serial:?} {e16:?}");
    assert!(
        e16.core_hours() > e2.core_hours(),
        "more cores, less efficient"
    );
    // Amdahl: the fitted learner goes through both measurements, capped at 8 threads.
    assert!((rates.update_s(1) - 0.070).abs() < 1e-12);
    assert!((rates.update_s(2) - 0.036).abs() < 1e-9);
    assert_eq!(rates.update_s(16), rates.update_s(8));
    let text = "  CrossQ (fused):                   28.4 updates/s (35.2 ms; 86 % of the matmul limit)\n  CrossQ (fused, 1 thread):         14.6 updates/s\n  acting, 16 envs in one forward: 258.7 us deterministic, 334.4 us sampled\n";
    let (one, n, act) = parse_learner_bench(text).unwrap();
    assert!((one - 1.0 / 14.6).abs() < 1e-9 && (n - 1.0 / 28.4).abs() < 1e-9);
    assert!((act - 258.7e-6 / 16.0).abs() < 1e-12);
    assert!(parse_learner_bench("nothing").is_err());
}

/// A result.json with the four evaluations (the fields the tables read).
fn result_json(robot: &str, searcher: &str, finetune: bool, e: [f64; 4]) -> String {
    let [a, b, c, d] = e;
    let control = 0.5 * ((d - b) + (c - a));
    let morph = 0.5 * ((d - c) + (b - a));
    serde_json::json!({
        "robot": robot, "searcher": searcher, "finetune": finetune, "preset": "quick",
        "seed": 0, "episode_seconds": 5.0, "iterations": 1, "final_episodes": 10,
        "evaluations": {"pi0_psi0": a, "pi0_psin": b, "pin_psi0": c, "pin_psin": d},
        "success": {"pi0_psi0": 0.0, "pi0_psin": 0.0, "pin_psi0": 0.0, "pin_psin": 0.0},
        "decomposition": {"delta": d - a, "control": control, "morphology": morph},
        "best_hash": "x", "parameters": [], "curve": [], "wall_seconds": 1.0
    })
    .to_string()
}

#[test]
fn collation_copies_the_papers_layout_and_marks_missing_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let s = spec(
        tmp.path(),
        "robots = [\"bez1\", \"sigmaban\"]\nsearchers = [\"evo\", \"bo\"]\nfinetune = [true, false]\n",
    );
    let folder = GridFolder::prepare(&s, &tmp.path().join("g")).unwrap();
    let put = |name: &str, json: String| {
        let d = folder.root.join("cells").join(name);
        std::fs::create_dir_all(&d).unwrap();
        // Sealed, as a run writes it (the collation refuses one without a seal).
        let value: serde_json::Value = serde_json::from_str(&json).unwrap();
        robocraft_fsutil::write_json_sealed(d.join("result.json"), &value).unwrap();
    };
    // bez1: base 20; evo 40 (finetuned; control 5, morphology 15), bo 30; evo without finetuning 30.
    put(
        "bez1-evo-ft-s0",
        result_json("bez1", "evo", true, [20.0, 30.0, 25.0, 40.0]),
    );
    put(
        "bez1-bo-ft-s0",
        result_json("bez1", "bo", true, [20.0, 25.0, 22.0, 30.0]),
    );
    put(
        "bez1-evo-noft-s0",
        result_json("bez1", "evo", false, [20.0, 30.0, 20.0, 30.0]),
    );
    // sigmaban: only bo, finetuned, 50 → 60; its run without finetuning and evo missing.
    put(
        "sigmaban-bo-ft-s0",
        result_json("sigmaban", "bo", true, [50.0, 52.0, 55.0, 60.0]),
    );
    let c = Collated::load(&folder).unwrap();
    assert_eq!(c.missing.len(), 4);
    let (t2, t2csv, headline) = c.table2();
    assert_eq!(t2.header, ["Methods", "bez1", "sigmaban", "average gain"]);
    assert_eq!(t2.rows[0][..3], ["Base (initial design)", "20.00", "50.00"]);
    assert_eq!(
        t2.rows[1][..3],
        ["Evolutionary search", "**40.00**", collate::MISSING]
    );
    assert_eq!(
        t2.rows[2][..3],
        ["Bayesian optimization", "30.00", "**60.00**"]
    );
    assert_eq!(t2.rows[1][3], "+100.0 %");
    assert_eq!(t2.rows[2][3], "+35.0 %", "mean of +50 % and +20 %");
    assert!(headline.contains("+60.00 %"), "{headline}");
    assert!(
        t2csv.to_csv().contains("evo,40.0000,,100.00"),
        "{}",
        t2csv.to_csv()
    );
    let (t3, t3csv) = c.table3();
    assert_eq!(
        t3.rows[0][1..],
        ["Evolutionary search", "Bayesian optimization"]
    );
    assert_eq!(t3.rows[1][1], "0.50", "(30 − 20) / (40 − 20)");
    assert!(t3.rows[1][2].contains("no run without finetuning"));
    assert!(
        t3csv
            .to_csv()
            .contains("bez1,evo,20.0000,30.0000,40.0000,0.5000")
    );
    let fig = c.fig4_values();
    let (_, Some((best, control, morph))) = &fig[0] else {
        panic!()
    };
    assert_eq!((best.as_str(), *control, *morph), ("evo", 7.5, 12.5));
    assert_eq!(shares(7.5, 12.5), Some((0.375, 0.625)));
    assert_eq!(shares(0.0, 0.0), None);
    let out = tmp.path().join("report");
    let written = collate::write(&folder, &out).unwrap();
    assert!(
        written.text.contains("have not finished: bez1-bo-noft-s0"),
        "{}",
        written.text
    );
    let png = std::fs::read(out.join("fig4.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    assert!(
        std::fs::read_to_string(out.join("fig4.csv"))
            .unwrap()
            .contains("bez1,evo,7.5000,12.5000,0.3750,0.6250")
    );
}

/// Every refusal of a grid file names the file, the key (serde's line and
/// column, or the key's path), the bad value and what is allowed there.
#[test]
fn a_bad_grid_file_names_the_key_the_value_and_what_is_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str])] = &[
        // An unknown field, at the top and in [slurm].
        (
            "seeds_ = [1]\n",
            &[
                "seeds_ = [1]",
                "unknown field `seeds_`",
                "`seeds`",
                "[override]",
            ],
        ),
        (
            "[slurm]\ngpus = 1\n",
            &["gpus = 1", "unknown field `gpus`", "`cpus`, `mem`", "extra"],
        ),
        // Enumerated values read from their registries.
        (
            "preset = \"huge\"\n",
            &[
                "preset = \"huge\"",
                "unknown preset",
                "quick, medium, paper",
            ],
        ),
        (
            "searchers = [\"evo\", \"gradient\"]\n",
            &[
                "\"gradient\"",
                "unknown searcher 'gradient'",
                "evo, bo, cmaes, rl",
            ],
        ),
        // Wrong types.
        (
            "finetune = \"yes\"\n",
            &["finetune = \"yes\"", "[true], [false] or [true, false]"],
        ),
        ("seeds = [-1]\n", &["seeds = [-1]", "-1", "u64"]),
        (
            "[slurm]\nrequeue = \"yes\"\n",
            &["requeue = \"yes\"", "bool"],
        ),
        // Values that parse but are not allowed.
        ("threads = 0\n", &["threads = 0", "from 1 to 4096"]),
        ("[slurm]\nmem = \"lots\"\n", &["slurm.mem = \"lots\"", "4G"]),
        ("seeds = [3, 3]\n", &["seeds[1] = \"3\"", "twice"]),
        ("[override]\nseed = 3\n", &["override.seed = 3", "seeds"]),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        // The robot and searcher the case does not set; tables go last.
        let searchers = if body.starts_with("searchers") {
            ""
        } else {
            "searchers = [\"evo\"]\n"
        };
        let text = if body.starts_with('[') {
            format!("robots = [\"bez1\"]\n{searchers}{body}")
        } else {
            format!("{body}robots = [\"bez1\"]\n{searchers}")
        };
        let file = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&file, &text).unwrap();
        let err = GridSpec::load(&file).unwrap_err().to_string();
        assert!(
            err.contains(&format!("bad{i}.toml")),
            "{text}: names no file: {err}"
        );
        for n in *needles {
            assert!(err.contains(n), "{text}: {n:?} not in {err}");
        }
    }
    // A file without the required lists, and with empty ones.
    let file = tmp.path().join("missing.toml");
    std::fs::write(&file, "robots = [\"bez1\"]\n").unwrap();
    let err = GridSpec::load(&file).unwrap_err().to_string();
    assert!(
        err.contains("searchers = (missing)") && err.contains("evo, bo, cmaes, rl"),
        "{err}"
    );
    std::fs::write(&file, "robots = []\nsearchers = [\"evo\"]\n").unwrap();
    let err = GridSpec::load(&file).unwrap_err().to_string();
    assert!(
        err.contains("robots = []") && err.contains("empty grid"),
        "{err}"
    );
}
