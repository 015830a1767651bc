//! `robocraft grid`: the paper's experiment grid (robots × searchers ×
//! finetuning × seeds, see `robocraft_grid::GridSpec`) as one co-design run
//! folder per cell, run by local child processes or a Slurm job array.
//!
//! Forms (`docs/grid.md`):
//!
//! ```text
//! robocraft grid GRID.toml --out DIR [--backend local|slurm] [--jobs N] [--submit] [--dry-run]
//! robocraft grid run GRID.toml --out DIR ...       (the same)
//! robocraft grid status DIR [--json]
//! ```

use std::path::PathBuf;

use anyhow::Context;
use robocraft_grid::NextStep;
use robocraft_grid::cost::{Rates, grid_estimate};
use robocraft_grid::local::{LocalOptions, cores, run_local};
use robocraft_grid::{GridFolder, GridSpec, slurm, status};

/// Arguments of `robocraft grid`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    /// `run` (the default form) or `status`.
    #[command(subcommand)]
    pub command: Option<GridCommand>,
    /// The run arguments (`robocraft grid GRID.toml --out DIR ...`).
    #[command(flatten)]
    pub run: RunArgs,
}

/// The forms of `robocraft grid`.
#[derive(clap::Subcommand)]
pub enum GridCommand {
    /// Run (or resume) a grid: the same as `robocraft grid GRID.toml --out DIR`.
    Run(RunArgs),
    /// A table of the grid's cells: done / running / queued / cancelled / failed / interrupted / pending.
    Status(StatusArgs),
}

/// How the cells run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// Child processes on this machine, `--jobs` at once.
    Local,
    /// A Slurm job array (`sbatch`), one task per unfinished cell.
    Slurm,
}

/// Arguments of `robocraft grid [run]`.
#[derive(clap::Args, Clone)]
pub struct RunArgs {
    /// The grid file (TOML: robots, searchers, finetune, seeds, preset, `[override]`, `[slurm]`).
    #[arg(required = true)]
    pub grid: Option<PathBuf>,
    /// The grid folder (created; a folder holding the grid resumes it).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Where the cells run.
    #[arg(long, value_enum, default_value_t = Backend::Local)]
    pub backend: Backend,
    /// Local backend: runs at once (default: cores / the grid's threads per cell).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Slurm backend: submit the written script with sbatch and print the job id.
    #[arg(long)]
    pub submit: bool,
    /// Print the plan (the Slurm script) and the cost estimate; run and submit nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Measure the cost model's rates again (else the grid folder's rates.json is reused).
    #[arg(long)]
    pub rebench: bool,
}

/// Arguments of `robocraft grid status`.
#[derive(clap::Args)]
pub struct StatusArgs {
    /// The grid folder.
    pub dir: PathBuf,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Some(GridCommand::Status(s)) => status_cmd(s),
        Some(GridCommand::Run(r)) => run_cmd(r),
        None => run_cmd(args.run),
    }
}

fn status_cmd(args: StatusArgs) -> anyhow::Result<()> {
    let folder = GridFolder::open(&args.dir)?;
    let st = status::grid_status(&folder);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&st)?);
    } else {
        print!("{}", st.render());
    }
    Ok(())
}

fn run_cmd(args: RunArgs) -> anyhow::Result<()> {
    let (Some(grid), Some(out)) = (args.grid, args.out) else {
        anyhow::bail!("usage: robocraft grid GRID.toml --out DIR");
    };
    let exe = std::env::current_exe().context("finding the robocraft binary")?;
    let spec = GridSpec::load(&grid)?;
    let folder = GridFolder::prepare(&spec, &out)?;
    let cells = folder.cells();
    let done = cells
        .iter()
        .filter(|c| folder.next_step(c) == NextStep::Done)
        .count();
    println!(
        "grid {}: {} cells ({} robots × {} searchers × finetune {:?} × seeds {:?}, preset {}), {done} done",
        folder.root.display(),
        cells.len(),
        spec.robots.len(),
        spec.searchers.len(),
        spec.finetune,
        spec.seeds,
        spec.preset_name()
    );
    if args.dry_run {
        // The script first: names it cannot hold are refused before the
        // rates are measured (tens of seconds).
        let (todo, held) = slurm::cells_to_submit(&folder);
        let cells_file = folder.slurm_dir().join("array-NNNN.cells");
        let script = match args.backend {
            Backend::Slurm => Some(slurm::script_text(&folder, &exe, &todo, &cells_file)?),
            Backend::Local => None,
        };
        let rates = Rates::for_grid(&folder, &exe, args.rebench)?;
        match args.backend {
            Backend::Slurm => {
                println!("--- the job-array script (dry run: not written, not submitted) ---");
                print!("{}", script.unwrap_or_default());
                println!("---");
                if !held.is_empty() {
                    println!("left out, still held by Slurm: {}", held.join(", "));
                }
            }
            Backend::Local => {
                for c in cells {
                    println!(
                        "  {:<32} {}",
                        c.name,
                        match folder.next_step(c) {
                            NextStep::Done => "done".to_string(),
                            _ => format!("robocraft {}", folder.codesign_args(c).join(" ")),
                        }
                    );
                }
            }
        }
        print!("{}", grid_estimate(&folder, &rates)?);
        return Ok(());
    }
    match args.backend {
        Backend::Local => {
            if args.submit {
                anyhow::bail!("--submit is for --backend slurm");
            }
            let machine = cores();
            let jobs = args.jobs.unwrap_or((machine / spec.threads).max(1)).max(1);
            let summary = run_local(
                &folder,
                &LocalOptions {
                    exe,
                    jobs,
                    cores: machine,
                },
                &mut |line| println!("{line}"),
            )?;
            println!(
                "grid: {} finished now, {} before, {} failed, {} held elsewhere, in {:.1} s",
                summary.finished.len(),
                summary.already_done,
                summary.failed.len(),
                summary.held.len(),
                summary.wall_seconds
            );
            println!("status: robocraft grid status {}", folder.root.display());
            println!(
                "tables: robocraft report {} --out {}/report",
                folder.root.display(),
                folder.root.display()
            );
            if !summary.failed.is_empty() {
                let names: Vec<String> = summary
                    .failed
                    .iter()
                    .map(|(n, e)| format!("{n}: {e}"))
                    .collect();
                anyhow::bail!(
                    "{} cell(s) failed (logs in {}/logs/):\n  {}",
                    names.len(),
                    folder.root.display(),
                    names.join("\n  ")
                );
            }
            Ok(())
        }
        Backend::Slurm => {
            if args.jobs.is_some() {
                anyhow::bail!("--jobs is for --backend local; Slurm runs one array task per cell");
            }
            let (todo, held) = slurm::cells_to_submit(&folder);
            if !held.is_empty() {
                println!("left out, still held by Slurm: {}", held.join(", "));
            }
            if todo.is_empty() {
                println!("nothing to submit: every cell is done or held by Slurm");
                return Ok(());
            }
            let array = slurm::write_array(&folder, &exe, &todo)?;
            println!(
                "wrote {} ({} array tasks; cells in {})",
                array.script.display(),
                todo.len(),
                array.cells_file.display()
            );
            if args.submit {
                let id = slurm::submit(&folder, &array)?;
                println!("submitted job {id}");
                println!("status: robocraft grid status {}", folder.root.display());
            } else {
                println!(
                    "submit: sbatch {}  (or add --submit, which records the job for grid status)",
                    array.script.display()
                );
            }
            Ok(())
        }
    }
}
