//! What each cell is doing, from its run folder (`result.json`,
//! `state.json`, `iterations/NNNN.json`, `run.lock`), its log
//! (`logs/<name>.log`), and, where the grid was submitted to Slurm,
//! `squeue` and `sacct`.
//!
//! | state | meaning |
//! |---|---|
//! | `done` | `result.json` is written |
//! | `running` | a live process holds the run's `run.lock`, or Slurm says RUNNING |
//! | `queued` | Slurm holds the cell's array task as PENDING (or requeued) |
//! | `cancelled` | Slurm cancelled its task (sacct: CANCELLED), or the task left the queue without starting (`scancel` of a pending task where accounting is off) |
//! | `failed` | its last start ended with an error (the log's last `robocraft: error:`) |
//! | `interrupted` | started (`state.json`), not running, no error: killed or cancelled; resumes |
//! | `pending` | not started |

use std::path::Path;

use serde::Serialize;

use crate::folder::GridFolder;
use crate::slurm::{self, SlurmTask};
use crate::spec::Cell;

/// A cell's state (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CellState {
    /// Finished.
    Done,
    /// A process is working on it.
    Running,
    /// Waiting in Slurm's queue.
    Queued,
    /// Its Slurm task was cancelled (or left the queue without starting).
    Cancelled,
    /// The last start ended with an error.
    Failed,
    /// Started, stopped without an error; resumes where it stopped.
    Interrupted,
    /// Not started.
    Pending,
}

impl CellState {
    /// The word in the status table.
    pub fn as_str(self) -> &'static str {
        match self {
            CellState::Done => "done",
            CellState::Running => "running",
            CellState::Queued => "queued",
            CellState::Cancelled => "cancelled",
            CellState::Failed => "failed",
            CellState::Interrupted => "interrupted",
            CellState::Pending => "pending",
        }
    }
}

/// One cell's status.
#[derive(Clone, Debug, Serialize)]
pub struct CellStatus {
    /// The cell.
    pub cell: Cell,
    /// Its state.
    pub state: CellState,
    /// Iterations finished (`iterations/NNNN.json` files).
    pub iterations_done: usize,
    /// N_i of the run.
    pub iterations_total: usize,
    /// Evaluations finished (`state.json`), of the run's total.
    pub evaluations: (usize, usize),
    /// The last error of its last start.
    pub last_error: Option<String>,
    /// The process holding its `run.lock` on this machine.
    pub holder: Option<u32>,
    /// Its Slurm task and state (`12_3 RUNNING`), where known.
    pub slurm: Option<String>,
    /// J(π0, ψ0) and J(πN, ψN) of a finished run.
    pub scores: Option<(f64, f64)>,
    /// The run's wall time (finished runs).
    pub wall_seconds: Option<f64>,
}

/// The status of a whole grid.
#[derive(Clone, Debug, Serialize)]
pub struct GridStatus {
    /// Per cell.
    pub cells: Vec<CellStatus>,
    /// What Slurm said (or why it could not be asked).
    pub slurm_note: Option<String>,
}

impl GridStatus {
    /// Cells in each state, in the order of [`CellState`].
    pub fn counts(&self) -> Vec<(CellState, usize)> {
        [
            CellState::Done,
            CellState::Running,
            CellState::Queued,
            CellState::Cancelled,
            CellState::Failed,
            CellState::Interrupted,
            CellState::Pending,
        ]
        .into_iter()
        .map(|s| (s, self.cells.iter().filter(|c| c.state == s).count()))
        .filter(|(_, n)| *n > 0)
        .collect()
    }

    /// A text table of the cells and a summary line.
    pub fn render(&self) -> String {
        let header = [
            "cell",
            "state",
            "iterations",
            "evaluations",
            "J base → final",
            "slurm",
            "last error",
        ];
        let rows: Vec<[String; 7]> = self
            .cells
            .iter()
            .map(|c| {
                [
                    c.cell.name.clone(),
                    c.state.as_str().to_string()
                        + &c.holder.map_or(String::new(), |p| format!(" (pid {p})")),
                    format!("{}/{}", c.iterations_done, c.iterations_total),
                    format!("{}/{}", c.evaluations.0, c.evaluations.1),
                    c.scores
                        .map_or("-".into(), |(b, f)| format!("{b:.2} → {f:.2}")),
                    c.slurm.clone().unwrap_or_else(|| "-".into()),
                    c.last_error.clone().unwrap_or_else(|| "-".into()),
                ]
            })
            .collect();
        let mut widths = header.map(|h| h.chars().count());
        for r in &rows {
            for (w, v) in widths.iter_mut().zip(r) {
                *w = (*w).max(v.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let mut s = String::new();
            for (i, (v, w)) in cells.iter().zip(widths).enumerate() {
                if i + 1 == cells.len() {
                    s.push_str(v);
                } else {
                    s.push_str(v);
                    s.push_str(&" ".repeat(w - v.chars().count() + 2));
                }
            }
            s.trim_end().to_string() + "\n"
        };
        let mut out = line(&header.map(String::from));
        for r in &rows {
            out.push_str(&line(r));
        }
        let counts: Vec<String> = self
            .counts()
            .iter()
            .map(|(s, n)| format!("{n} {}", s.as_str()))
            .collect();
        out.push_str(&format!(
            "{} cells: {}\n",
            self.cells.len(),
            counts.join(", ")
        ));
        if let Some(n) = &self.slurm_note {
            out.push_str(&format!("slurm: {n}\n"));
        }
        out
    }
}

/// The status of every cell of a grid (asks Slurm where jobs were submitted).
pub fn grid_status(folder: &GridFolder) -> GridStatus {
    let (tasks, slurm_note) = slurm::known_tasks(folder);
    let cells = folder
        .cells()
        .iter()
        .map(|c| cell_status(folder, c, tasks.get(&c.name)))
        .collect();
    GridStatus { cells, slurm_note }
}

/// One cell's status; `task` is its latest Slurm array task, if any.
pub fn cell_status(folder: &GridFolder, cell: &Cell, task: Option<&SlurmTask>) -> CellStatus {
    let dir = folder.cell_dir(cell);
    let config = folder.config_of(cell).ok();
    let iterations_total = config.as_ref().map_or(0, |c| c.iterations);
    let evaluations_total = config.as_ref().map_or(0, |c| c.total_evaluations());
    let iterations_done = std::fs::read_dir(dir.join("iterations"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".json"))
                .count()
        })
        .unwrap_or(0);
    let state_json: Option<serde_json::Value> = std::fs::read_to_string(dir.join("state.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let evaluations_done = state_json
        .as_ref()
        .and_then(|s| s.get("evaluations_done"))
        .and_then(|v| v.as_u64())
        .unwrap_or(0) as usize;
    let result = robocraft_codesign::report::load_results(std::slice::from_ref(&dir))
        .ok()
        .and_then(|mut v| v.pop());
    let holder = lock_holder(&dir);
    let (last_error, exit_code) = last_session(&folder.log(cell));
    let slurm = task.map(|t| format!("{} {}", t.id, t.state));
    let slurm_active = task.is_some_and(|t| t.is_active());
    let state = if result.is_some() {
        CellState::Done
    } else if holder.is_some() || task.is_some_and(|t| t.state == "RUNNING") {
        CellState::Running
    } else if slurm_active {
        CellState::Queued
    } else if task.is_some_and(|t| cancelled(t, &folder.log(cell))) {
        CellState::Cancelled
    } else if last_error.is_some() || exit_code.is_some_and(|c| c != 0) {
        CellState::Failed
    } else if state_json.is_some() {
        CellState::Interrupted
    } else {
        CellState::Pending
    };
    let last_error = match state {
        CellState::Failed => last_error.or(exit_code.map(|c| format!("exit status {c}"))),
        _ => None,
    };
    CellStatus {
        cell: cell.clone(),
        state,
        iterations_done,
        iterations_total,
        evaluations: (
            if result.is_some() {
                evaluations_total
            } else {
                evaluations_done
            },
            evaluations_total,
        ),
        last_error,
        holder,
        slurm,
        scores: result.as_ref().map(|r| (r.base(), r.final_score())),
        wall_seconds: result.as_ref().map(|r| r.wall_seconds),
    }
}

/// The live process on this machine that holds a run folder's `run.lock`:
/// the pid written in it, when that process exists and is a `robocraft`.
/// (The lock itself is not taken: that would race with a run starting.)
pub fn lock_holder(dir: &Path) -> Option<u32> {
    let text = std::fs::read_to_string(dir.join("run.lock")).ok()?;
    let pid: u32 = text.trim().parse().ok()?;
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let cmdline = String::from_utf8_lossy(&cmdline);
    cmdline.contains("robocraft").then_some(pid)
}

/// Whether Slurm cancelled `task`: sacct says CANCELLED, or the task left
/// the queue without the cell's log recording its start (the job script's
/// first line, `== slurm job <task> ...`).
fn cancelled(task: &SlurmTask, log: &Path) -> bool {
    if task.state.starts_with("CANCELLED") {
        return true;
    }
    if task.state != slurm::LEFT_QUEUE {
        return false;
    }
    let started = format!("== slurm job {} ", task.id);
    let text = std::fs::read_to_string(log).unwrap_or_default();
    !text.lines().any(|l| l.starts_with(&started))
}

/// The last error line and exit status of a cell's last start, from its
/// log: the lines after the last `== ` marker (written by both backends
/// before each start; `== exit N` after it ends).
pub fn last_session(log: &Path) -> (Option<String>, Option<i32>) {
    let Ok(text) = std::fs::read_to_string(log) else {
        return (None, None);
    };
    let mut error = None;
    let mut exit = None;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("== exit ") {
            exit = rest.split_whitespace().next().and_then(|c| c.parse().ok());
        } else if line.starts_with("== ") {
            error = None;
            exit = None;
        } else if let Some(e) = line.strip_prefix("robocraft: error: ") {
            error = Some(e.trim().to_string());
        }
    }
    (error, exit)
}
