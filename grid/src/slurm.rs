//! The Slurm backend: one `sbatch` job array per submission, one array
//! task per unfinished cell.
//!
//! [`write_array`] writes `slurm/array-NNNN.sbatch` and its cell list
//! `slurm/array-NNNN.cells` (array index, tab, cell name). Task `i` runs
//! `robocraft codesign --resume <cell>` when the cell's folder holds a run,
//! else the cell's fresh `codesign ... --out <cell>`, and does nothing for
//! a finished cell; so a requeued (`--requeue`), preempted or cancelled
//! task loses nothing when it runs again. Its output is appended to
//! `logs/<cell>.log` between `== slurm job ...` and `== exit N`.
//!
//! [`submit`] calls `sbatch --parsable` and records the job id and its
//! cells in `slurm/jobs.json`; [`known_tasks`] asks `squeue` (and, where
//! accounting is on, `sacct`) about every recorded job. Cells that Slurm
//! still holds (pending or running) are left out of the next array, so
//! submitting again after a cancellation runs only what needs running.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::folder::{GridFolder, NextStep};
use crate::spec::Cell;

/// A submitted job array.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Job {
    /// Slurm's job id.
    pub job_id: String,
    /// The script.
    pub script: PathBuf,
    /// The cells, by array index.
    pub cells: Vec<String>,
    /// When it was submitted (s since the epoch).
    pub submitted: u64,
}

/// One array task as Slurm reports it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlurmTask {
    /// `JOB_INDEX`.
    pub id: String,
    /// Slurm's state (`PENDING`, `RUNNING`, `COMPLETED`, `CANCELLED`, ...).
    pub state: String,
}

impl SlurmTask {
    /// Pending, running, requeued, configuring, completing or suspended:
    /// Slurm will still run (or is running) it.
    pub fn is_active(&self) -> bool {
        matches!(
            self.state.as_str(),
            "PENDING"
                | "RUNNING"
                | "REQUEUED"
                | "REQUEUE_HOLD"
                | "REQUEUE_FED"
                | "CONFIGURING"
                | "COMPLETING"
                | "SUSPENDED"
                | "RESIZING"
                | "SIGNALING"
                | "STAGE_OUT"
        )
    }
}

/// A written job-array script.
#[derive(Clone, Debug)]
pub struct ArrayScript {
    /// The script.
    pub script: PathBuf,
    /// The cell list beside it.
    pub cells_file: PathBuf,
    /// The script's text.
    pub text: String,
    /// Its cells, by array index.
    pub cells: Vec<Cell>,
}

/// Single-quotes `s` for bash.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The cells an array submitted now should run: unfinished, and not held
/// (pending or running) by a job recorded in `slurm/jobs.json`.
pub fn cells_to_submit(folder: &GridFolder) -> (Vec<Cell>, Vec<String>) {
    let (tasks, _) = known_tasks(folder);
    let mut run = Vec::new();
    let mut held = Vec::new();
    for c in folder.cells() {
        if folder.next_step(c) == NextStep::Done {
            continue;
        }
        match tasks.get(&c.name) {
            Some(t) if t.is_active() => held.push(format!("{} ({} {})", c.name, t.id, t.state)),
            _ => run.push(c.clone()),
        }
    }
    (run, held)
}

/// Refuses a `value` (named `what`) that cannot go into the script
/// safely: a control character (a newline would end a comment or an
/// `#SBATCH` line and start a command), or, where `token`, a space or a
/// quote (an `#SBATCH` option's value is one word).
fn check_script_text(what: &str, value: &str, token: bool) -> anyhow::Result<()> {
    let bad = value
        .chars()
        .find(|&c| c.is_control() || (token && (c.is_whitespace() || c == '"' || c == '\'')));
    match bad {
        Some(c) => anyhow::bail!(
            "{what} {value:?} has the character {c:?}, which cannot go into a Slurm script: \
             {} (rename it, or choose another)",
            if token {
                "an #SBATCH value is one word without control characters, spaces or quotes"
            } else {
                "names and paths in it may not hold control characters such as newlines"
            }
        ),
        None => Ok(()),
    }
}

/// Every name, path and setting that the script for `cells` would hold,
/// checked with [`check_script_text`].
fn check_script_inputs(
    folder: &GridFolder,
    exe: &Path,
    cells: &[Cell],
    cells_file: &Path,
) -> anyhow::Result<()> {
    let spec = &folder.record.spec;
    let r = &spec.slurm;
    let path = |p: &Path| p.display().to_string();
    for (what, value) in [
        ("the grid file's path", path(&spec.file)),
        ("the grid folder (--out)", path(&folder.root)),
        ("the robocraft executable's path", path(exe)),
        ("the cell list's path", path(cells_file)),
    ] {
        check_script_text(what, &value, false)?;
    }
    if folder.root.display().to_string().contains('"') {
        anyhow::bail!(
            "the grid folder (--out) {:?} has a double quote, which cannot go into the script's \
             #SBATCH --output line; choose another folder",
            folder.root.display().to_string()
        );
    }
    for (what, value) in [
        ("[slurm] mem", Some(&r.mem)),
        ("[slurm] time", Some(&r.time)),
    ]
    .into_iter()
    .chain([
        ("[slurm] partition", r.partition.as_ref()),
        ("[slurm] account", r.account.as_ref()),
    ]) {
        if let Some(v) = value {
            check_script_text(what, v, true)?;
        }
    }
    for e in &r.extra {
        check_script_text("[slurm] extra", e, false)?;
    }
    for c in cells {
        check_script_text("a cell name", &c.name, false)?;
        for a in folder.start_args(c) {
            check_script_text(&format!("cell {}'s argument", c.name), &a, false)?;
        }
    }
    Ok(())
}

/// The text of the job-array script for `cells`; every name, path and
/// setting in it is checked first (no control characters anywhere, one
/// word for each `#SBATCH` value) and single-quoted where the shell reads it.
pub fn script_text(
    folder: &GridFolder,
    exe: &Path,
    cells: &[Cell],
    cells_file: &Path,
) -> anyhow::Result<String> {
    check_script_inputs(folder, exe, cells, cells_file)?;
    let spec = &folder.record.spec;
    let r = &spec.slurm;
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# robocraft grid: {} cell(s) of {} (preset {}), one array task each.\n\
         # Written by `robocraft grid --backend slurm`; submit with sbatch, or run\n\
         # `robocraft grid {} --out {} --backend slurm --submit`. The cell of task i is\n\
         # line i+1 of {}.\n",
        cells.len(),
        spec.file.display(),
        spec.preset_name(),
        spec.file.display(),
        folder.root.display(),
        cells_file.display()
    ));
    s.push_str(&format!(
        "#SBATCH --job-name=robocraft-grid-{}\n",
        folder
            .root
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("grid")
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            })
            .collect::<String>()
    ));
    s.push_str(&format!(
        "#SBATCH --array=0-{}\n",
        cells.len().saturating_sub(1)
    ));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", r.cpus));
    s.push_str(&format!("#SBATCH --mem={}\n", r.mem));
    s.push_str(&format!("#SBATCH --time={}\n", r.time));
    if let Some(p) = &r.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(a) = &r.account {
        s.push_str(&format!("#SBATCH --account={a}\n"));
    }
    if r.requeue {
        s.push_str("#SBATCH --requeue\n");
    }
    s.push_str("#SBATCH --open-mode=append\n");
    // A path with spaces double-quoted: sbatch reads a quoted value as one word.
    let output = format!("{}/logs/slurm-%A_%a.out", folder.root.display());
    if output.contains(char::is_whitespace) {
        s.push_str(&format!("#SBATCH --output=\"{output}\"\n"));
    } else {
        s.push_str(&format!("#SBATCH --output={output}\n"));
    }
    for e in &r.extra {
        s.push_str(&format!("#SBATCH {e}\n"));
    }
    s.push_str("set -u\n");
    s.push_str(&format!(
        "GRID={}\n",
        quote(&folder.root.display().to_string())
    ));
    s.push_str(&format!("EXE={}\n", quote(&exe.display().to_string())));
    s.push_str("case \"${SLURM_ARRAY_TASK_ID:?run this script through sbatch}\" in\n");
    for (i, c) in cells.iter().enumerate() {
        let start: Vec<String> = folder.start_args(c).iter().map(|a| quote(a)).collect();
        s.push_str(&format!(
            "  {i}) NAME={}; START=({}) ;;\n",
            quote(&c.name),
            start.join(" ")
        ));
    }
    s.push_str("  *) echo \"no cell for array task $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;\nesac\n");
    s.push_str(&format!(
        "CELL=\"$GRID/cells/$NAME\"\n\
         LOG=\"$GRID/logs/$NAME.log\"\n\
         # The learner's threads: the task's CPUs (the env's are the cell's `threads`).\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{}}}\"\n\
         {{\n\
         echo \"== slurm job ${{SLURM_ARRAY_JOB_ID:-?}}_${{SLURM_ARRAY_TASK_ID}} (restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname) at $(date -u +%FT%TZ)\"\n\
         if [ -f \"$CELL/result.json\" ]; then echo \"== done already\"; exit 0; fi\n\
         if [ -f \"$CELL/state.json\" ]; then\n\
         \x20   \"$EXE\" codesign --resume \"$CELL\"\n\
         else\n\
         \x20   \"$EXE\" \"${{START[@]}}\"\n\
         fi\n\
         rc=$?\n\
         echo \"== exit $rc\"\n\
         exit $rc\n\
         }} >>\"$LOG\" 2>&1\n",
        r.cpus
    ));
    Ok(s)
}

/// Writes the next job-array script and its cell list for `cells`.
pub fn write_array(folder: &GridFolder, exe: &Path, cells: &[Cell]) -> anyhow::Result<ArrayScript> {
    let dir = folder.slurm_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut n = 1;
    while dir.join(format!("array-{n:04}.sbatch")).exists() {
        n += 1;
    }
    let script = dir.join(format!("array-{n:04}.sbatch"));
    let cells_file = dir.join(format!("array-{n:04}.cells"));
    let list: String = cells
        .iter()
        .enumerate()
        .map(|(i, c)| format!("{i}\t{}\n", c.name))
        .collect();
    let text = script_text(folder, exe, cells, &cells_file)?;
    write(&cells_file, &list)?;
    write(&script, &text)?;
    Ok(ArrayScript {
        script,
        cells_file,
        text,
        cells: cells.to_vec(),
    })
}

/// Submits a written script with `sbatch --parsable`; records and returns the job id.
pub fn submit(folder: &GridFolder, array: &ArrayScript) -> anyhow::Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(&array.script)
        .current_dir(&folder.root)
        .output()
        .context("running sbatch (is Slurm installed? scripts/setup-slurm.sh sets up a one-node cluster)")?;
    if !out.status.success() {
        anyhow::bail!(
            "sbatch {} failed ({}): {}",
            array.script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job_id = stdout
        .trim()
        .split(';')
        .next()
        .filter(|s| !s.is_empty() && s.chars().all(|c| c.is_ascii_digit()))
        .with_context(|| format!("sbatch printed no job id: {stdout:?}"))?
        .to_string();
    let mut jobs = read_jobs(folder);
    jobs.push(Job {
        job_id: job_id.clone(),
        script: array.script.clone(),
        cells: array.cells.iter().map(|c| c.name.clone()).collect(),
        submitted: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    });
    write(
        &folder.slurm_dir().join("jobs.json"),
        &serde_json::to_string_pretty(&jobs)?,
    )?;
    Ok(job_id)
}

/// The jobs submitted for this grid (`slurm/jobs.json`), oldest first.
pub fn read_jobs(folder: &GridFolder) -> Vec<Job> {
    std::fs::read_to_string(folder.slurm_dir().join("jobs.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default()
}

/// The state [`known_tasks`] gives a task of a recorded job that neither
/// `squeue` nor `sacct` lists although `squeue` answered: the task has left
/// the queue (finished, failed or cancelled; without accounting Slurm keeps
/// no record of which). [`crate::status`] calls a cell whose task left the
/// queue without ever starting (no `== slurm job` line for it in the cell's
/// log) cancelled.
pub const LEFT_QUEUE: &str = "LEFT_QUEUE";

/// Array tasks expanded from one pending line of `sacct` or `squeue` at
/// most: a hostile or corrupt range (`1_[0-4294967295]`) must not fill memory.
const MAX_RANGE: u64 = 100_000;

/// Task states from `sacct -n -P -X -o JobID,State` or `squeue -h -r -o
/// %i|%T` output, by task id (`JOB_INDEX`). A line that stands for many
/// tasks (`4242_[2-5,7%2]`: tasks of an array that never started, as sacct
/// lists them, `%2` the throttle) gives each of its tasks; a state with a
/// suffix (`CANCELLED by 1000`) is given as its first word. Lines that are
/// not `id|state` are skipped.
pub(crate) fn parse_task_states(text: &str) -> BTreeMap<String, String> {
    let mut states = BTreeMap::new();
    for line in text.lines() {
        let Some((id, state)) = line.split_once('|') else {
            continue;
        };
        let (id, state) = (id.trim(), state.trim());
        let Some(state) = state.split_whitespace().next() else {
            continue;
        };
        match id.split_once("_[") {
            Some((job, range)) => {
                let range = range.trim_end_matches(']');
                let range = range.split_once('%').map_or(range, |(r, _)| r);
                let mut budget = MAX_RANGE;
                for part in range.split(',') {
                    let (a, b) = part.split_once('-').unwrap_or((part, part));
                    let (Ok(a), Ok(b)) = (a.trim().parse::<u64>(), b.trim().parse::<u64>()) else {
                        continue;
                    };
                    for i in (a..=b).take(budget as usize) {
                        states.insert(format!("{job}_{i}"), state.to_string());
                        budget -= 1;
                    }
                }
            }
            None => {
                states.insert(id.to_string(), state.to_string());
            }
        }
    }
    states
}

/// The latest Slurm task of every cell of `jobs` (oldest first) from the
/// task states Slurm gave (sacct's, then squeue's over them); where
/// `squeue_answered`, a task Slurm no longer lists is [`LEFT_QUEUE`], else
/// it is left out (nothing is known about it).
pub(crate) fn latest_tasks(
    jobs: &[Job],
    states: &BTreeMap<String, String>,
    squeue_answered: bool,
) -> BTreeMap<String, SlurmTask> {
    let mut tasks = BTreeMap::new();
    for job in jobs {
        for (i, name) in job.cells.iter().enumerate() {
            let id = format!("{}_{i}", job.job_id);
            let state = match states.get(&id) {
                Some(state) => state.clone(),
                None if squeue_answered => LEFT_QUEUE.to_string(),
                None => {
                    // A later job's task replaces an earlier one, even
                    // when nothing is known about it.
                    tasks.remove(name);
                    continue;
                }
            };
            tasks.insert(name.clone(), SlurmTask { id, state });
        }
    }
    tasks
}

/// The latest Slurm task of every cell of the recorded jobs, by cell name,
/// from `squeue` (live tasks) and `sacct` (finished ones, where accounting
/// is on); and a note on what Slurm answered.
pub fn known_tasks(folder: &GridFolder) -> (BTreeMap<String, SlurmTask>, Option<String>) {
    let jobs = read_jobs(folder);
    if jobs.is_empty() {
        return (BTreeMap::new(), None);
    }
    let ids: Vec<&str> = jobs.iter().map(|j| j.job_id.as_str()).collect();
    let mut notes = vec![format!("jobs {}", ids.join(", "))];
    // sacct first (older, finished states), then squeue over it (live states).
    let mut states: BTreeMap<String, String> = BTreeMap::new();
    match Command::new("sacct")
        .args(["-n", "-P", "-X", "-o", "JobID,State", "-j"])
        .arg(ids.join(","))
        .output()
    {
        Ok(o) if o.status.success() => {
            states.extend(parse_task_states(&String::from_utf8_lossy(&o.stdout)));
        }
        Ok(o) => notes.push(format!(
            "sacct unavailable ({})",
            String::from_utf8_lossy(&o.stderr)
                .trim()
                .lines()
                .next()
                .unwrap_or("no accounting")
        )),
        Err(e) => notes.push(format!("sacct not run ({e})")),
    }
    let mut squeue_answered = false;
    match Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%T", "-j"])
        .arg(ids.join(","))
        .output()
    {
        Ok(o) if o.status.success() => {
            squeue_answered = true;
            states.extend(parse_task_states(&String::from_utf8_lossy(&o.stdout)));
        }
        Ok(o) => {
            // squeue refuses ids it no longer knows: every job has left the queue.
            let e = String::from_utf8_lossy(&o.stderr);
            if e.contains("Invalid job id") {
                squeue_answered = true;
            } else {
                notes.push(format!("squeue failed: {}", e.trim()));
            }
        }
        Err(e) => notes.push(format!("squeue not run ({e})")),
    }
    (
        latest_tasks(&jobs, &states, squeue_answered),
        Some(notes.join("; ")),
    )
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    robocraft_fsutil::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sacct -n -P -X -o JobID,State -j 4242,4243` after `scancel 4242`
    /// cancelled a four-task array whose task 0 had finished and task 1 was
    /// running (the never-started tasks 2-3 come as one line), and a second
    /// array whose task 1 waits behind a throttle of 1.
    const SACCT: &str = "4242_0|COMPLETED\n\
                         4242_1|CANCELLED by 1000\n\
                         4242_[2-3]|CANCELLED by 1000\n\
                         4243_0|RUNNING\n\
                         4243_[1,3-4%1]|PENDING\n";

    fn job(id: &str, cells: &[&str]) -> Job {
        Job {
            job_id: id.into(),
            script: PathBuf::from("x.sbatch"),
            cells: cells.iter().map(|c| c.to_string()).collect(),
            submitted: 0,
        }
    }

    #[test]
    fn sacct_lines_give_every_task_of_a_range() {
        let states = parse_task_states(SACCT);
        let get = |id: &str| states.get(id).map(String::as_str);
        assert_eq!(get("4242_0"), Some("COMPLETED"));
        assert_eq!(get("4242_1"), Some("CANCELLED"));
        assert_eq!(get("4242_2"), Some("CANCELLED"));
        assert_eq!(get("4242_3"), Some("CANCELLED"));
        assert_eq!(get("4243_1"), Some("PENDING"));
        assert_eq!(get("4243_2"), None);
        assert_eq!(get("4243_4"), Some("PENDING"));
        assert_eq!(states.len(), 8, "{states:?}");
        // Hostile ranges stay bounded; junk lines are skipped.
        let huge = parse_task_states("1_[0-4294967295]|PENDING\nno bar\n2_[x-y]|PENDING\n3|\n");
        assert!(huge.len() as u64 <= MAX_RANGE, "{}", huge.len());
        assert!(!huge.contains_key("2_x"));
    }

    #[test]
    fn cancelled_pending_tasks_are_not_lost() {
        let jobs = [job("4242", &["a", "b", "c", "d"])];
        let tasks = latest_tasks(&jobs, &parse_task_states(SACCT), true);
        assert_eq!(tasks["c"].state, "CANCELLED");
        assert_eq!(tasks["d"].id, "4242_3");
        // Without accounting and with squeue answering, the tasks it no
        // longer lists have left the queue ...
        let tasks = latest_tasks(&jobs, &BTreeMap::new(), true);
        assert_eq!(tasks["a"].state, LEFT_QUEUE);
        assert!(!tasks["a"].is_active());
        // ... and where squeue did not answer nothing is claimed.
        assert!(latest_tasks(&jobs, &BTreeMap::new(), false).is_empty());
        // A later job's task replaces an earlier one.
        let jobs = [job("4242", &["a", "b"]), job("4243", &["b"])];
        let tasks = latest_tasks(&jobs, &parse_task_states(SACCT), true);
        assert_eq!(tasks["b"].id, "4243_0");
        assert_eq!(tasks["b"].state, "RUNNING");
    }
}
