//! `robocraft report`: the RQ1-RQ3 tables and plots from finished co-design runs.

use std::path::PathBuf;

use robocraft_codesign::report::{load_results, write_report};

/// Arguments of `robocraft report`.
#[derive(clap::Args)]
pub struct Args {
    /// Co-design run folders (each with a `result.json`).
    #[arg(required_unless_present = "training")]
    pub runs: Vec<PathBuf>,
    /// A training run folder (from `robocraft train`): plot its learning
    /// curve (and, per design, its get-ups from falls) instead.
    #[arg(long)]
    pub training: Option<PathBuf>,
    /// Output folder for the CSV, Markdown and PNG files.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// Leave out the MuJoCo renders (designs, get-up GIFs, filmstrips).
    #[arg(long)]
    pub no_pictures: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    // A grid folder (`robocraft grid`): the paper's Table II, Table III and Fig. 4.
    if let Some(grid) = args
        .runs
        .iter()
        .find(|d| robocraft_grid::GridFolder::is_grid(d))
    {
        anyhow::ensure!(
            args.runs.len() == 1,
            "{} is a grid folder: report it on its own",
            grid.display()
        );
        let folder = robocraft_grid::GridFolder::open(grid)?;
        let c = robocraft_grid::collate::write(&folder, &args.out)?;
        println!("{}", c.text);
        println!("report: {} ({} files)", c.markdown.display(), c.files.len());
        return Ok(());
    }
    if let Some(run) = &args.training {
        std::fs::create_dir_all(&args.out)?;
        let png = args.out.join("learning_curve.png");
        robocraft_codesign::report::learning_curve(
            &run.join("episodes.csv"),
            &png,
            &format!("training run {}", run.display()),
        )?;
        println!("learning curve: {}", png.display());
        let png = args.out.join("success_curve.png");
        if robocraft_codesign::report::success_curve(
            &run.join("episodes.csv"),
            &png,
            &format!("get-ups from falls, training run {}", run.display()),
        )? {
            println!("get-up curve: {}", png.display());
        }
        if !args.no_pictures {
            let md = super::report_media::add_training_media(run, &args.out)?;
            println!("report: {}", md.display());
        }
        return Ok(());
    }
    let results = load_results(&args.runs)?;
    let files = write_report(&results, &args.out)?;
    if !args.no_pictures {
        super::report_media::add_codesign_media(&args.runs, &args.out, &files.markdown)?;
    }
    println!("{}", std::fs::read_to_string(&files.markdown)?);
    println!(
        "report: {} ({} files)",
        files.markdown.display(),
        files.files.len()
    );
    Ok(())
}
