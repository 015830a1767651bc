//! The priority buffer (exactly the top-K of the union after re-evaluation),
//! the RQ2 decomposition (its parts sum to ΔJ) and the report files.

use rand::{Rng, SeedableRng};
use robocraft_codesign::report::{load_results, write_report};
use robocraft_codesign::{FourEvaluations, rq3_ratio};
use robocraft_codesign::{IterationSummary, ParameterValue, RunResult};
use robocraft_codesign::{PriorityBuffer, Scored};

fn scored(rng: &mut impl Rng, tag: usize) -> Scored {
    Scored {
        point: vec![rng.random(), rng.random()],
        hash: format!("h{tag}"),
        score: rng.random_range(0.0..100.0),
    }
}

#[test]
fn buffer_is_exactly_the_top_k_of_the_union_after_reevaluation() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for trial in 0..200 {
        let k = 1 + trial % 6;
        let mut buffer = PriorityBuffer::new(k);
        let first: Vec<Scored> = (0..10).map(|i| scored(&mut rng, i)).collect();
        buffer.update(Vec::new(), &first);
        let mut expected: Vec<f64> = first.iter().map(|s| s.score).collect();
        expected.sort_by(|a, b| b.total_cmp(a));
        assert_eq!(
            buffer.members.iter().map(|m| m.score).collect::<Vec<_>>(),
            expected[..k.min(10)]
        );
        // Next iteration: the members get new scores, new samples arrive.
        let rescored: Vec<Scored> = buffer
            .members
            .iter()
            .map(|m| Scored {
                score: rng.random_range(0.0..100.0),
                ..m.clone()
            })
            .collect();
        let samples: Vec<Scored> = (100..110).map(|i| scored(&mut rng, i)).collect();
        let mut union: Vec<f64> = rescored.iter().chain(&samples).map(|s| s.score).collect();
        union.sort_by(|a, b| b.total_cmp(a));
        buffer.update(rescored.clone(), &samples);
        assert_eq!(buffer.members.len(), k);
        assert_eq!(
            buffer.members.iter().map(|m| m.score).collect::<Vec<_>>(),
            union[..k]
        );
        // Old scores never survive: every member carries its re-evaluated score.
        for m in &buffer.members {
            let source = rescored
                .iter()
                .chain(&samples)
                .find(|s| s.hash == m.hash)
                .unwrap();
            assert_eq!(source.score, m.score);
        }
        assert!(buffer.best().unwrap().score >= buffer.mean_score());
    }
}

#[test]
fn a_duplicate_morphology_counts_once() {
    let mut b = PriorityBuffer::new(3);
    let s = |h: &str, score| Scored {
        point: vec![0.5],
        hash: h.into(),
        score,
    };
    b.update(vec![s("a", 5.0)], &[s("a", 9.0), s("b", 1.0)]);
    assert_eq!(
        b.members
            .iter()
            .map(|m| m.hash.as_str())
            .collect::<Vec<_>>(),
        ["a", "b"]
    );
    assert_eq!(
        b.members[0].score, 5.0,
        "the re-evaluated member keeps its own score"
    );
}

#[test]
fn decomposition_parts_sum_to_delta_j() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for _ in 0..1000 {
        let e = FourEvaluations {
            pi0_psi0: rng.random_range(0.0..200.0),
            pi0_psin: rng.random_range(0.0..200.0),
            pin_psi0: rng.random_range(0.0..200.0),
            pin_psin: rng.random_range(0.0..200.0),
        };
        let d = e.decompose();
        assert_eq!(d.delta, e.pin_psin - e.pi0_psi0);
        // Exact in exact arithmetic (the cross terms cancel); in f64 up to rounding.
        assert!(
            (d.control + d.morphology - d.delta).abs() <= 1e-12 * d.delta.abs().max(1.0),
            "{d:?}"
        );
        // Against the paper's step (b2) written out: each part is one half of ΔJ's split.
        let half_a = 0.5 * ((e.pin_psin - e.pi0_psin) + (e.pi0_psin - e.pi0_psi0));
        let half_b = 0.5 * ((e.pin_psin - e.pin_psi0) + (e.pin_psi0 - e.pi0_psi0));
        assert!((half_a + half_b - d.delta).abs() < 1e-9);
    }
    // Policy-only gain: all of ΔJ is control.
    let e = FourEvaluations {
        pi0_psi0: 10.0,
        pi0_psin: 10.0,
        pin_psi0: 30.0,
        pin_psin: 30.0,
    };
    let d = e.decompose();
    assert_eq!((d.control, d.morphology), (20.0, 0.0));
    assert_eq!(rq3_ratio(10.0, 20.0, 30.0), Some(0.5));
    assert_eq!(rq3_ratio(10.0, 20.0, 10.0), None);
}

fn result(robot: &str, searcher: &str, finetune: bool, final_score: f64) -> RunResult {
    let evaluations = FourEvaluations {
        pi0_psi0: 50.0,
        pi0_psin: 60.0,
        pin_psi0: 70.0,
        pin_psin: final_score,
    };
    RunResult {
        robot: robot.into(),
        searcher: searcher.into(),
        finetune,
        preset: "quick".into(),
        seed: 0,
        episode_seconds: 10.0,
        iterations: 3,
        final_episodes: 20,
        evaluations,
        success: FourEvaluations {
            pi0_psi0: 0.1,
            pi0_psin: 0.2,
            pin_psi0: 0.3,
            pin_psin: 0.4,
        },
        decomposition: evaluations.decompose(),
        best_hash: "abc".into(),
        parameters: vec![
            ParameterValue {
                name: "thigh.scale_z".into(),
                initial: 1.0,
                optimised: 1.15,
                low: Some(0.8),
                high: Some(1.2),
            },
            ParameterValue {
                name: "knee.damping".into(),
                initial: 1.0,
                optimised: 0.7,
                low: Some(0.5),
                high: Some(1.5),
            },
        ],
        curve: (0..3)
            .map(|i| IterationSummary {
                iteration: i,
                best: 55.0 + i as f64,
                buffer_mean: 52.0,
                samples: vec![40.0, 50.0],
                search_falls: None,
                finetune: None,
            })
            .collect(),
        accept: "always".into(),
        in_loop_best: 58.0,
        selection: Vec::new(),
        selection_margins: Vec::new(),
        select_z: 0.0,
        eval_episodes: 4,
        falls: None,
        search_progress: None,
        held_out_returns: None,
        final_finetune: None,
        wall_seconds: 1.0,
    }
}

#[test]
fn report_writes_tables_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let mut run_dirs = Vec::new();
    for (i, r) in [
        result("bez1", "evo", true, 90.0),
        result("bez1", "cmaes", true, 80.0),
        result("bez1", "evo", false, 70.0),
    ]
    .iter()
    .enumerate()
    {
        let d = dir.path().join(format!("run{i}"));
        std::fs::create_dir_all(&d).unwrap();
        // Sealed, as a run writes it (a report refuses one without a seal).
        robocraft_fsutil::write_json_sealed(d.join("result.json"), r).unwrap();
        run_dirs.push(d);
    }
    let results = load_results(&run_dirs).unwrap();
    let out = dir.path().join("report");
    let files = write_report(&results, &out).unwrap();
    let rq1 = std::fs::read_to_string(out.join("rq1.csv")).unwrap();
    assert!(rq1.contains("bez1,evo,50.00,90.00,+80.0"), "{rq1}");
    assert_eq!(rq1.lines().count(), 3, "header + the two finetuned runs");
    let rq3 = std::fs::read_to_string(out.join("rq3.csv")).unwrap();
    // (70 − 50) / (90 − 50) with the best finetuned run.
    assert!(rq3.contains("bez1,50.00,70.00,90.00,0.50"), "{rq3}");
    let rq2 = std::fs::read_to_string(out.join("rq2.csv")).unwrap();
    // ΔJ = 90 − 50 = 40; control = ½[(90 − 60) + (70 − 50)] = 25; morphology = ½[(90 − 70) + (60 − 50)] = 15.
    assert!(
        rq2.contains("bez1,evo,50.00,60.00,70.00,90.00,40.00,25.00,15.00,0.62"),
        "{rq2}"
    );
    for name in [
        "curve_bez1.png",
        "decomposition.png",
        "parameters_bez1_evo.png",
        "report.md",
    ] {
        let p = out.join(name);
        assert!(files.files.contains(&p), "{name} listed");
        assert!(std::fs::metadata(&p).unwrap().len() > 100, "{name} written");
    }
    let png = std::fs::read(out.join("curve_bez1.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    // A run folder without a result is a clear error naming it.
    let e = load_results(&[dir.path().join("missing")])
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing") && e.contains("result.json"), "{e}");
}

#[test]
fn training_get_up_curve_is_a_moving_share_per_design() {
    use robocraft_codesign::report::{SUCCESS_WINDOW, get_up_series, success_curve};
    // bez1: 100 failed falls, then 50 get-ups, with standing starts and an
    // old-format row between them that must not count; nugus: one get-up.
    let mut csv = String::from("env_step,return,length,robot,start,success,head_ratio\n");
    csv.push_str("1,1.0,200,,,,\n");
    for i in 0..150 {
        let up = u8::from(i >= 100);
        csv.push_str(&format!("{},5.0,200,bez1,fall,{up},0.3\n", 10 + i));
        csv.push_str(&format!("{},9.0,200,bez1,standing,1,1.0\n", 10 + i));
    }
    csv.push_str("500,50.0,200,nugus,fall,1,0.9\n");
    let series = get_up_series(&csv);
    assert_eq!(series.len(), 2);
    let bez1 = &series[0].points;
    assert_eq!((series[0].robot.as_str(), bez1.len()), ("bez1", 150));
    assert_eq!(bez1[99], (109.0, 0.0));
    // After 50 get-ups the last SUCCESS_WINDOW falls are half get-ups.
    assert_eq!(bez1[149], (159.0, 50.0 / SUCCESS_WINDOW as f64));
    assert_eq!(series[1].robot, "nugus");
    assert_eq!(series[1].points, vec![(500.0, 1.0)]);

    let dir = tempfile::tempdir().unwrap();
    let (path, png) = (dir.path().join("episodes.csv"), dir.path().join("s.png"));
    std::fs::write(&path, &csv).unwrap();
    assert!(success_curve(&path, &png, "t").unwrap());
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // A log from before the columns existed has no get-up curve.
    std::fs::write(&path, "env_step,return,length\n10,1.5,20\n").unwrap();
    let old = dir.path().join("old.png");
    assert!(!success_curve(&path, &old, "t").unwrap());
    assert!(!old.exists());
}

#[test]
fn report_for_a_profile_path_robot_names_its_files_by_a_slug() {
    use robocraft_codesign::report::robot_slug;
    assert_eq!(robot_slug("bez1"), "bez1");
    assert_eq!(robot_slug("uhg:bez1"), "uhg_bez1");
    assert_eq!(
        robot_slug("examples/robots/my_robot/profile.toml"),
        "my_robot"
    );
    assert_eq!(robot_slug("/abs/tall robot.toml"), "tall_robot");
    assert_eq!(robot_slug("profile.toml"), "profile");

    let dir = tempfile::tempdir().unwrap();
    let profile = "examples/robots/my_robot/profile.toml";
    let mut again = result(profile, "evo", true, 85.0);
    again.seed = 1;
    let results = [
        result(profile, "evo", true, 90.0),
        again,
        // Another robot whose slug is the same.
        result("other/my_robot/profile.toml", "evo", true, 70.0),
        result("uhg:bez1", "cmaes", false, 60.0),
    ];
    let out = dir.path().join("report");
    let files = write_report(&results, &out).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "curve_my_robot.png",
            "curve_my_robot_2.png",
            "curve_uhg_bez1.png",
            "decomposition.png",
            "parameters_my_robot_2_evo.png",
            "parameters_my_robot_evo.png",
            "parameters_my_robot_evo_2.png",
            "parameters_uhg_bez1_cmaes_pretrained.png",
            "report.md",
            "rq1.csv",
            "rq2.csv",
            "rq3.csv",
        ],
        "every file directly in the report folder, none overwritten"
    );
    assert_eq!(files.files.len(), names.len());
    for f in &files.files {
        assert_eq!(f.parent(), Some(out.as_path()), "{}", f.display());
        assert!(std::fs::read(f).unwrap().len() > 20, "{}", f.display());
    }
    let md = std::fs::read_to_string(&files.markdown).unwrap();
    assert!(
        md.contains("![curve_my_robot.png](curve_my_robot.png)"),
        "{md}"
    );
    // The tables keep the robot as the run named it.
    let rq1 = std::fs::read_to_string(out.join("rq1.csv")).unwrap();
    assert!(
        rq1.contains("examples/robots/my_robot/profile.toml,evo,50.00,90.00"),
        "{rq1}"
    );
}

#[test]
fn tables_never_print_a_negative_zero() {
    use robocraft_codesign::report::{fixed, rq1, rq2, signed};
    assert_eq!(fixed(-0.004, 2), "0.00");
    assert_eq!(fixed(-0.0, 2), "0.00");
    assert_eq!(fixed(-0.006, 2), "-0.01");
    assert_eq!(signed(-0.04, 1), "+0.0");
    assert_eq!(signed(-0.06, 1), "-0.1");
    assert_eq!(signed(2.0, 1), "+2.0");
    // Morphology ½[(70 − 70.0001) + (50 − 50)] = −0.00005; a gain of −0.0002 %.
    let mut r = result("bez1", "evo", true, 70.0);
    r.evaluations.pi0_psi0 = 70.0001;
    r.evaluations.pi0_psin = 70.0001;
    r.evaluations.pin_psi0 = 70.0001;
    r.decomposition = r.evaluations.decompose();
    for text in [rq1(&[r.clone()]).to_csv(), rq2(&[r]).to_csv()] {
        assert!(!text.contains("-0.0"), "{text}");
    }
}
