//! A grid folder's finished cells as the paper's tables and figure
//! (`robocraft report GRID_DIR --out OUT`):
//!
//! - **Table II** (`table2.md`, `table2.csv`): robots as columns; a row for
//!   the base, J(π0, ψ0), and one per searcher, J(πN, ψN) of its
//!   finetuned runs (mean over seeds), the best searcher per robot in bold;
//!   a last column with each searcher's average gain over the robots, and
//!   a line with the paper's headline figure, the best searchers' average
//!   gain.
//! - **Table III** (`table3.md`, `table3.csv`): per robot, the RQ3 ratio
//!   (pretrained − base) / (finetuned − base) for the robot's best
//!   searcher of Table II, "pretrained" the same searcher's run without
//!   finetuning; robots whose co-design gained nothing are marked, as the
//!   paper leaves Wolfgang out.
//! - **Fig. 4** (`fig4.png`, `fig4.csv`, in `fig4.md`): per robot, the best
//!   searcher's ΔJ split into control and morphology (Eqs. 2-1, 2-2),
//!   normalised to shares |control| / (|control| + |morphology|), stacked.
//!
//! Cells that have not finished are marked `—` (Markdown) or left empty
//! (CSV), and listed. The results are read with
//! [`robocraft_codesign::report::load_results`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;
use robocraft_codesign::RunResult;
use robocraft_codesign::report::{LABEL_SIZE, font};
use robocraft_codesign::report::{Table, fixed, signed};
use robocraft_codesign::rq3_ratio;
use robocraft_codesign::search::SearcherKind;

use crate::folder::GridFolder;

/// Fig. 4's value of one robot: (best searcher, control, morphology), `None` when missing.
pub type Fig4Value = (String, Option<(String, f64, f64)>);

/// Table III's value of one robot: (best searcher, base, pretrained, finetuned, ratio).
pub type Table3Value = (String, Option<(String, f64, Option<f64>, f64, Option<f64>)>);

/// Mark of a missing (unfinished) cell.
pub const MISSING: &str = "—";

/// The paper's name of a searcher (Table II's row labels), from the
/// searcher registry; a name it does not know is shown as it is.
pub fn searcher_label(s: &str) -> &str {
    match s.parse::<SearcherKind>() {
        Ok(kind) => kind.label(),
        Err(_) => s,
    }
}

/// The finished runs of a grid, by (robot, searcher, finetune), over seeds.
#[derive(Clone, Debug, Default)]
pub struct Collated {
    /// Robots in the grid's order.
    pub robots: Vec<String>,
    /// Searchers in the grid's order.
    pub searchers: Vec<String>,
    /// Finished runs.
    pub runs: BTreeMap<(String, String, bool), Vec<RunResult>>,
    /// Cells not finished.
    pub missing: Vec<String>,
    /// Cells in all.
    pub cells: usize,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

impl Collated {
    /// Reads every finished cell of a grid folder.
    pub fn load(folder: &GridFolder) -> anyhow::Result<Self> {
        let spec = &folder.record.spec;
        let mut c = Collated {
            robots: spec.robots.clone(),
            searchers: spec
                .searchers
                .iter()
                .map(|s| s.as_str().to_string())
                .collect(),
            cells: folder.cells().len(),
            ..Default::default()
        };
        for cell in folder.cells() {
            let dir = folder.cell_dir(cell);
            if !dir.join("result.json").is_file() {
                c.missing.push(cell.name.clone());
                continue;
            }
            let mut r = robocraft_codesign::report::load_results(std::slice::from_ref(&dir))?;
            let r = r.pop().context("load_results returned nothing")?;
            c.runs
                .entry((cell.robot.clone(), cell.searcher.clone(), cell.finetune))
                .or_default()
                .push(r);
        }
        Ok(c)
    }

    fn runs(&self, robot: &str, searcher: &str, finetune: bool) -> &[RunResult] {
        self.runs
            .get(&(robot.to_string(), searcher.to_string(), finetune))
            .map_or(&[], |v| v.as_slice())
    }

    /// J(π0, ψ0) of a robot: the mean over its finished finetuned runs
    /// (else its runs without finetuning).
    pub fn base(&self, robot: &str) -> Option<f64> {
        for ft in [true, false] {
            let all = self
                .searchers
                .iter()
                .flat_map(|s| self.runs(robot, s, ft))
                .map(|r| r.base());
            if let Some(m) = mean(all) {
                return Some(m);
            }
        }
        None
    }

    /// J(πN, ψN) of a (robot, searcher, finetune), mean over seeds.
    pub fn final_score(&self, robot: &str, searcher: &str, finetune: bool) -> Option<f64> {
        mean(
            self.runs(robot, searcher, finetune)
                .iter()
                .map(|r| r.final_score()),
        )
    }

    /// The best finetuned searcher of a robot (Table II's bold).
    pub fn best_searcher(&self, robot: &str) -> Option<(&str, f64)> {
        self.searchers
            .iter()
            .filter_map(|s| self.final_score(robot, s, true).map(|v| (s.as_str(), v)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Table II: (Markdown table, CSV table, the headline line).
    pub fn table2(&self) -> (Table, Table, String) {
        let mut header = vec!["Methods".to_string()];
        header.extend(self.robots.iter().cloned());
        header.push("average gain".into());
        let mut md = Table::with_header(header);
        let mut csv = Table::with_header(
            std::iter::once("method".to_string())
                .chain(self.robots.iter().cloned())
                .chain(["average_gain_percent".to_string()]),
        );
        let mut base_md = vec!["Base (initial design)".to_string()];
        let mut base_csv = vec!["base".to_string()];
        for r in &self.robots {
            let b = self.base(r);
            base_md.push(b.map_or(MISSING.into(), |v| fixed(v, 2)));
            base_csv.push(b.map_or(String::new(), |v| fixed(v, 4)));
        }
        base_md.push(String::new());
        base_csv.push(String::new());
        md.rows.push(base_md);
        csv.rows.push(base_csv);
        for s in &self.searchers {
            let mut row_md = vec![searcher_label(s).to_string()];
            let mut row_csv = vec![s.clone()];
            let mut gains = Vec::new();
            for r in &self.robots {
                let v = self.final_score(r, s, true);
                let best = self.best_searcher(r).is_some_and(|(b, _)| b == s);
                row_md.push(match v {
                    None => MISSING.into(),
                    Some(v) if best => format!("**{}**", fixed(v, 2)),
                    Some(v) => fixed(v, 2),
                });
                row_csv.push(v.map_or(String::new(), |v| fixed(v, 4)));
                if let (Some(v), Some(b)) = (v, self.base(r)) {
                    gains.push(100.0 * (v - b) / b.abs().max(1e-9));
                }
            }
            let g = mean(gains.iter().copied());
            row_md.push(g.map_or(MISSING.into(), |g| format!("{} %", signed(g, 1))));
            row_csv.push(g.map_or(String::new(), |g| fixed(g, 2)));
            md.rows.push(row_md);
            csv.rows.push(row_csv);
        }
        let best: Vec<f64> = self
            .robots
            .iter()
            .filter_map(|r| {
                let (_, v) = self.best_searcher(r)?;
                let b = self.base(r)?;
                Some(100.0 * (v - b) / b.abs().max(1e-9))
            })
            .collect();
        let headline = match mean(best.iter().copied()) {
            Some(g) => format!(
                "With the best searcher per robot (bold), co-design changes J by {} % on average over {} of {} robots (the paper: +44.55 % over 7).",
                signed(g, 2),
                best.len(),
                self.robots.len()
            ),
            None => "No robot has a finished finetuned run yet.".into(),
        };
        (md, csv, headline)
    }

    /// Table III rows: robot → (best searcher, base, pretrained, finetuned, ratio).
    #[allow(
        clippy::type_complexity,
        reason = "Table III's row: robot, then best searcher with its two terms and their spreads"
    )]
    pub fn table3_values(
        &self,
    ) -> Vec<(String, Option<(String, f64, Option<f64>, f64, Option<f64>)>)> {
        self.robots
            .iter()
            .map(|r| {
                let v = self.best_searcher(r).and_then(|(s, fin)| {
                    let base = self.base(r)?;
                    let pre = self.final_score(r, s, false);
                    let ratio = pre.and_then(|p| {
                        if fin - base > 1e-12 {
                            rq3_ratio(base, p, fin)
                        } else {
                            None
                        }
                    });
                    Some((s.to_string(), base, pre, fin, ratio))
                });
                (r.clone(), v)
            })
            .collect()
    }

    /// Table III: (Markdown table, CSV table).
    pub fn table3(&self) -> (Table, Table) {
        let values = self.table3_values();
        let mut header = vec![String::new()];
        header.extend(self.robots.iter().cloned());
        let mut searcher_row = vec!["best searcher (Table II)".to_string()];
        let mut ratio_row = vec!["Pretrained vs. Finetuned".to_string()];
        let mut csv = Table::with_header([
            "robot",
            "best_searcher",
            "base",
            "pretrained",
            "finetuned",
            "ratio",
        ]);
        for (robot, v) in &values {
            match v {
                None => {
                    searcher_row.push(MISSING.into());
                    ratio_row.push(MISSING.into());
                    csv.rows.push(csv.filler_row(robot, ""));
                }
                Some((s, base, pre, fin, ratio)) => {
                    searcher_row.push(searcher_label(s).to_string());
                    ratio_row.push(match (pre, ratio) {
                        (None, _) => format!("{MISSING} (no run without finetuning)"),
                        (Some(_), None) => "— (no gain)".into(),
                        (Some(_), Some(r)) => fixed(*r, 2),
                    });
                    csv.rows.push(vec![
                        robot.clone(),
                        s.clone(),
                        fixed(*base, 4),
                        pre.map_or(String::new(), |p| fixed(p, 4)),
                        fixed(*fin, 4),
                        ratio.map_or(String::new(), |r| fixed(r, 4)),
                    ]);
                }
            }
        }
        (
            Table {
                header,
                rows: vec![searcher_row, ratio_row],
            },
            csv,
        )
    }

    /// Fig. 4's values: robot → (best searcher, control, morphology) of ΔJ, mean over seeds.
    pub fn fig4_values(&self) -> Vec<Fig4Value> {
        self.robots
            .iter()
            .map(|r| {
                let v = self.best_searcher(r).and_then(|(s, _)| {
                    let runs = self.runs(r, s, true);
                    let c = mean(runs.iter().map(|x| x.decomposition.control))?;
                    let m = mean(runs.iter().map(|x| x.decomposition.morphology))?;
                    Some((s.to_string(), c, m))
                });
                (r.clone(), v)
            })
            .collect()
    }
}

/// Normalised shares (control, morphology) = |x| / (|control| + |morphology|); `None` when ΔJ's parts are both 0.
pub fn shares(control: f64, morphology: f64) -> Option<(f64, f64)> {
    let total = control.abs() + morphology.abs();
    (total > 1e-12).then(|| (control.abs() / total, morphology.abs() / total))
}

/// What [`write()`] produced.
#[derive(Clone, Debug)]
pub struct Collation {
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// The Markdown file with all three.
    pub markdown: PathBuf,
    /// Its text.
    pub text: String,
}

/// Writes Table II, Table III and Fig. 4 of a grid folder into `out`.
pub fn write(folder: &GridFolder, out: &Path) -> anyhow::Result<Collation> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let c = Collated::load(folder)?;
    let mut files = Vec::new();
    let put = |name: &str, text: &str, files: &mut Vec<PathBuf>| -> anyhow::Result<()> {
        let p = out.join(name);
        robocraft_fsutil::write_atomic(&p, text.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
        Ok(())
    };
    let spec = &folder.record.spec;
    let (t2, t2csv, headline) = c.table2();
    let (t3, t3csv) = c.table3();
    let fig = c.fig4_values();
    let mut fig_csv = Table::with_header([
        "robot",
        "best_searcher",
        "control",
        "morphology",
        "control_share",
        "morphology_share",
    ]);
    let mut fig_md = Table::with_header([
        "robot",
        "best searcher",
        "control",
        "morphology",
        "control share",
        "morphology share",
    ]);
    for (robot, v) in &fig {
        match v {
            None => {
                fig_csv.rows.push(fig_csv.filler_row(robot, ""));
                fig_md.rows.push(fig_md.filler_row(robot, MISSING));
            }
            Some((s, ctl, mor)) => {
                let sh = shares(*ctl, *mor);
                fig_csv.rows.push(vec![
                    robot.clone(),
                    s.clone(),
                    fixed(*ctl, 4),
                    fixed(*mor, 4),
                    sh.map_or(String::new(), |x| fixed(x.0, 4)),
                    sh.map_or(String::new(), |x| fixed(x.1, 4)),
                ]);
                fig_md.rows.push(vec![
                    robot.clone(),
                    searcher_label(s).to_string(),
                    fixed(*ctl, 2),
                    fixed(*mor, 2),
                    sh.map_or("- (ΔJ = 0)".into(), |x| format!("{:.0} %", 100.0 * x.0)),
                    sh.map_or("- (ΔJ = 0)".into(), |x| format!("{:.0} %", 100.0 * x.1)),
                ]);
            }
        }
    }
    let png = out.join("fig4.png");
    fig4_png(&fig, &png)?;
    files.push(png);

    let seeds: Vec<String> = spec.seeds.iter().map(|s| s.to_string()).collect();
    let finished = c.cells - c.missing.len();
    let mut md = format!(
        "# Grid {}: the paper's Table II, Table III and Fig. 4\n\n\
         Preset {}, seeds {} (values are means over seeds), {finished} of {} cells finished; \
         every J is the mean episode return over each run's held-out falls.\n",
        folder.root.display(),
        spec.preset_name(),
        seeds.join(", "),
        c.cells
    );
    if !c.missing.is_empty() {
        md.push_str(&format!(
            "\n{MISSING} marks a value whose cells have not finished: {}.\n",
            c.missing.join(", ")
        ));
    }
    let t2md = format!(
        "## Table II: fall recovery performance of the robots optimised through co-design\n\n\
         Base: J(π0, ψ0); a searcher: J(πN, ψN) of its finetuned runs; bold: the best searcher per robot; \
         average gain: (J − base) / |base| over the robots with a value.\n\n{}\n{headline}\n",
        t2.to_markdown()
    );
    let t3md = format!(
        "## Table III: final morphologies evolved under pretrained vs. finetuned control policies\n\n\
         (pretrained − base) / (finetuned − base), with the best searcher of Table II; \
         pretrained: its run without finetuning (J(π0, ψN)).\n\n{}",
        t3.to_markdown()
    );
    let f4md = format!(
        "## Fig. 4: contribution of control policy vs. morphology optimisation\n\n\
         The best searcher's ΔJ = control (Eq. 2-1) + morphology (Eq. 2-2), normalised to shares of |control| + |morphology|.\n\n\
         ![fig4](fig4.png)\n\n{}",
        fig_md.to_markdown()
    );
    md.push_str(&format!("\n{t2md}\n{t3md}\n{f4md}"));
    put("table2.md", &t2md, &mut files)?;
    put("table2.csv", &t2csv.to_csv(), &mut files)?;
    put("table3.md", &t3md, &mut files)?;
    put("table3.csv", &t3csv.to_csv(), &mut files)?;
    put("fig4.md", &f4md, &mut files)?;
    put("fig4.csv", &fig_csv.to_csv(), &mut files)?;
    put("grid_report.md", &md, &mut files)?;
    Ok(Collation {
        files,
        markdown: out.join("grid_report.md"),
        text: md,
    })
}

/// Control share (red, bottom) and morphology share (teal, top) per robot.
fn fig4_png(values: &[Fig4Value], path: &Path) -> anyhow::Result<()> {
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let n = values.len().max(1);
        let width = (160 + 110 * n as u32).max(600);
        let root = BitMapBackend::new(path, (width, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let labels: Vec<String> = values.iter().map(|(r, _)| r.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption("Contribution of control policy vs. morphology", font(20.0))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..1.0f64)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc("normalised share of |ΔJ| parts")
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(15.0))
            .draw()?;
        let red = RGBColor(214, 39, 40);
        let teal = RGBColor(0, 128, 128);
        let mut drew_legend = false;
        for (i, (_, v)) in values.iter().enumerate() {
            let x = i as f64;
            match v.as_ref().and_then(|(_, c, m)| shares(*c, *m)) {
                Some((c, m)) => {
                    let bar = |y0: f64, y1: f64, color: RGBColor| {
                        Rectangle::new([(x - 0.32, y0), (x + 0.32, y1)], color.filled())
                    };
                    let s1 = chart.draw_series(std::iter::once(bar(0.0, c, red)))?;
                    if !drew_legend {
                        s1.label("control policy").legend(move |(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 12, y + 5)], red.filled())
                        });
                    }
                    let s2 = chart.draw_series(std::iter::once(bar(c, c + m, teal)))?;
                    if !drew_legend {
                        s2.label("morphology").legend(move |(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 12, y + 5)], teal.filled())
                        });
                        drew_legend = true;
                    }
                }
                None => {
                    let text = if v.is_none() { "missing" } else { "ΔJ = 0" };
                    chart.draw_series(std::iter::once(Text::new(
                        text.to_string(),
                        (x - 0.3, 0.5),
                        font(LABEL_SIZE),
                    )))?;
                }
            }
        }
        if drew_legend {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(font(LABEL_SIZE))
                .draw()?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))
}
