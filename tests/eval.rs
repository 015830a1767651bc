//! `robocraft eval --episodes-csv`: one row per fall, agreeing with the
//! summary table the same run writes.

mod common;

use std::process::Command;

use common::{exe, skip_without, succeeded};

const EPISODES: usize = 6;

#[test]
fn episodes_csv_rows_add_up_to_the_summary() {
    if skip_without("bez3") || skip_without("sigmaban") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("episodes.csv");
    let md = tmp.path().join("eval.md");
    succeeded(
        Command::new(exe())
            .args(["eval", "--robot", "bez3,sigmaban", "--seed", "3"])
            .args(["--episodes", &EPISODES.to_string(), "--episodes-csv"])
            .arg(&csv)
            .arg("--markdown")
            .arg(&md)
            .output()
            .unwrap(),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("robot,episode,start_pitch_deg,return,length,success,final_head_ratio,terminated")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 2 * EPISODES, "{text}");
    let table = std::fs::read_to_string(&md).unwrap();
    for (r, robot) in ["bez3", "sigmaban"].iter().enumerate() {
        let mine = &rows[r * EPISODES..(r + 1) * EPISODES];
        let mut pitches = Vec::new();
        let (mut sum, mut successes) = (0.0, 0);
        for (i, row) in mine.iter().enumerate() {
            assert_eq!(row[0], *robot);
            assert_eq!(row[1], i.to_string());
            let pitch: f64 = row[2].parse().unwrap();
            assert!(pitch.abs() <= 180.0, "{row:?}");
            pitches.push(pitch);
            let ret: f64 = row[3].parse().unwrap();
            let length: usize = row[4].parse().unwrap();
            let success = row[5] == "1";
            let ratio: f64 = row[6].parse().unwrap();
            // 10 s episodes at 20 Hz: only the termination rule ends one early.
            assert!(length <= 200, "{row:?}");
            assert_eq!(row[7] == "1", length < 200, "{row:?}");
            // Success is the head ending within 20 % of the standing height.
            if (ratio - 1.0).abs() > 0.201 {
                assert!(!success, "{row:?}");
            } else if (ratio - 1.0).abs() < 0.199 {
                assert!(success, "{row:?}");
            }
            sum += ret;
            successes += usize::from(success);
        }
        // Random falls leave the robot on its front or its back.
        let spread = pitches.iter().cloned().fold(f64::MIN, f64::max)
            - pitches.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread > 10.0, "start pitches {pitches:?}");
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {robot} |")))
            .unwrap_or_else(|| panic!("no row for {robot} in\n{table}"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let mean = sum / EPISODES as f64;
        let shown: f64 = cells[2].split(' ').next().unwrap().parse().unwrap();
        assert!((mean - shown).abs() < 0.006, "{mean} against {line}");
        let rate = format!("{:.0} %", 100.0 * successes as f64 / EPISODES as f64);
        assert_eq!(cells[3], rate, "{line}");
    }
}

#[test]
fn a_convention_mismatch_is_refused_naming_both() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    // An untrained checkpoint has no record: it counts as delayed.
    let policy = common::small_policy(tmp.path(), "p", 1);
    let run = |extra: &[&str]| {
        Command::new(exe())
            .args([
                "eval",
                "--robot",
                "bez1",
                "--episodes",
                "1",
                "--episode-seconds",
                "0.5",
            ])
            .arg("--policy")
            .arg(&policy)
            .args(extra)
            .output()
            .unwrap()
    };
    let refused = run(&["--observation", "reference"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("observation = \"delayed\"") && err.contains("observation = \"reference\""),
        "{err}"
    );
    succeeded(run(&[]));
    succeeded(run(&[
        "--observation",
        "reference",
        "--allow-observation-mismatch",
    ]));
    let bad = run(&["--observation", "late"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("\"reference\" or \"delayed\""));
}

#[test]
fn a_checkpoint_of_another_task_is_a_clear_error_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let mut c = robocraft_agents::AgentConfig::crossq();
    c.actor_hidden = vec![8];
    c.critic_hidden = vec![8];
    let pendulum = robocraft_agents::Agent::new(c, 3, vec![-2.0], vec![2.0]).unwrap();
    let dir = tmp.path().join("pendulum");
    robocraft_agents::run::save_agent(&pendulum, &dir).unwrap();
    for command in [
        &["eval", "--robot", "bez1", "--episodes", "1"][..],
        &["codesign", "--robot", "bez1"][..],
    ] {
        let mut cmd = Command::new(exe());
        cmd.args(command).arg("--policy").arg(&dir);
        if command[0] == "codesign" {
            cmd.arg("--out").arg(tmp.path().join("run"));
        }
        let out = cmd.output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{command:?}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("3-d observations") && err.contains("another task"),
            "{err}"
        );
    }
}
