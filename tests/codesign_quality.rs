//! What a co-design run is for: a better robot, measured honestly.
//!
//! One seeded `quick` run on bundled bez1 (the demo's settings, 2 minutes)
//! is shared by the tests below. It starts from the distilled π0
//! (`assets/policy_distilled`), the shipped policy until the π0 trained
//! from scratch replaced it: from that stronger π0 a quick run keeps π0 and
//! ψ0 on most seeds (ΔJ = 0, the guard and the selection doing their work;
//! docs/learning_per_cpu_hour.md § The from-scratch π0 as the default), so
//! what a run is for, a gain, is tested where three iterations can find
//! one. It must end with ΔJ above a stated margin on held-out falls, its held-out falls must
//! be disjoint from every fall the search, the guard, the selection of ψN
//! and the finetuning saw, its searcher must have searched, and its ψN must
//! follow the selection's rule. A second run finetunes with a destructive
//! learning rate: `accept = "if_better"` must never keep a policy that
//! scored lower on the guard; it also selects ψN with a margin.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use robocraft_env::fall_recovery::FallId;

mod common;

use common::{exe, skip_without, succeeded};

const ROBOT: &str = "bez1";

/// ΔJ must exceed this on the held-out falls (returns of 5 s episodes are
/// 0-100; the distilled π0 scores 29.08 on this run's 50 held-out falls):
/// a run that only matched the base would fail.
const MARGIN: f64 = 0.5;

/// A seeded `quick` co-design run of the evolutionary searcher on
/// [`ROBOT`] into `out`, with `extra` arguments; its `result.json`.
fn quick_evo_codesign(extra: &[&str], out: &Path) -> serde_json::Value {
    let out_s = out.to_str().unwrap();
    succeeded(
        Command::new(exe())
            .arg("codesign")
            .args(["--robot", ROBOT, "--searcher", "evo", "--preset", "quick"])
            .args(extra)
            .args(["--out", out_s])
            .output()
            .unwrap(),
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap()
}

/// The shared quick run's folder and result (`None`: bez1 is absent).
fn quick_run() -> Option<&'static (PathBuf, serde_json::Value)> {
    static RUN: OnceLock<Option<(PathBuf, serde_json::Value)>> = OnceLock::new();
    RUN.get_or_init(|| {
        if skip_without(ROBOT) {
            return None;
        }
        let dir = tempfile::tempdir().unwrap().keep().join("quick");
        let distilled = robocraft_env::robots::assets_dir().join("policy_distilled");
        let distilled = distilled.to_str().unwrap();
        let result = quick_evo_codesign(&["--seed", "0", "--policy", distilled], &dir);
        Some((dir, result))
    })
    .as_ref()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn a_seeded_quick_run_on_bez1_improves_the_robot_on_held_out_falls() {
    let Some((_, r)) = quick_run() else { return };
    let e = &r["evaluations"];
    let delta = f(&r["decomposition"]["delta"]);
    assert!(
        delta > MARGIN,
        "ΔJ = {delta} (J(π0, ψ0) {} → J(πN, ψN) {}) over {} held-out falls: not above {MARGIN}",
        e["pi0_psi0"],
        e["pin_psin"],
        r["final_episodes"]
    );
    let d = &r["decomposition"];
    let sum = f(&d["control"]) + f(&d["morphology"]);
    assert!((sum - delta).abs() < 1e-9);
}

#[test]
fn held_out_falls_are_disjoint_from_search_guard_and_finetuning_falls() {
    let Some((dir, r)) = quick_run() else { return };
    let falls = &r["falls"];
    let set = |v: &serde_json::Value| -> Vec<FallId> {
        robocraft_codesign::FallSet {
            seed: v["seed"].as_u64().unwrap(),
            episodes: v["episodes"].as_u64().unwrap() as usize,
        }
        .fall_ids()
    };
    let held_out = set(&falls["held_out"]);
    assert_eq!(
        held_out.len(),
        r["final_episodes"].as_u64().unwrap() as usize
    );
    let mut seen: Vec<FallId> = Vec::new();
    for s in falls["search"].as_array().unwrap() {
        seen.extend(set(s));
    }
    let guards = falls["guard"].as_array().unwrap();
    assert!(!guards.is_empty(), "the quick preset guards its finetuning");
    for s in guards {
        seen.extend(set(s));
    }
    let selection = &falls["selection"];
    assert!(
        selection.is_object(),
        "the quick preset selects ψN: {falls}"
    );
    seen.extend(set(selection));
    // Finetuning starts from the env's training pool: every index of its seed.
    let pool_seed = falls["training_pool_seed"].as_u64().unwrap();
    let pool_size = falls["training_pool_size"].as_u64().unwrap();
    seen.extend((0..pool_size).map(|index| FallId {
        seed: pool_seed,
        index,
    }));
    for h in &held_out {
        assert!(
            !seen.contains(h),
            "held-out fall {h:?} was also used in the run"
        );
        // Distinct ids could still give one fall if their generators met:
        // the generator's seed is a function of (pool seed, index).
        assert!(
            seen.iter().all(|s| s.seed != h.seed),
            "held-out pool seed {} is shared",
            h.seed
        );
    }
    // The iteration files record the same search falls the result lists.
    for (i, s) in falls["search"].as_array().unwrap().iter().enumerate() {
        let file: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("iterations/{i:04}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(&file["summary"]["search_falls"], s);
    }
    // Each iteration draws new search falls.
    let seeds: Vec<u64> = falls["search"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["seed"].as_u64().unwrap())
        .collect();
    let mut unique = seeds.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), seeds.len(), "{seeds:?}");
}

#[test]
fn the_quick_runs_searcher_searched_and_each_iteration_records_its_policy_choice() {
    let Some((_, r)) = quick_run() else { return };
    let p = &r["search_progress"];
    assert!(
        p["count"].as_u64().unwrap() >= 1,
        "the evolutionary searcher made no generation step: {p}"
    );
    for c in r["curve"].as_array().unwrap() {
        let ft = &c["finetune"];
        assert!(ft["accepted"].is_boolean(), "{c}");
        let gain = f(&ft["guard_after"]) - f(&ft["guard_before"]);
        let margin = f(&ft["guard_margin"]);
        assert!(gain.is_finite() && margin >= 0.0, "{ft}");
        // Kept exactly when the paired gain reached the margin (the rule of
        // paired::guard_decision), away from rounding at the boundary.
        if (gain - margin).abs() > 1e-9 {
            assert_eq!(ft["accepted"].as_bool().unwrap(), gain > margin, "{ft}");
        }
    }
}

/// ψN is ψ0 unless a buffer member's paired gain over ψ0 on the selection
/// falls clears its margin (`select_z` standard errors): checked from what
/// `result.json` records (the difference of two means over the same falls
/// is the mean of their paired differences). Which member wins among those
/// that clear is `paired::tests`' to check.
fn assert_selection_follows_its_rule(r: &serde_json::Value) {
    let scores: Vec<f64> = r["selection"].as_array().unwrap().iter().map(f).collect();
    let margins: Vec<f64> = r["selection_margins"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert_eq!(margins.len() + 1, scores.len(), "{r}");
    let z = f(&r["select_z"]);
    assert!(margins.iter().all(|m| *m >= 0.0 && (z > 0.0 || *m == 0.0)));
    let bounds: Vec<f64> = scores[1..]
        .iter()
        .zip(&margins)
        .map(|(s, m)| s - scores[0] - m)
        .collect();
    let best = bounds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if best != 0.0 && best.abs() < 1e-9 {
        return; // on the boundary: rounding decides (0 exactly is ψ0 itself in the buffer)
    }
    let moved = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| (f(&p["optimised"]) - f(&p["initial"])).abs() > 1e-12);
    assert_eq!(
        moved,
        best > 0.0,
        "ψN must differ from ψ0 exactly when a member's gain clears its margin: \
         selection {scores:?}, margins {margins:?}, z {z}"
    );
    let e = &r["evaluations"];
    if best <= 0.0 {
        assert_eq!(f(&e["pi0_psin"]), f(&e["pi0_psi0"]), "ψ0 kept: {e}");
    }
}

#[test]
fn the_quick_run_keeps_psi0_unless_a_member_beats_it_on_the_selection_falls() {
    let Some((_, r)) = quick_run() else { return };
    assert_selection_follows_its_rule(r);
}

/// A seeded quick run on [`ROBOT`] in `tmp` whose finetunings wreck the
/// policy: Adam at learning rate 0.1 on the actor, from the first update,
/// with the anchor off, so the finetuned policy saturates its actions and
/// cannot get up. `top` and `finetune` are more lines for the config's top
/// level and its `[finetune]`. Its `result.json`.
fn wrecking_finetune_run(tmp: &Path, top: &str, finetune: &str) -> serde_json::Value {
    let cfg = tmp.join("wrecking.toml");
    std::fs::write(
        &cfg,
        format!(
            "iterations = 2\neval_episodes = 4\nfinal_episodes = 4\nselect_episodes = 8\n\
             {top}[finetune]\nsteps = 300\nactor_lr = 0.1\ncritic_warmup = 0\nlearning_starts = 20\n\
             accept = \"if_better\"\nguard_episodes = 4\nanchor = 0.0\n{finetune}"
        ),
    )
    .unwrap();
    quick_evo_codesign(&["--config", cfg.to_str().unwrap()], &tmp.join("run"))
}

/// Each iteration's finetuning record in a run's `result.json`, in order.
fn finetune_records(r: &serde_json::Value) -> Vec<&serde_json::Value> {
    r["curve"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| &c["finetune"])
        .collect()
}

#[test]
fn if_better_never_keeps_a_finetuning_that_lowers_the_guard_score() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    let r = wrecking_finetune_run(tmp.path(), "select_z = 1.0\n", "");
    let records = finetune_records(&r);
    let mut lowered = 0;
    for ft in &records {
        let gain = f(&ft["guard_after"]) - f(&ft["guard_before"]);
        if gain < 0.0 {
            lowered += 1;
            assert_eq!(
                ft["accepted"], false,
                "a policy that scored lower was kept: {ft}"
            );
        }
        if ft["accepted"] == true {
            assert!(gain >= f(&ft["guard_margin"]), "{ft}");
        }
    }
    // The learning rate did destroy: else this test would test nothing.
    assert!(
        lowered >= 1,
        "no finetuning lowered the guard score: {records:?}"
    );
    // With every finetuning rejected, πN is π0 itself: the same scores on the
    // same held-out falls.
    if records.iter().all(|ft| ft["accepted"] == false) {
        let e = &r["evaluations"];
        assert_eq!(e["pin_psi0"], e["pi0_psi0"]);
        assert_eq!(e["pin_psin"], e["pi0_psin"]);
        assert_eq!(f(&r["decomposition"]["control"]), 0.0);
    }
    // This run selects ψN with a margin, the shared quick run without.
    assert_eq!(f(&r["select_z"]), 1.0);
    assert_selection_follows_its_rule(&r);
}

#[test]
fn keep_best_gives_back_the_policy_a_wrecking_finetuning_started_from() {
    let Some(tmp) = common::tempdir_for(ROBOT) else {
        return;
    };
    // The wrecking finetuning's checkpoints scored every 100 env steps on 4 falls: each one
    // saturates its actions, so the best is the policy it started from,
    // which the loop then keeps without a guard.
    let r = wrecking_finetune_run(
        tmp.path(),
        "",
        "keep_best_every = 100\nkeep_best_falls = 4\n",
    );
    let records = finetune_records(&r);
    let mut started_from = 0;
    for ft in &records {
        let at = ft["kept_checkpoint"]
            .as_u64()
            .unwrap_or_else(|| panic!("{ft}"));
        assert!(at <= 300 && (at == 0 || at % 100 == 0), "{ft}");
        if at == 0 {
            started_from += 1;
            // π_i came back: kept without a guard scoring it against itself.
            assert_eq!(ft["accepted"], false, "{ft}");
            assert!(ft["guard_after"].is_null(), "{ft}");
        }
    }
    assert!(
        started_from >= 1,
        "every wrecking finetuning kept a later checkpoint: {records:?}"
    );
    // With every finetuning giving π_i back, πN is π0 itself.
    if started_from == records.len() {
        let e = &r["evaluations"];
        assert_eq!(e["pin_psin"], e["pi0_psin"]);
        assert_eq!(f(&r["decomposition"]["control"]), 0.0);
    }
}
