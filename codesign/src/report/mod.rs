//! Experiment reports: the paper's three research questions from finished
//! co-design runs, as CSV, Markdown and PNG plots.
//!
//! - RQ1 (`rq1.*`): base J(π0, ψ0) against the final J(πN, ψN) for each
//!   searcher and robot, with the relative gain;
//! - RQ2 (`rq2.*`, `decomposition.png`): ΔJ split into the control and
//!   morphology contributions (Eqs. 2-1 and 2-2 with d = N_i);
//! - RQ3 (`rq3.*`): (pretrained − base) / (finetuned − base), comparing the
//!   best run without finetuning against the best finetuned run;
//! - `curve_<robot>.png`: best score per iteration per searcher;
//!   `parameters_<robot>_<searcher>.png`: initial vs optimised parameters,
//!   `<robot>` the robot's [`plots::robot_slug`] (a profile path's folder:
//!   `curve_my_robot.png`), names made unique with `_2`, `_3`, ...;
//! - [`DesignChanges`]: which parameters and groups of ψN moved beyond
//!   [`CHANGE_THRESHOLD`] of their range (the CLI's and the pictures' one count);
//! - [`showcase_falls`]: the held-out falls the get-up media show.

mod changes;
mod plots;
mod showcase;
mod tables;

pub use changes::{CHANGE_THRESHOLD, DesignChanges, ParameterChange};
pub use showcase::{ShowcaseFall, showcase_falls};

pub use plots::{
    CAPTION_SIZE, DESC_SIZE, GetUpSeries, LABEL_SIZE, SUCCESS_WINDOW, font, get_up_series,
    integer_tick, iteration_ticks, learning_curve, robot_slug, success_curve, value_tick,
};
pub use tables::{Table, fixed, iterations, rq1, rq2, rq3, scores, signed};

use std::path::{Path, PathBuf};

use crate::result::RunResult;

/// Errors of report building.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A run folder without a readable `result.json`.
    #[error("{path}: {message}")]
    Run {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Writing an output failed.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Reads `result.json` of each run folder (a folder without one is an error
/// naming it: the run has not finished).
pub fn load_results(dirs: &[PathBuf]) -> Result<Vec<RunResult>, ReportError> {
    dirs.iter()
        .map(|d| {
            let path = d.join("result.json");
            if !path.exists() {
                return Err(ReportError::Run {
                    path,
                    message: format!(
                        "not found (has the run finished? `robocraft codesign --resume {}` finishes it)",
                        d.display()
                    ),
                });
            }
            // Sealed: a report shows a run's results as the run wrote them.
            robocraft_fsutil::read_json_sealed(&path).map_err(|e| {
                // The error names the file already; the report's error does too.
                let text = e.to_string();
                let prefix = format!("{}: ", path.display());
                ReportError::Run {
                    message: text.strip_prefix(&prefix).unwrap_or(&text).to_string(),
                    path,
                }
            })
        })
        .collect()
}

/// Why the in-loop and held-out figures differ, and why a buffer member's
/// score moves between iterations.
const SCORES_EXPLAINED: &str = "
The in-loop best is the best morphology's score when the buffer was last
updated: under the policy of that iteration, over that iteration's search
falls. Each iteration draws new search falls and re-scores the buffer under
the newer policy, so a member's score changes between iterations for two
reasons: the policy changed, and a score that owed something to one set of
falls meets new ones (so the buffer's best can fall). The held-out columns are
the four final evaluations' falls, which no search, guard or finetuning saw:
they are the figures to quote. With `accept = \"if_better\"` a finetuned
policy is kept only when it beats its predecessor on the buffer's
morphologies and the initial design, over guard falls of its own, by the
configured number of standard errors (\"policies kept\").
";

/// What [`write_report`] produced.
#[derive(Clone, Debug, Default)]
pub struct ReportFiles {
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// The Markdown summary.
    pub markdown: PathBuf,
}

pub(crate) fn write_file(path: &Path, text: &str) -> Result<(), ReportError> {
    robocraft_fsutil::write_atomic(path, text.as_bytes()).map_err(|e| ReportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    })
}

/// Writes the RQ1-RQ3 tables (CSV and one Markdown file) and the plots into `out`.
pub fn write_report(results: &[RunResult], out: &Path) -> Result<ReportFiles, ReportError> {
    std::fs::create_dir_all(out).map_err(|e| ReportError::Write {
        path: out.to_owned(),
        message: e.to_string(),
    })?;
    let mut files = Vec::new();
    let rq1 = tables::rq1(results);
    let rq2 = tables::rq2(results);
    let rq3 = tables::rq3(results);
    for (name, table) in [("rq1", &rq1), ("rq2", &rq2), ("rq3", &rq3)] {
        let p = out.join(format!("{name}.csv"));
        write_file(&p, &table.to_csv())?;
        files.push(p);
    }
    let mut md = String::from("# RoboCraft co-design report\n\n");
    let settings: Vec<String> = results
        .iter()
        .map(|r| format!("{}/{}{}: preset {}, {} iterations, episodes of {} s, final evaluations over {} falls, seed {}",
            r.robot, r.searcher, if r.finetune { "" } else { " (no finetuning)" }, r.preset, r.iterations, r.episode_seconds, r.final_episodes, r.seed))
        .collect();
    md.push_str("Runs:\n\n");
    for s in settings {
        md.push_str(&format!("- {s}\n"));
    }
    md.push_str("\n## Scores: in the loop and on held-out falls\n\n");
    md.push_str(&tables::scores(results).to_markdown());
    md.push_str(SCORES_EXPLAINED);
    for r in results.iter().filter(|r| !r.curve.is_empty()) {
        md.push_str(&format!(
            "\n### Iterations of {}/{}\n\n",
            r.robot, r.searcher
        ));
        md.push_str(&tables::iterations(r).to_markdown());
    }
    md.push_str("\n## RQ1: effectiveness (mean episode return)\n\n");
    md.push_str(&rq1.to_markdown());
    md.push_str("\n## RQ2: control vs morphology (Eqs. 2-1 and 2-2, d = N_i)\n\n");
    md.push_str(&rq2.to_markdown());
    md.push_str(
        "\n## RQ3: pretrained vs finetuned evaluator, (pretrained − base) / (finetuned − base)\n\n",
    );
    md.push_str(&rq3.to_markdown());
    let plots = plots::write_plots(results, out)?;
    if !plots.is_empty() {
        md.push_str("\n## Plots\n\n");
        for p in &plots {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            md.push_str(&format!("![{name}]({name})\n\n"));
        }
    }
    files.extend(plots);
    let markdown = out.join("report.md");
    write_file(&markdown, &md)?;
    files.push(markdown.clone());
    Ok(ReportFiles { files, markdown })
}
