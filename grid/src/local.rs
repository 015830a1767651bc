//! The local backend: the grid's unfinished cells as `robocraft codesign`
//! child processes, `jobs` at once.
//!
//! Each child gets `RAYON_NUM_THREADS` = its share of the cores,
//! max(1, cores / jobs), for the learner; the vector env's threads are the
//! cell's `threads` setting (the grid's cores per cell, fixed in its
//! `config.toml` when it starts, so that a resume with another `--jobs`
//! keeps its settings). A child's output is appended to `logs/<cell>.log`
//! between a `== start` and an `== exit N` line.
//!
//! Every child dies with the grid (`PR_SET_PDEATHSIG`, SIGKILL): a killed
//! grid leaves no run behind holding its folder, and the next
//! `robocraft grid` on the folder resumes every unfinished cell (`--resume`
//! for a started one, a fresh start for the others). A cell whose folder is
//! held by a live process (another grid, a Slurm task on this machine) is
//! left to it and reported.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::folder::{GridFolder, NextStep};
use crate::spec::Cell;
use crate::status::{last_session, lock_holder};

/// How the local backend runs.
#[derive(Clone, Debug)]
pub struct LocalOptions {
    /// The `robocraft` binary.
    pub exe: PathBuf,
    /// Runs at once.
    pub jobs: usize,
    /// Cores of the machine (the learner's share is cores / jobs).
    pub cores: usize,
}

/// What a local run did.
#[derive(Clone, Debug, Default)]
pub struct LocalSummary {
    /// Cells finished before this run.
    pub already_done: usize,
    /// Cells finished by this run.
    pub finished: Vec<String>,
    /// Cells that ended with an error: name and last error.
    pub failed: Vec<(String, String)>,
    /// Cells skipped because a live process holds their folder.
    pub held: Vec<(String, u32)>,
    /// Wall time of this run (s).
    pub wall_seconds: f64,
}

struct Running {
    cell: Cell,
    child: Child,
    started: Instant,
}

/// The cores of this machine.
pub fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Runs every unfinished cell of the grid; `say` gets one line per event.
pub fn run_local(
    folder: &GridFolder,
    opts: &LocalOptions,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<LocalSummary> {
    let t0 = Instant::now();
    let jobs = opts.jobs.max(1);
    let share = (opts.cores / jobs).max(1);
    let mut summary = LocalSummary::default();
    let mut queue: std::collections::VecDeque<Cell> = Default::default();
    for cell in folder.cells() {
        if folder.next_step(cell) == NextStep::Done {
            summary.already_done += 1;
        } else {
            queue.push_back(cell.clone());
        }
    }
    let threads = folder.record.spec.threads;
    say(&format!(
        "grid {}: {} cells, {} done, {} to run, {jobs} at once ({share} learner thread(s) each, {threads} env thread(s) per cell, {} cores)",
        folder.root.display(),
        folder.cells().len(),
        summary.already_done,
        queue.len(),
        opts.cores
    ));
    if jobs * threads.max(share) > opts.cores {
        say(&format!(
            "note: {jobs} runs × {} threads exceed the {} cores; runs share them",
            threads.max(share),
            opts.cores
        ));
    }
    let mut running: Vec<Running> = Vec::new();
    loop {
        while running.len() < jobs {
            let Some(cell) = queue.pop_front() else { break };
            let dir = folder.cell_dir(&cell);
            if let Some(pid) = lock_holder(&dir) {
                say(&format!(
                    "skip {}: its folder is held by process {pid} (another grid or a Slurm task)",
                    cell.name
                ));
                summary.held.push((cell.name.clone(), pid));
                continue;
            }
            let how = match folder.next_step(&cell) {
                NextStep::Resume => "resume",
                _ => "start",
            };
            let child = spawn(folder, opts, &cell, share, how)?;
            say(&format!(
                "{} {how} {} (pid {})",
                stamp(t0),
                cell.name,
                child.id()
            ));
            running.push(Running {
                cell,
                child,
                started: Instant::now(),
            });
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut i = 0;
        while i < running.len() {
            let status = running[i]
                .child
                .try_wait()
                .with_context(|| format!("waiting for {}", running[i].cell.name))?;
            let Some(status) = status else {
                i += 1;
                continue;
            };
            let r = running.swap_remove(i);
            let code = status.code().unwrap_or(-1);
            let log = folder.log(&r.cell);
            append(&log, &format!("== exit {code}\n"));
            let secs = r.started.elapsed().as_secs_f64();
            if status.success() && folder.next_step(&r.cell) == NextStep::Done {
                say(&format!(
                    "{} done {} in {secs:.1} s",
                    stamp(t0),
                    r.cell.name
                ));
                summary.finished.push(r.cell.name.clone());
            } else {
                let (error, _) = last_session(&log);
                let error = error.unwrap_or_else(|| format!("{status} (see {})", log.display()));
                say(&format!(
                    "{} failed {} after {secs:.1} s: {error}",
                    stamp(t0),
                    r.cell.name
                ));
                summary.failed.push((r.cell.name.clone(), error));
            }
        }
    }
    summary.wall_seconds = t0.elapsed().as_secs_f64();
    Ok(summary)
}

fn spawn(
    folder: &GridFolder,
    opts: &LocalOptions,
    cell: &Cell,
    share: usize,
    how: &str,
) -> anyhow::Result<Child> {
    let log_path = folder.log(cell);
    let args = folder.codesign_args(cell);
    append(
        &log_path,
        &format!(
            "== robocraft grid (local): {how} at {} s since the epoch: {} {}\n",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            opts.exe.display(),
            args.join(" ")
        ),
    );
    let log = robocraft_fsutil::open_for_writing(&log_path, true)?;
    let err = log.try_clone()?;
    let mut cmd = Command::new(&opts.exe);
    cmd.args(&args)
        .env("RAYON_NUM_THREADS", share.to_string())
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err);
    // SAFETY: the closure runs in the child between fork and exec and only
    // calls prctl(2), which is async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting {} for cell {}", opts.exe.display(), cell.name))
}

fn append(path: &std::path::Path, text: &str) {
    use std::io::Write;
    if let Ok(mut f) = robocraft_fsutil::open_for_writing(path, true) {
        let _ = f.write_all(text.as_bytes());
    }
}

fn stamp(t0: Instant) -> String {
    let t = t0.elapsed().as_secs();
    format!("[{:02}:{:02}:{:02}]", t / 3600, t / 60 % 60, t % 60)
}
