//! End to end: `robocraft codesign` on a bundled robot with the quick preset
//! (shrunk further by a config file), its run folder, reproducibility, and
//! kill-and-resume: a run SIGKILLed mid-evaluation, mid-finetune, mid-guard,
//! while selecting ψN and during the final evaluations resumes to exactly
//! the uninterrupted run's result.
//!
//! The policy π0 is a small CrossQ agent ([64, 64]) saved untrained: the loop
//! is tested for what it does with a policy, not for the policy's quality.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{exe, result_of, small_policy};

const ROBOT: &str = "bez1";

fn tiny_config(dir: &Path) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(
        &p,
        "iterations = 2\nrounds = 2\nsamples = 3\nbuffer_size = 2\neval_episodes = 2\nfinal_episodes = 3\n\
         select_episodes = 24\nenvs = 2\nthreads = 2\n[env]\nepisode_seconds = 1.5\n\
         [finetune]\nsteps = 300\ncritic_warmup = 100\nlearning_starts = 50\nreplay_size = 300\n\
         accept = \"if_better\"\nguard_episodes = 2\n\
         [final_finetune]\nsteps = 400\nguard_episodes = 8\n",
    )
    .unwrap();
    p
}

fn codesign(args: &[&str]) -> Command {
    let mut c = Command::new(exe());
    c.arg("codesign")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn run_to_end(args: &[&str]) -> std::process::Output {
    let out = codesign(args).output().unwrap();
    assert!(
        out.status.success(),
        "robocraft codesign {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `codesign --resume dir` run to its end: its exit code and stderr.
fn resume(dir: &Path) -> (Option<i32>, String) {
    let out = codesign(&["--resume", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code(), e)
}

fn state_of(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).ok()?).ok()
}

#[test]
fn quick_codesign_end_to_end_reproducible_and_resumable_after_sigkill() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    let pi0 = small_policy(tmp.path(), "pi0", 0);
    let cfg = tiny_config(tmp.path());
    let common = [
        "--robot",
        ROBOT,
        "--searcher",
        "cmaes",
        "--preset",
        "quick",
        "--seed",
        "3",
    ];
    let with = |out: &Path| -> Vec<String> {
        common
            .iter()
            .map(|s| s.to_string())
            .chain([
                "--policy".into(),
                pi0.display().to_string(),
                "--config".into(),
                cfg.display().to_string(),
                "--out".into(),
                out.display().to_string(),
            ])
            .collect()
    };

    // 1. An uninterrupted run: the folder holds everything the issue lists.
    let a = tmp.path().join("a");
    let args: Vec<String> = with(&a);
    let out = run_to_end(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("J(π0, ψ0)") && stdout.contains("report:"),
        "{stdout}"
    );
    // Output captured (not a terminal): plain progress lines, not a hidden bar.
    for line in [
        "iteration 0: buffer best",
        "iteration 1: buffer best",
        "/15 evaluations",
        "final evaluations over 3 falls",
    ] {
        assert!(stdout.contains(line), "no '{line}' in:\n{stdout}");
    }
    for f in [
        "config.toml",
        "state.json",
        "result.json",
        "best.xml",
        "iterations/0000.json",
        "iterations/0001.json",
        "policy/iter_0001/agent.json",
        "report/report.md",
        "report/rq1.csv",
    ] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    let morphs = std::fs::read_dir(a.join("morphologies")).unwrap().count();
    assert!(
        morphs >= 3,
        "each evaluated morphology is stored once ({morphs})"
    );
    let it0: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("iterations/0000.json")).unwrap())
            .unwrap();
    assert_eq!(
        it0["samples"].as_array().unwrap().len(),
        7,
        "ψ0 (include_initial) and N_r × N_s samples"
    );
    let it1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("iterations/0001.json")).unwrap())
            .unwrap();
    assert_eq!(
        it1["samples"].as_array().unwrap().len(),
        6,
        "N_r × N_s samples"
    );
    assert_eq!(
        it0["buffer"]["members"].as_array().unwrap().len(),
        2,
        "K members"
    );
    let ra = result_of(&a);
    // `[final_finetune]`: πN trained on ψN alone, then guarded on ψN over
    // falls of its own (the guard falls of iteration N, not of 0 or 1).
    let last = &ra["final_finetune"];
    assert_eq!(last["steps"], 400, "{last}");
    assert_eq!(last["guard_falls"]["episodes"], 8, "{last}");
    let guard_seeds: Vec<&serde_json::Value> = ra["falls"]["guard"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| &g["seed"])
        .collect();
    assert!(
        !guard_seeds.contains(&&last["guard_falls"]["seed"]),
        "{last}"
    );
    let gain = last["guard_after"].as_f64().unwrap() - last["guard_before"].as_f64().unwrap();
    if last["accepted"] == true {
        assert!(gain >= last["guard_margin"].as_f64().unwrap(), "{last}");
    }
    assert!(a.join("policy/final/agent.json").exists());
    let report = std::fs::read_to_string(a.join("report/report.md")).unwrap();
    assert!(report.contains("final (πN on ψN)"), "{report}");
    let e = &ra["evaluations"];
    let d = &ra["decomposition"];
    let sum = d["control"].as_f64().unwrap() + d["morphology"].as_f64().unwrap();
    assert!((sum - d["delta"].as_f64().unwrap()).abs() < 1e-9);
    assert!(
        (d["delta"].as_f64().unwrap()
            - (e["pin_psin"].as_f64().unwrap() - e["pi0_psi0"].as_f64().unwrap()))
        .abs()
            < 1e-12
    );

    // TensorBoard: the buffer's best per iteration, as in the result's curve.
    let scalars =
        robocraft_agents::run::tensorboard::read_dir_scalars(&a.join("tensorboard")).unwrap();
    let best: Vec<(u64, f32)> = scalars
        .iter()
        .filter(|r| r.tag == "codesign/best")
        .map(|r| (r.step, r.value))
        .collect();
    let curve: Vec<(u64, f32)> = ra["curve"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["iteration"].as_u64().unwrap(),
                c["best"].as_f64().unwrap() as f32,
            )
        })
        .collect();
    assert_eq!(best, curve);
    assert_eq!(
        scalars
            .iter()
            .filter(|r| r.tag.starts_with("codesign/sample_"))
            .count(),
        13,
        "ψ0 and N_i × N_r × N_s sample scores"
    );

    // 2. The same seed gives the same result.
    let b = tmp.path().join("b");
    let args: Vec<String> = with(&b);
    run_to_end(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(result_of(&b), ra, "two runs with one seed differ");

    // 3. SIGKILL at several points, resume each time: the same result.
    let c = tmp.path().join("c");
    let args: Vec<String> = with(&c);
    type KillPoint = fn(&serde_json::Value) -> bool;
    let kill_when: [(&str, KillPoint); 7] = [
        ("mid-evaluation", |s| {
            s["evaluations_done"].as_u64().unwrap_or(0) >= 2 && s["stage"] == "Sample"
        }),
        ("mid-finetune", |s| s["stage"] == "Finetune"),
        ("mid-guard", |s| {
            s["stage"] == "Guard" && s["guard_before"].as_array().is_some_and(|g| !g.is_empty())
        }),
        ("mid-selection", |s| {
            s["stage"] == "Final"
                && s["selection_returns"]
                    .as_array()
                    .is_some_and(|r| !r.is_empty())
        }),
        ("mid-final-finetune", |s| {
            s["stage"] == "Final"
                && s["selection_returns"]
                    .as_array()
                    .is_some_and(|r| r.len() == 3)
                && s["final_finetuned"].is_null()
        }),
        ("mid-final-guard", |s| {
            !s["final_finetuned"].is_null()
                && s["guard_before"].as_array().is_some_and(|g| !g.is_empty())
        }),
        ("final evaluations", |s| s["final_finetune_done"] == true),
    ];
    let mut first = true;
    for (what, cond) in kill_when.iter() {
        let mut child = if first {
            codesign(&args.iter().map(String::as_str).collect::<Vec<_>>())
                .spawn()
                .unwrap()
        } else {
            codesign(&["--resume", c.to_str().unwrap()])
                .spawn()
                .unwrap()
        };
        first = false;
        let t = Instant::now();
        loop {
            if let Some(s) = state_of(&c)
                && cond(&s)
            {
                // Let it get into the stage's work before the kill.
                std::thread::sleep(Duration::from_millis(150));
                break;
            }
            if child.try_wait().unwrap().is_some() {
                panic!("the run finished before the kill point '{what}'");
            }
            assert!(
                t.elapsed() < Duration::from_secs(300),
                "no '{what}' within 5 minutes"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        assert!(
            !c.join("result.json").exists() || *what == "final evaluations",
            "killed at {what}"
        );
    }
    run_to_end(&["--resume", c.to_str().unwrap()]);
    assert_eq!(
        result_of(&c),
        ra,
        "the resumed run differs from the uninterrupted one"
    );

    // 4. Resume is strict: a flag that would change the run, or an edited
    // config.toml, is refused, naming the setting.
    let out = codesign(&["--resume", c.to_str().unwrap(), "--seed", "4"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("--seed"), "{e}");
    let cfg_path = c.join("config.toml");
    let text = std::fs::read_to_string(&cfg_path).unwrap();
    std::fs::write(&cfg_path, text.replace("seed = 3", "seed = 5")).unwrap();
    let (code, e) = resume(&c);
    assert_eq!(code, Some(1), "{e}");
    assert!(
        e.contains("changed since the run started") && e.contains("seed: 3 → 5"),
        "{e}"
    );

    // 5. So is a hand-edited state.json or searcher snapshot: each file the
    // run resumes from carries a seal of its content.
    std::fs::write(&cfg_path, &text).unwrap();
    let snapshot = std::fs::read_dir(c.join("searcher"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .expect("a searcher snapshot");
    for file in [c.join("state.json"), snapshot] {
        let original = std::fs::read_to_string(&file).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
        assert!(
            v.get("sha256_of_the_rest").is_some(),
            "{} is sealed",
            file.display()
        );
        v["edited_by_hand"] = serde_json::Value::Bool(true);
        std::fs::write(&file, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let (code, e) = resume(&c);
        assert_eq!(code, Some(1), "{e}");
        assert!(
            e.contains(file.file_name().unwrap().to_str().unwrap())
                && e.contains("was changed after this program wrote it"),
            "{e}"
        );
        // A seal deleted is no way round it: a file without one is refused.
        v.as_object_mut().unwrap().remove("sha256_of_the_rest");
        std::fs::write(&file, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let (code, e) = resume(&c);
        assert_eq!(code, Some(1), "{e}");
        assert!(e.contains("has no sha256_of_the_rest"), "{e}");
        std::fs::write(&file, original).unwrap();
    }
    // Nor is a state (sealed as this program would) that drops the settings
    // the run started with: strict resume cannot be switched off.
    let state_path = c.join("state.json");
    let original = std::fs::read_to_string(&state_path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
    v.as_object_mut().unwrap().remove("sha256_of_the_rest");
    v["config_text"] = serde_json::Value::Null;
    robocraft_fsutil::write_json_sealed(&state_path, &v).unwrap();
    let (code, e) = resume(&c);
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("records no config_text"), "{e}");
    std::fs::write(&state_path, &original).unwrap();
    // Nor another run's searcher snapshot, sealed as it is: run a's, at the
    // version c's state points to, names run a.
    let version = v["searcher_version"].as_u64().unwrap();
    let name = |dir: &Path| dir.join("searcher").join(format!("{version:08}.json"));
    let (ours, theirs) = (name(&c), name(&a));
    let kept = std::fs::read(&ours).unwrap();
    std::fs::copy(&theirs, &ours).unwrap();
    let (code, e) = resume(&c);
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("not to this run"), "{e}");
    std::fs::write(&ours, kept).unwrap();

    // 6. The one setting a resume takes: what a diverging step does (a run
    // stopped by a diverging design could not go on otherwise).
    let relaxed = text.replace("on_unstable = \"error\"", "on_unstable = \"end_episode\"");
    assert_ne!(relaxed, text, "config.toml records on_unstable");
    std::fs::write(&cfg_path, &relaxed).unwrap();
    let (code, e) = resume(&c);
    assert_eq!(code, Some(0), "{e}");
    assert_eq!(result_of(&c), ra, "taking on_unstable changed the result");
    std::fs::write(&cfg_path, relaxed.replace("seed = 3", "seed = 5")).unwrap();
    let (code, e) = resume(&c);
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("seed: 3 → 5"), "{e}");
}

#[test]
fn bad_configs_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let fail = |args: &[&str]| -> String {
        let out = codesign(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} must fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = fail(&[
        "--searcher",
        "genetic",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert!(
        e.contains("genetic") && e.contains("evo") && e.contains("cmaes"),
        "{e}"
    );
    for (toml, needle) in [
        ("iterations = 0\n", "iterations"),
        ("buffer_size = 9\nrounds = 1\nsamples = 4\n", "buffer_size"),
        ("eval_episodes = 0\n", "eval_episodes"),
        ("select_z = -1.0\n", "select_z"),
        ("[finetune]\nsteps = 0\n", "finetune.steps"),
        ("[finetune]\nactor_lr = -0.001\n", "finetune.actor_lr"),
        ("[finetune]\ncritic_lr = inf\n", "finetune.critic_lr"),
        ("[finetune]\nbase_share = 1.0\n", "finetune.base_share"),
        (
            "[finetune]\nexplore_log_std = 3.0\n",
            "finetune.explore_log_std",
        ),
        ("[finetune]\nent_coef = 0.0\n", "finetune.ent_coef"),
        ("[finetune]\nanchor = -1.0\n", "finetune.anchor"),
        (
            "[finetune]\nsteps = 100\ncritic_warmup = 50\nlearning_starts = 10\nreplay_size = 100\nactor_lr_ramp = 60\n",
            "finetune.actor_lr_ramp",
        ),
        ("[finetune]\nstepz = 10\n", "stepz"),
        // `[final_finetune]` takes `[finetune]`'s keys and names its own.
        ("[final_finetune]\nsteps = 0\n", "final_finetune.steps"),
        (
            "[final_finetune]\nactor_lr = 2.0\n",
            "final_finetune.actor_lr",
        ),
        ("[final_finetune]\nstepz = 10\n", "stepz"),
        ("[finetune]\naccept = \"sometimes\"\n", "sometimes"),
        // Searcher sections come from the registry: an unknown one, or an
        // unknown field or bad value in a known one, is named.
        ("[searchers.ga]\npopulation = 5\n", "[searchers.ga]"),
        ("[searchers.evo]\npopulaton = 5\n", "populaton"),
        ("[searchers.evo]\npopulation = 1\n", "population = 1"),
        (
            "[searchers.cmaes]\nsigma0 = \"wide\"\n",
            "[searchers.cmaes]",
        ),
    ] {
        let p = tmp.path().join("bad.toml");
        std::fs::write(&p, toml).unwrap();
        let e = fail(&[
            "--config",
            p.to_str().unwrap(),
            "--out",
            tmp.path().join("y").to_str().unwrap(),
        ]);
        assert!(e.contains(needle), "{toml}: {e}");
    }
    let p = tmp.path().join("typo.toml");
    std::fs::write(&p, "iteratoins = 3\n").unwrap();
    let e = fail(&[
        "--config",
        p.to_str().unwrap(),
        "--out",
        tmp.path().join("z").to_str().unwrap(),
    ]);
    assert!(e.contains("iteratoins"), "{e}");
    let e = fail(&["--resume", tmp.path().join("nothing").to_str().unwrap()]);
    assert!(e.contains("not a co-design run folder"), "{e}");
}

/// `robocraft codesign --robot path/to/profile.toml` with its output
/// redirected: progress lines as it goes, and the report at the end, its
/// files named by the robot's folder; `robocraft report` on the run folder
/// writes the same.
#[test]
fn a_profile_path_robot_gets_its_report_and_redirected_output_shows_progress() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    let pi0 = small_policy(tmp.path(), "pi0", 1);
    let cfg = tmp.path().join("tinier.toml");
    std::fs::write(
        &cfg,
        "iterations = 2\nrounds = 1\nsamples = 2\nbuffer_size = 1\neval_episodes = 1\n\
         final_episodes = 2\nenvs = 2\nthreads = 2\n\
         [env]\nepisode_seconds = 0.5\n\
         [finetune]\nsteps = 100\ncritic_warmup = 0\nlearning_starts = 50\nreplay_size = 100\n",
    )
    .unwrap();
    let profile = robocraft_env::robots::assets_dir().join("robots/bez1/profile.toml");
    let run = tmp.path().join("run");
    let out = run_to_end(&[
        "--robot",
        profile.to_str().unwrap(),
        "--policy",
        pi0.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    for line in [
        "6 evaluations",
        "iteration 0: buffer best",
        "iteration 1: buffer best",
        "finetuning iteration 0",
        "final evaluations over 2 falls",
        "report:",
    ] {
        assert!(stdout.contains(line), "no '{line}' in:\n{stdout}");
    }
    for f in [
        "curve_bez1.png",
        "parameters_bez1_evo.png",
        "decomposition.png",
        "report.md",
    ] {
        assert!(run.join("report").join(f).is_file(), "report/{f} missing");
    }
    let again = tmp.path().join("again");
    let report = Command::new(exe())
        .args([
            "report",
            run.to_str().unwrap(),
            "--out",
            again.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let report = common::succeeded(report);
    assert!(
        String::from_utf8_lossy(&report.stdout).contains("![curve_bez1.png](curve_bez1.png)"),
        "{}",
        String::from_utf8_lossy(&report.stdout)
    );
    assert!(again.join("curve_bez1.png").is_file());
}

/// Two `codesign` processes started together on one folder: one runs to
/// its end, the other stops at once with an error naming the holder, and
/// the folder holds one run (its config and result agree).
#[test]
fn two_runs_on_one_folder_give_one_run_and_one_clear_error() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    let pi0 = small_policy(tmp.path(), "pi0", 2);
    let cfg = tmp.path().join("race.toml");
    std::fs::write(
        &cfg,
        "iterations = 1\nrounds = 1\nsamples = 2\nbuffer_size = 1\neval_episodes = 1\n\
         final_episodes = 1\nenvs = 2\nthreads = 1\n[env]\nepisode_seconds = 0.5\n\
         [finetune]\nenabled = false\n",
    )
    .unwrap();
    let run = tmp.path().join("run");
    let start = |seed: &str| {
        codesign(&[
            "--robot",
            ROBOT,
            "--policy",
            pi0.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--seed",
            seed,
            "--out",
            run.to_str().unwrap(),
        ])
        .spawn()
        .unwrap()
    };
    let (a, b) = (start("1"), start("2"));
    let outs = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
    let ok: Vec<_> = outs.iter().filter(|o| o.status.success()).collect();
    let failed: Vec<_> = outs.iter().filter(|o| !o.status.success()).collect();
    assert_eq!(ok.len(), 1, "exactly one run must go on");
    let e = String::from_utf8_lossy(&failed[0].stderr);
    assert_eq!(failed[0].status.code(), Some(1), "{e}");
    assert!(
        e.contains("process") || e.contains("holds a run already"),
        "the second writer's error must name the holder or the run: {e}"
    );
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let result = result_of(&run);
    let seed = result["seed"].as_u64().unwrap();
    assert!(config.contains(&format!("seed = {seed}")), "{config}");
}
