//! What a co-design run shows while it runs and after: progress lines read
//! from a pipe with no long silence in the final stages (the heartbeat,
//! `ROBOCRAFT_PROGRESS_SECONDS`), the finetuning's curves and the held-out
//! J in its TensorBoard, `machine.json`, the per-fall held-out returns in
//! `result.json`, and a report whose caption counts the moved parameters as
//! the CLI does and whose get-ups come from the fall with the largest gain.
//!
//! π0 is a small CrossQ agent saved untrained: the run is tested for what
//! it shows, not for the policy's quality.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{exe, small_policy};
use robocraft_codesign::report::fixed;

/// Heartbeat interval of the test run (s).
const BEAT: u64 = 1;

fn tiny_config(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("tiny.toml");
    // Selection and final evaluations long enough (hundreds of episodes)
    // to outlast the heartbeat interval several times over.
    std::fs::write(
        &p,
        "iterations = 2\nrounds = 1\nsamples = 2\nbuffer_size = 1\neval_episodes = 2\n\
         final_episodes = 96\nselect_episodes = 160\nenvs = 2\nthreads = 2\n\
         [env]\nepisode_seconds = 1.0\n\
         [finetune]\nsteps = 120\ncritic_warmup = 0\nlearning_starts = 40\nreplay_size = 120\n\
         log_every = 20\n",
    )
    .unwrap();
    p
}

#[test]
fn a_piped_run_never_goes_silent_and_its_tensorboard_report_and_machine_record_show_the_result() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let pi0 = small_policy(tmp.path(), "pi0", 2);
    let cfg = tiny_config(tmp.path());
    let run = tmp.path().join("run");
    let mut child = Command::new(exe())
        .args([
            "codesign",
            "--robot",
            "bez1",
            "--searcher",
            "evo",
            "--seed",
            "1",
        ])
        .arg("--policy")
        .arg(&pi0)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .env("ROBOCRAFT_PROGRESS_SECONDS", BEAT.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Each line with the time it arrived through the pipe.
    let stdout = child.stdout.take().unwrap();
    let lines: Vec<(Instant, String)> = BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .map(|l| (Instant::now(), l))
        .collect();
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let text: String = lines.iter().map(|(_, l)| format!("{l}\n")).collect();
    assert!(status.success(), "codesign failed:\n{err}\n{text}");

    // 1. Progress: from the selection of ψN to the headline, never more
    // than the interval (plus scheduling slack) without a line, and the
    // heartbeat names the phase it is in.
    let first = lines
        .iter()
        .position(|(_, l)| l.contains("selecting ψN"))
        .unwrap_or_else(|| panic!("no selection stage line in:\n{text}"));
    let last = lines
        .iter()
        .position(|(_, l)| l.contains("J(π0, ψ0) ="))
        .unwrap_or_else(|| panic!("no headline in:\n{text}"));
    let stage_time = lines[last].0 - lines[first].0;
    let longest = lines[first..=last]
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .max()
        .unwrap_or_default();
    assert!(
        longest <= Duration::from_secs(BEAT) + Duration::from_millis(1500),
        "{longest:?} without a progress line during selection and final evaluations:\n{text}"
    );
    assert!(
        stage_time > Duration::from_secs(3 * BEAT),
        "the final stages took {stage_time:?}: too short to test the heartbeat; lengthen them"
    );
    for phase in ["still selecting ψN", "still final evaluation"] {
        assert!(text.contains(phase), "no heartbeat '{phase}' in:\n{text}");
    }
    for stage in [
        "final evaluation 1 of 4: J(π0, ψ0) over 96 held-out falls",
        "final evaluation 4 of 4: J(πN, ψN)",
    ] {
        assert!(text.contains(stage), "no '{stage}' in:\n{text}");
    }

    // 2. TensorBoard: the finetuning trainer's curves on a continuous axis
    // (iteration 1 after iteration 0), the per-iteration guard-free
    // finetuning figures and the held-out J.
    let scalars = robocraft_agents::run::tensorboard::read_dir_scalars(&run.join("tensorboard"))
        .expect("the run's TensorBoard events are readable");
    let steps_of = |prefix: &str| -> Vec<u64> {
        scalars
            .iter()
            .filter(|r| r.tag.starts_with(prefix))
            .map(|r| r.step)
            .collect()
    };
    let finetune: Vec<&str> = scalars
        .iter()
        .map(|r| r.tag.as_str())
        .filter(|t| t.starts_with("finetune/train/"))
        .collect();
    assert!(
        !finetune.is_empty(),
        "no finetune/train/* tags; tags: {:?}",
        scalars
            .iter()
            .map(|r| &r.tag)
            .collect::<std::collections::BTreeSet<_>>()
    );
    // log_every = 20 over 120 steps: several points per iteration, and
    // iteration 1's start after iteration 0's end (stride 120 + 2 x 2).
    let ft_steps = steps_of("finetune/train/");
    assert!(ft_steps.iter().any(|&s| s <= 120), "{ft_steps:?}");
    assert!(ft_steps.iter().any(|&s| s > 124), "{ft_steps:?}");
    for tag in [
        "codesign/best",
        "codesign/finetune_kept",
        "heldout/J_pi0_psi0",
        "heldout/J_pin_psin",
    ] {
        assert!(
            scalars.iter().any(|r| r.tag == tag),
            "no TensorBoard tag {tag}"
        );
    }
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("result.json")).unwrap()).unwrap();
    let held = scalars
        .iter()
        .find(|r| r.tag == "heldout/J_pin_psin")
        .unwrap();
    assert_eq!(
        held.step, 2,
        "the held-out J is logged after the last iteration"
    );
    let j = result["evaluations"]["pin_psin"].as_f64().unwrap();
    assert!((held.value as f64 - j).abs() <= 1e-4 * j.abs().max(1.0));

    // 3. machine.json: this session's CPU features and kernel path.
    let machine: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("machine.json")).unwrap()).unwrap();
    let session = &machine["sessions"][0];
    assert_eq!(session["command"], "codesign");
    assert_eq!(session["threads"], 2);
    assert!(session["gemm_kernels"].is_string() && session["cpu_model"].is_string());
    #[cfg(target_arch = "x86_64")]
    assert_eq!(
        session["cpu_features"]["avx2"].as_bool(),
        Some(std::arch::is_x86_feature_detected!("avx2"))
    );

    // 4. Per-fall held-out returns, whose means are the four evaluations.
    let per_fall = |case: &str| -> Vec<f64> {
        result["held_out_returns"][case]
            .as_array()
            .unwrap_or_else(|| panic!("no held_out_returns.{case}"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (before, after) = (per_fall("pi0_psi0"), per_fall("pin_psin"));
    assert_eq!(before.len(), 96);
    let mean = after.iter().sum::<f64>() / after.len() as f64;
    assert!((mean - j).abs() < 1e-9 * j.abs().max(1.0), "{mean} vs {j}");

    // 5. The report: the caption's count is the CLI's, and the get-ups come
    // from the fall with the largest paired gain, its returns in the caption.
    let cli_count = text
        .lines()
        .find_map(|l| {
            let end = l.find(" of their range")?;
            let start = l[..end].rfind('(')? + 1;
            Some(l[start..end + " of their range".len()].to_string())
        })
        .unwrap_or_else(|| panic!("no parameter count in the headline:\n{text}"));
    let out = tmp.path().join("report");
    let report = Command::new(exe())
        .arg("report")
        .arg(&run)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let report_err = String::from_utf8_lossy(&report.stderr);
    assert!(report.status.success(), "{report_err}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    if report_err.contains("no pictures of") {
        eprintln!("skipping the pictures' checks: {report_err}");
        return;
    }
    assert!(
        md.contains(&cli_count),
        "the CLI says '{cli_count}', the report's caption does not:\n{md}"
    );
    let gains: Vec<f64> = before.iter().zip(&after).map(|(b, a)| a - b).collect();
    let best = gains.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let k = gains.iter().position(|&g| g == best).unwrap();
    let caption = format!(
        "largest paired gain, fall {k}: return {} (π0 on ψ0) -> {} (πN on ψN)",
        fixed(before[k], 2),
        fixed(after[k], 2)
    );
    assert!(md.contains(&caption), "no '{caption}' in:\n{md}");
    assert!(
        md.contains("median paired gain") || gains.len() == 1,
        "{md}"
    );
    assert!(
        out.join(format!("getup_run1_bez1_evo_fall{k}_final.gif"))
            .is_file(),
        "no get-up GIF of fall {k}"
    );
}
