//! Sharp edges of the command line (issue 46): output into a closed pipe
//! ends the process quietly instead of panicking, and `codesign` without a
//! run folder is refused instead of starting a run into `./runs/`.

mod common;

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
