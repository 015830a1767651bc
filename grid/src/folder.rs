//! The grid folder (`robocraft grid GRID.toml --out DIR`):
//!
//! ```text
//! DIR/grid.toml        the grid file as given (a copy)
//! DIR/grid.json        the parsed grid and its cells (what status and report read)
//! DIR/override.toml    every cell's `codesign --config` (the [override] and threads)
//! DIR/cells/<name>/    one co-design run folder per cell, as `codesign` writes it
//! DIR/logs/<name>.log  each cell's output, appended by every (re)start
//! DIR/slurm/           job-array scripts, their cell lists, jobs.json (submitted ids)
//! DIR/rates.json       the cost model's measured rates (see crate::cost)
//! ```
//!
//! Running a grid again on its folder resumes it: finished cells
//! (`result.json`) are skipped, started ones (`state.json`) continue with
//! `codesign --resume`, and the others start. A cell keeps the settings it
//! started with (`codesign`'s strict resume), so an edited `[override]`
//! applies to cells that have not started yet.

use std::path::{Path, PathBuf};

use anyhow::Context;
use robocraft_codesign::{CodesignConfig, ConfigError};
use serde::{Deserialize, Serialize};

use crate::spec::{Cell, GridSpec};

/// What `grid.json` holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GridRecord {
    /// The parsed grid file.
    pub spec: GridSpec,
    /// Its cells.
    pub cells: Vec<Cell>,
}

/// A grid folder and its grid.
#[derive(Clone, Debug)]
pub struct GridFolder {
    /// The folder.
    pub root: PathBuf,
    /// The grid.
    pub record: GridRecord,
}

/// How a cell is to be run next.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum NextStep {
    /// `result.json` is there: nothing to do.
    Done,
    /// `state.json` is there: `codesign --resume`.
    Resume,
    /// Nothing started: `codesign ... --out`.
    Start,
}

impl GridFolder {
    /// True when `dir` holds a grid (a `grid.json`).
    pub fn is_grid(dir: &Path) -> bool {
        dir.join("grid.json").is_file()
    }

    /// Creates (or updates) the grid folder `root` for `spec`: writes
    /// `grid.toml`, `grid.json` and `override.toml`, and checks every
    /// cell's settings as `codesign` would (an unknown override key is an
    /// error naming the grid file).
    pub fn prepare(spec: &GridSpec, root: &Path) -> anyhow::Result<Self> {
        if root.is_file() {
            anyhow::bail!("--out {}: is a file, not a folder", root.display());
        }
        if root.join("state.json").exists() {
            anyhow::bail!(
                "--out {}: is a co-design run folder, not a grid folder; choose another --out",
                root.display()
            );
        }
        // Every cell checked before anything is written: a bad grid leaves no folder.
        let cells = spec.cells();
        // A temporary file of a random name, created exclusively: nothing
        // another user planted in the shared temp folder is followed.
        let mut probe_file = tempfile::Builder::new()
            .prefix("robocraft-grid-override-")
            .suffix(".toml")
            .tempfile()
            .context("creating a temporary file for the grid file's [override] check")?;
        {
            use std::io::Write;
            probe_file
                .write_all(spec.override_toml().as_bytes())
                .and_then(|()| probe_file.flush())
                .with_context(|| format!("writing {}", probe_file.path().display()))?;
        }
        let probe = probe_file.path().to_path_buf();
        let checked: anyhow::Result<()> = cells.iter().try_for_each(|cell| {
            cell_config(spec, cell, &probe)
                .map(|_| ())
                .with_context(|| {
                    format!(
                        "{}: [override] on cell {} (preset {})",
                        spec.file.display(),
                        cell.name,
                        spec.preset_name()
                    )
                })
        });
        drop(probe_file);
        checked?;
        std::fs::create_dir_all(root.join("cells"))
            .with_context(|| format!("creating {}", root.display()))?;
        std::fs::create_dir_all(root.join("logs"))?;
        let root =
            std::fs::canonicalize(root).with_context(|| format!("resolving {}", root.display()))?;
        let override_path = root.join("override.toml");
        write(&override_path, &spec.override_toml())?;
        if let Ok(text) = std::fs::read_to_string(&spec.file) {
            write(&root.join("grid.toml"), &text)?;
        }
        let record = GridRecord {
            spec: spec.clone(),
            cells,
        };
        // Sealed: status, report and the scheduler read the cells as written.
        robocraft_fsutil::write_json_sealed(root.join("grid.json"), &record)?;
        Ok(Self { root, record })
    }

    /// Opens an existing grid folder.
    pub fn open(root: &Path) -> anyhow::Result<Self> {
        let path = root.join("grid.json");
        if !path.is_file() {
            anyhow::bail!(
                "{}: not a grid folder (no grid.json; `robocraft grid GRID.toml --out {}` makes one)",
                root.display(),
                root.display()
            );
        }
        let record: GridRecord = robocraft_fsutil::read_json_sealed(&path)?;
        let root = std::fs::canonicalize(root).unwrap_or_else(|_| root.to_owned());
        Ok(Self { root, record })
    }

    /// The cells.
    pub fn cells(&self) -> &[Cell] {
        &self.record.cells
    }

    /// The run folder of a cell.
    pub fn cell_dir(&self, cell: &Cell) -> PathBuf {
        self.root.join("cells").join(&cell.name)
    }

    /// The log of a cell.
    pub fn log(&self, cell: &Cell) -> PathBuf {
        self.root.join("logs").join(format!("{}.log", cell.name))
    }

    /// The Slurm folder.
    pub fn slurm_dir(&self) -> PathBuf {
        self.root.join("slurm")
    }

    /// The override file of every cell.
    pub fn override_path(&self) -> PathBuf {
        self.root.join("override.toml")
    }

    /// What a cell needs next, from its run folder.
    pub fn next_step(&self, cell: &Cell) -> NextStep {
        let dir = self.cell_dir(cell);
        if dir.join("result.json").is_file() {
            NextStep::Done
        } else if dir.join("state.json").is_file() {
            NextStep::Resume
        } else {
            NextStep::Start
        }
    }

    /// The `robocraft` arguments that run a cell from where it is.
    pub fn codesign_args(&self, cell: &Cell) -> Vec<String> {
        let dir = self.cell_dir(cell).display().to_string();
        match self.next_step(cell) {
            NextStep::Resume | NextStep::Done => {
                vec!["codesign".into(), "--resume".into(), dir]
            }
            NextStep::Start => self.start_args(cell),
        }
    }

    /// The `robocraft` arguments that start a cell afresh.
    pub fn start_args(&self, cell: &Cell) -> Vec<String> {
        let spec = &self.record.spec;
        let mut a: Vec<String> = [
            "codesign",
            "--robot",
            &cell.robot_arg,
            "--searcher",
            &cell.searcher,
            "--preset",
            spec.preset_name(),
            "--seed",
            &cell.seed.to_string(),
            "--config",
            &self.override_path().display().to_string(),
        ]
        .map(String::from)
        .to_vec();
        if !cell.finetune {
            a.push("--no-finetune".into());
        }
        if let Some(p) = &spec.policy {
            a.push("--policy".into());
            a.push(p.display().to_string());
        }
        a.push("--out".into());
        a.push(self.cell_dir(cell).display().to_string());
        a
    }

    /// The settings a cell runs with: its own `config.toml` once started,
    /// else the preset with the override, its seed and finetuning.
    pub fn config_of(&self, cell: &Cell) -> anyhow::Result<CodesignConfig> {
        let started = self.cell_dir(cell).join("config.toml");
        if let Ok(text) = std::fs::read_to_string(&started) {
            return robocraft_codesign::parse_run_config(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", started.display()));
        }
        cell_config(&self.record.spec, cell, &self.override_path())
    }
}

/// A cell's settings before it starts, built as `codesign` builds them.
pub fn cell_config(
    spec: &GridSpec,
    cell: &Cell,
    override_path: &Path,
) -> anyhow::Result<CodesignConfig> {
    let kind = cell
        .searcher
        .parse()
        .map_err(|e| anyhow::anyhow!("searcher {}: {e}", cell.searcher))?;
    // The grid file is what the user wrote: name it, not the generated override file.
    let mut c = CodesignConfig::preset(spec.preset, &cell.robot_arg, kind)
        .with_overrides(override_path)
        .map_err(|e| match e {
            ConfigError::File { message, .. } => anyhow::anyhow!("{message}"),
            e => anyhow::Error::new(e),
        })?;
    c.seed = cell.seed;
    if !cell.finetune {
        c.finetune.enabled = false;
    }
    c.validate()?;
    Ok(c)
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    robocraft_fsutil::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
