//! Files the product did not write (issue 45, its first classes): outputs
//! that are symbolic links, named pipes or devices are refused, not
//! followed or replaced; a run folder's lock planted as a link does not
//! truncate what it points to; names with newlines, quotes and `$()` never
//! reach a generated Slurm script unchecked; settings files that are pipes
//! or too large, and endless input streams, are refused before memory is
//! taken. A table of cases run through
//! the binary, each with the text its error must hold and the files it
//! must leave alone.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// One hostile set-up: the arguments, the texts stderr must hold, and the
/// files whose content must not change.
struct Case {
    name: &'static str,
    args: Vec<String>,
    needles: Vec<&'static str>,
    untouched: Vec<PathBuf>,
}

/// Runs the binary, killing it after 60 s (a hang is a failure).
fn run(args: &[String]) -> (Option<i32>, String, bool) {
    let mut child = Command::new(common::exe())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    (
        status.and_then(|s| s.code()),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        status.is_none(),
    )
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo(3) only creates the node.
    assert_eq!(
        unsafe { libc::mkfifo(c.as_ptr(), 0o644) },
        0,
        "mkfifo {path:?}"
    );
}

/// A character device like /dev/null (1, 3) inside `dir`, where the user
/// may make one (root); `None` elsewhere.
fn device_node(path: &Path) -> Option<PathBuf> {
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path; mknod(2) only creates the node.
    let made = unsafe { libc::mknod(c.as_ptr(), libc::S_IFCHR | 0o666, libc::makedev(1, 3)) };
    (made == 0).then(|| path.to_path_buf())
}

const TINY_TRAIN: &str = "robots = [\"bez1\"]
total_steps = 40
num_envs = 1
checkpoint_every = 40
eval_episodes = 0
[agent]
actor_hidden = [16]
critic_hidden = [16]
batch_size = 8
threads = 1
[trainer]
learning_starts = 20
buffer_size = 100
[env]
episode_seconds = 0.5
";

const TINY_GRID: &str = "preset = \"quick\"
robots = [\"bez1\"]
searchers = [\"evo\"]
finetune = [false]
seeds = [0]
";

#[test]
fn hostile_files_are_refused_and_left_alone() {
    let Some(tmp) = common::tempdir_for("bez1") else {
        return;
    };
    let root = tmp.path();
    let s = |p: &Path| p.display().to_string();
    let victim = root.join("victim.txt");
    std::fs::write(&victim, "precious\n").unwrap();
    let link = root.join("link.xml");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let fifo = root.join("pipe.xml");
    mkfifo(&fifo);
    let morph = |out: &Path| -> Vec<String> {
        [
            "morph",
            "--robot",
            "bez1",
            "--set",
            "torso.scale_z=1.1",
            "--out",
        ]
        .iter()
        .map(|a| a.to_string())
        .chain([s(out)])
        .collect()
    };
    // A training folder whose lock file is a link to the victim.
    let locked = root.join("locked_run");
    std::fs::create_dir(&locked).unwrap();
    std::os::unix::fs::symlink(&victim, locked.join("run.lock")).unwrap();
    let train_toml = root.join("train.toml");
    std::fs::write(&train_toml, TINY_TRAIN).unwrap();
    // A grid file, and grid folders whose names would inject commands.
    let grid_toml = root.join("grid.toml");
    std::fs::write(&grid_toml, TINY_GRID).unwrap();
    let marker = root.join("injected");
    let injected_out = root.join(format!("g\ntouch {}\n", s(&marker)));
    let quoted_out = root.join(format!("g'$(touch {})'", s(&marker)));
    // Settings that are a pipe (it would read as an empty file: all
    // defaults, a paper-sized run) or far too large.
    let fifo_toml = root.join("pipe.toml");
    mkfifo(&fifo_toml);
    let huge_toml = root.join("huge.toml");
    std::fs::write(&huge_toml, "#".repeat(5 << 20)).unwrap();
    let train = |config: &Path, out: &str| -> Vec<String> {
        [
            "train",
            "--config",
            &s(config),
            "--out",
            &s(&root.join(out)),
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };

    let mut cases = vec![
        Case {
            name: "morph --out a symbolic link",
            args: morph(&link),
            needles: vec!["link.xml", "symbolic link", "refusing"],
            untouched: vec![victim.clone()],
        },
        Case {
            name: "morph --out a named pipe",
            args: morph(&fifo),
            needles: vec!["pipe.xml", "named pipe"],
            untouched: vec![victim.clone()],
        },
        Case {
            name: "train into a folder whose run.lock links elsewhere",
            args: vec![
                "train".into(),
                "--config".into(),
                s(&train_toml),
                "--out".into(),
                s(&locked),
            ],
            needles: vec!["run.lock", "symbolic link"],
            untouched: vec![victim.clone()],
        },
        Case {
            name: "grid --out a name with a newline and a command",
            args: vec![
                "grid".into(),
                s(&grid_toml),
                "--out".into(),
                s(&injected_out),
                "--backend".into(),
                "slurm".into(),
                "--dry-run".into(),
            ],
            needles: vec!["grid folder", "cannot go into a Slurm script"],
            untouched: vec![victim.clone()],
        },
        Case {
            name: "train --config a named pipe",
            args: train(&fifo_toml, "fifo_run"),
            needles: vec!["pipe.toml", "named pipe", "settings file"],
            untouched: vec![],
        },
        Case {
            name: "train --config a 5 MiB file",
            args: train(&huge_toml, "huge_run"),
            needles: vec!["huge.toml", "larger than 4 MiB"],
            untouched: vec![],
        },
        Case {
            name: "eval --starts an endless stream",
            args: ["eval", "--robot", "bez1", "--starts", "/dev/zero"]
                .iter()
                .map(|a| a.to_string())
                .collect(),
            needles: vec!["/dev/zero", "larger than 512 MiB"],
            untouched: vec![],
        },
    ];
    if let Some(dev) = device_node(&root.join("null.xml")) {
        cases.push(Case {
            name: "morph --out a device node",
            args: morph(&dev),
            needles: vec!["null.xml", "a device"],
            untouched: vec![],
        });
    } else {
        eprintln!("note: no device node case (mknod needs root)");
    }
    let mut failures = Vec::new();
    for c in &cases {
        let before: Vec<Vec<u8>> = c
            .untouched
            .iter()
            .map(|p| std::fs::read(p).unwrap())
            .collect();
        let (code, stderr, hung) = run(&c.args);
        let after: Vec<Vec<u8>> = c
            .untouched
            .iter()
            .map(|p| std::fs::read(p).unwrap())
            .collect();
        let missing: Vec<_> = c.needles.iter().filter(|n| !stderr.contains(**n)).collect();
        if hung {
            failures.push(format!("{}: hung", c.name));
        } else if code != Some(1) || !missing.is_empty() {
            failures.push(format!(
                "{}: exit {code:?}, stderr lacks {missing:?}: {stderr}",
                c.name
            ));
        }
        if before != after {
            failures.push(format!("{}: changed a file it must leave alone", c.name));
        }
    }
    // The special files are still what they were.
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo()
    );
    assert!(!marker.exists(), "an injected command ran");
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // A quote and `$()` in a folder name are not control characters: the
    // dry run's script holds them single-quoted, and running its
    // assignments in bash sets GRID to the name without executing anything.
    let out = Command::new(common::exe())
        .args([
            "grid",
            &s(&grid_toml),
            "--out",
            &s(&quoted_out),
            "--backend",
            "slurm",
            "--dry-run",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let grid_line = text
        .lines()
        .find(|l| l.starts_with("GRID="))
        .unwrap_or_else(|| {
            panic!(
                "no GRID= line in: {text}{}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    let echoed = Command::new("bash")
        .args(["-c", &format!("{grid_line}\nprintf %s \"$GRID\"")])
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&echoed.stdout), s(&quoted_out));
    assert!(!marker.exists(), "an injected command ran");
}
