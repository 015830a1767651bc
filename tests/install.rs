//! A relocatable `robocraft` (issue 46): the binary copied out of the
//! checkout, and the install of `scripts/install.sh` (`make install`), each
//! started from another temporary folder with an empty environment, find
//! MuJoCo and the assets (robots, the shipped policy); an install whose
//! library is missing says so and how to fix it, instead of the loader's
//! bare "cannot open shared object file".

use std::path::Path;
use std::process::{Command, Output};

mod common;

use common::{exe, text};

/// `program args` in `cwd` with an empty environment (`vars` added).
fn run_clean(program: &Path, args: &[&str], cwd: &Path, vars: &[(&str, &Path)]) -> Output {
    let mut c = Command::new(program);
    c.args(args).current_dir(cwd).env_clear();
    for (k, v) in vars {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn checkout() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn copied_binary_runs_from_any_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let (solo, elsewhere) = (tmp.path().join("solo"), tmp.path().join("elsewhere"));
    std::fs::create_dir(&solo).unwrap();
    std::fs::create_dir(&elsewhere).unwrap();
    let copy = solo.join("robocraft");
    std::fs::copy(exe(), &copy).unwrap();
    let out = run_clean(&copy, &["robots"], &elsewhere, &[]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("sigmaban"), "{}", text(&out));
    // Loads a robot and simulates a fall.
    let out = run_clean(
        &copy,
        &[
            "rollout",
            "--robot",
            "bez1",
            "--policy",
            "zero",
            "--episodes",
            "1",
        ],
        &elsewhere,
        &[],
    );
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("mean return"), "{}", text(&out));
}

#[test]
fn installed_binary_runs_from_any_folder_and_names_a_missing_library() {
    let tmp = tempfile::tempdir().unwrap();
    let (prefix, elsewhere) = (tmp.path().join("prefix"), tmp.path().join("elsewhere"));
    std::fs::create_dir(&elsewhere).unwrap();
    let out = Command::new(checkout().join("scripts/install.sh"))
        .arg(&prefix)
        .env("ROBOCRAFT_BIN", exe())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let launcher = prefix.join("bin/robocraft");
    let home = prefix.join("lib/robocraft");

    let out = run_clean(&launcher, &["robots"], &elsewhere, &[]);
    assert!(out.status.success(), "{}", text(&out));
    let robots = format!(
        "Bundled robots live in {}",
        home.join("assets/robots").display()
    );
    assert!(text(&out).contains(&robots), "{}", text(&out));
    // The shipped policy is the installed copy, not the checkout's.
    let out = run_clean(
        &launcher,
        &["eval", "--robot", "bez1", "--episodes", "1"],
        &elsewhere,
        &[],
    );
    assert!(out.status.success(), "{}", text(&out));
    let policy = format!("policy {}", home.join("assets/policy").display());
    assert!(text(&out).starts_with(&policy), "{}", text(&out));

    // Without the library: a sentence that names it, where it was looked
    // for and how to fix it; the loader never runs.
    std::fs::remove_file(home.join("libmujoco.so.3.17.0")).unwrap();
    let out = run_clean(&launcher, &["robots"], &elsewhere, &[]);
    let t = text(&out);
    assert_eq!(out.status.code(), Some(127), "{t}");
    assert!(
        t.contains("libmujoco.so.3.17.0") && t.contains(&home.display().to_string()),
        "{t}"
    );
    assert!(
        t.contains("ROBOCRAFT_MUJOCO_DIR") && t.contains("scripts/install.sh"),
        "{t}"
    );
    assert!(!t.contains("cannot open shared object file"), "{t}");
    // ... and ROBOCRAFT_MUJOCO_DIR points it at one.
    let lib = checkout().join(".mujoco/lib");
    let out = run_clean(
        &launcher,
        &["robots"],
        &elsewhere,
        &[("ROBOCRAFT_MUJOCO_DIR", &lib)],
    );
    assert!(out.status.success(), "{}", text(&out));
}

/// `scripts/setup-system.sh` (run by every `make` target) stops a fresh
/// machine without pkg-config and fontconfig before the build, naming the
/// packages and the command; the run-time ones (a monospace font, ffmpeg)
/// are named too. Here no package is on the PATH it is given and nothing
/// is installed (ROBOCRAFT_SETUP_NO_INSTALL).
#[test]
fn setup_names_every_missing_system_package() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink("/usr/bin/head", bin.join("head")).unwrap();
    let out = Command::new("/bin/bash")
        .arg(checkout().join("scripts/setup-system.sh"))
        .env("PATH", &bin)
        .env("ROBOCRAFT_SETUP_NO_INSTALL", "1")
        .output()
        .unwrap();
    let t = text(&out);
    assert_eq!(out.status.code(), Some(1), "{t}");
    for p in [
        "pkg-config",
        "libfontconfig1-dev",
        "fonts-dejavu-core",
        "ffmpeg",
    ] {
        assert!(t.contains(p), "{p} not named: {t}");
    }
    assert!(t.contains("sudo apt-get install"), "{t}");
}
