//! `robocraft report`: the RQ1-RQ3 tables and plots from finished co-design runs.

use std::path::PathBuf;

use robocraft_codesign::report::{load_results, write_report};

/// Arguments of `robocraft report`.
#[derive(clap::Args)]
pub struct Args {
    /// Run folders (each with a `result.json`).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output folder for the CSV, Markdown and PNG files.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let results = load_results(&args.runs)?;
    let files = write_report(&results, &args.out)?;
    println!("{}", std::fs::read_to_string(&files.markdown)?);
    println!(
        "report: {} ({} files)",
        files.markdown.display(),
        files.files.len()
    );
    Ok(())
}
