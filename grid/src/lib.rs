//! The paper's experiment grid (issue 25): robots × searchers × finetuning
//! on/off × seeds, each cell one `robocraft codesign` run folder.
//!
//! | module | what it is |
//! |---|---|
//! | `spec.rs` | `GRID.toml`: parsing, checking and expansion into [`Cell`]s |
//! | `folder.rs` | the grid folder's layout (`grid.json`, `cells/`, `logs/`, `slurm/`) |
//! | [`local`] | the local backend: N `robocraft codesign` child processes at once |
//! | [`slurm`] | the Slurm backend: a job-array script, `sbatch`, `squeue`, `sacct` |
//! | [`status`] | what each cell's run folder (and Slurm) says about it |
//! | [`cost`] | wall time and core-hours per cell and for the grid, from measured rates |
//! | [`collate`] | Table II, Table III and Fig. 4 of the paper from the finished cells |
//!
//! Every cell is run by spawning the `robocraft` binary itself
//! (`codesign ... --out <cell>` or `codesign --resume <cell>`), so the cell
//! folders are exactly the ones `codesign` writes and every guarantee of a
//! co-design run (one writer, strict and exact resume) holds per cell.

pub mod collate;
pub mod cost;
mod folder;
pub mod local;
pub mod slurm;
mod spec;
pub mod status;

pub use folder::{GridFolder, NextStep};
pub use spec::{Cell, GridSpec};
