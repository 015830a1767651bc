//! `robocraft export`: a weights-only checkpoint acts as the checkpoint it
//! came from, without Adam's moments, and bad input is a clear error.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{eval_figures, exe, small_policy, succeeded};

fn export(from: &Path, to: &Path) -> Output {
    Command::new(exe())
        .arg("export")
        .arg(from)
        .arg("--out")
        .arg(to)
        .output()
        .unwrap()
}

#[test]
fn exported_policy_acts_as_its_checkpoint() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let full = small_policy(tmp.path(), "full", 2);
    let light = tmp.path().join("light");
    succeeded(export(&full, &light));
    assert!(light.join("weights.safetensors").exists());
    assert!(!light.join("optimizer.safetensors").exists());
    assert_eq!(eval_figures(&full), eval_figures(&light));

    let same = export(&full, &full);
    let e = String::from_utf8_lossy(&same.stderr);
    assert!(
        !same.status.success() && e.contains("is the same path as the checkpoint"),
        "{e}"
    );
    assert!(full.join("optimizer.safetensors").exists());

    let missing = export(&tmp.path().join("nowhere"), &tmp.path().join("x"));
    let e = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success() && e.contains("nowhere"), "{e}");
}
