//! PNG plots of the reports (plotters, bitmap backend).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::ReportError;
use crate::result::RunResult;

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

/// Writes every plot; returns their paths.
pub fn write_plots(results: &[RunResult], out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    let mut by_robot: BTreeMap<&str, Vec<&RunResult>> = BTreeMap::new();
    for r in results {
        by_robot.entry(&r.robot).or_default().push(r);
    }
    for (robot, runs) in &by_robot {
        let p = out.join(format!("curve_{robot}.png"));
        curve_plot(robot, runs, &p)?;
        files.push(p);
        for r in runs.iter().filter(|r| !r.parameters.is_empty()) {
            let suffix = if r.finetune {
                String::new()
            } else {
                "_pretrained".into()
            };
            let p = out.join(format!("parameters_{robot}_{}{suffix}.png", r.searcher));
            parameter_plot(r, &p)?;
            files.push(p);
        }
    }
    if results.iter().any(|r| r.finetune) {
        let p = out.join("decomposition.png");
        decomposition_plot(results, &p)?;
        files.push(p);
    }
    Ok(files)
}

fn label(r: &RunResult) -> String {
    if r.finetune {
        r.searcher.clone()
    } else {
        format!("{} (pretrained only)", r.searcher)
    }
}

/// Best buffer score per iteration, one line per run of the robot.
fn curve_plot(robot: &str, runs: &[&RunResult], path: &Path) -> Result<(), ReportError> {
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let n = runs.iter().map(|r| r.curve.len()).max().unwrap_or(1).max(2);
    let values: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.curve.iter().map(|c| c.best))
        .collect();
    let (lo, hi) = bounds(&values);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{robot}: best score per iteration"),
            ("sans-serif", 26),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(n - 1) as f64, lo..hi)
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .y_desc("best J in the buffer")
        .draw()
        .map_err(|e| err(path, e))?;
    for (k, r) in runs.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                r.curve.iter().map(|c| (c.iteration as f64, c.best)),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(path, e))?
            .label(label(r))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(path, e))?;
    root.present().map_err(|e| err(path, e))
}

/// The RQ2 decomposition as stacked bars (control below, morphology above).
fn decomposition_plot(results: &[RunResult], path: &Path) -> Result<(), ReportError> {
    let runs: Vec<&RunResult> = results.iter().filter(|r| r.finetune).collect();
    let root = BitMapBackend::new(path, (160 + 110 * runs.len() as u32, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let mut values = vec![0.0];
    for r in &runs {
        let d = r.decomposition;
        values.extend([
            d.control,
            d.morphology,
            d.control + d.morphology,
            d.control.min(0.0) + d.morphology.min(0.0),
        ]);
        values.push(d.control.max(0.0) + d.morphology.max(0.0));
    }
    let (lo, hi) = bounds(&values);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "ΔJ: control (red) and morphology (teal)",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(70)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..runs.len() as f64, lo..hi)
        .map_err(|e| err(path, e))?;
    let names: Vec<String> = runs
        .iter()
        .map(|r| format!("{}/{}", r.robot, r.searcher))
        .collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(runs.len().max(1))
        .x_label_formatter(&|x| names.get(x.floor() as usize).cloned().unwrap_or_default())
        .y_desc("contribution to ΔJ")
        .draw()
        .map_err(|e| err(path, e))?;
    let red = RGBColor(214, 39, 40);
    let teal = RGBColor(0, 128, 128);
    for (k, r) in runs.iter().enumerate() {
        let d = r.decomposition;
        let x0 = k as f64 + 0.2;
        let x1 = k as f64 + 0.8;
        // Stack each part on the side of zero it belongs to.
        let (mut pos, mut neg) = (0.0, 0.0);
        for (v, colour) in [(d.control, red), (d.morphology, teal)] {
            let (a, b) = if v >= 0.0 {
                let a = pos;
                pos += v;
                (a, pos)
            } else {
                let a = neg;
                neg += v;
                (neg, a)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, a), (x1, b)],
                    colour.filled(),
                )))
                .map_err(|e| err(path, e))?;
        }
    }
    root.present().map_err(|e| err(path, e))
}

/// Initial (grey) vs optimised (blue) value of each parameter.
fn parameter_plot(r: &RunResult, path: &Path) -> Result<(), ReportError> {
    let n = r.parameters.len();
    let root = BitMapBackend::new(path, ((220 + 30 * n) as u32, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let values: Vec<f64> = r
        .parameters
        .iter()
        .flat_map(|p| [p.initial, p.optimised])
        .chain([0.0])
        .collect();
    let (lo, hi) = bounds(&values);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{} / {}: initial vs optimised parameters",
                r.robot,
                label(r)
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(150)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..n as f64, lo.min(0.0)..hi)
        .map_err(|e| err(path, e))?;
    let names: Vec<String> = r.parameters.iter().map(|p| p.name.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n.max(1))
        .x_label_style(
            ("sans-serif", 12)
                .into_font()
                .transform(FontTransform::Rotate90),
        )
        .x_label_formatter(&|x| names.get(x.floor() as usize).cloned().unwrap_or_default())
        .y_desc("value (scale factor)")
        .draw()
        .map_err(|e| err(path, e))?;
    let grey = RGBColor(160, 160, 160);
    for (k, p) in r.parameters.iter().enumerate() {
        let x = k as f64;
        chart
            .draw_series([
                Rectangle::new([(x + 0.1, 0.0), (x + 0.45, p.initial)], grey.filled()),
                Rectangle::new(
                    [(x + 0.5, 0.0), (x + 0.85, p.optimised)],
                    COLOURS[0].filled(),
                ),
            ])
            .map_err(|e| err(path, e))?;
    }
    root.present().map_err(|e| err(path, e))
}

fn bounds(values: &[f64]) -> (f64, f64) {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// The axes of a training-run plot: env steps against `y`, on a white `root`.
fn training_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    out: &Path,
    title: &str,
    max_x: f64,
    y: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    ReportError,
> {
    root.fill(&WHITE).map_err(|e| err(out, e))?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..max_x, y)
        .map_err(|e| err(out, e))?;
    chart
        .configure_mesh()
        .x_desc("env steps")
        .y_desc(y_desc)
        .draw()
        .map_err(|e| err(out, e))?;
    Ok(chart)
}

fn read_episodes(episodes_csv: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(episodes_csv).map_err(|e| ReportError::Run {
        path: episodes_csv.to_owned(),
        message: e.to_string(),
    })
}

/// The learning curve of a training run: every episode's return (light
/// dots) and the mean of the last 50 (line) against env steps, from the
/// run's `episodes.csv` (`env_step,return,length,…`).
pub fn learning_curve(episodes_csv: &Path, out: &Path, title: &str) -> Result<(), ReportError> {
    let text = read_episodes(episodes_csv)?;
    let points: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut it = l.split(',');
            Some((it.next()?.parse().ok()?, it.next()?.parse().ok()?))
        })
        .collect();
    if points.is_empty() {
        return Err(ReportError::Run {
            path: episodes_csv.to_owned(),
            message: "no finished episodes yet".into(),
        });
    }
    let window = 50;
    let smooth: Vec<(f64, f64)> = (0..points.len())
        .map(|i| {
            let from = i.saturating_sub(window - 1);
            let slice = &points[from..=i];
            (
                points[i].0,
                slice.iter().map(|p| p.1).sum::<f64>() / slice.len() as f64,
            )
        })
        .collect();
    let max_x = points.last().map_or(1.0, |p| p.0).max(1.0);
    let (lo, hi) = bounds(&points.iter().map(|p| p.1).collect::<Vec<_>>());
    let root = BitMapBackend::new(out, (900, 540)).into_drawing_area();
    let mut chart = training_chart(&root, out, title, max_x, lo.min(0.0)..hi, "episode return")?;
    chart
        .draw_series(
            points
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 1, COLOURS[0].mix(0.25).filled())),
        )
        .map_err(|e| err(out, e))?;
    chart
        .draw_series(LineSeries::new(smooth, COLOURS[3].stroke_width(2)))
        .map_err(|e| err(out, e))?
        .label(format!("mean of the last {window} episodes"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLOURS[3].stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(out, e))?;
    root.present().map_err(|e| err(out, e))
}

/// One design's get-up curve: (env step, share of get-ups) per fall start.
#[derive(Clone, Debug, PartialEq)]
pub struct GetUpSeries {
    /// The design.
    pub robot: String,
    /// At each of its fall-start episodes, the share of get-ups among its
    /// last [`SUCCESS_WINDOW`].
    pub points: Vec<(f64, f64)>,
}

/// The series of [`success_curve`] from the text of an `episodes.csv`, per
/// design in order of first appearance.
pub fn get_up_series(episodes_csv_text: &str) -> Vec<GetUpSeries> {
    let mut lines = episodes_csv_text.lines();
    // Columns by name, as `robocraft_agents::episode_log::HEADER` writes them.
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| header.iter().position(|&h| h == name);
    let (Some(c_robot), Some(c_start), Some(c_success)) =
        (column("robot"), column("start"), column("success"))
    else {
        return Vec::new();
    };
    let mut series: Vec<GetUpSeries> = Vec::new();
    let mut outcomes: Vec<Vec<f64>> = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(step), Some(&robot), Some(&"fall"), Some(success)) = (
            f.first().and_then(|s| s.parse::<f64>().ok()),
            f.get(c_robot),
            f.get(c_start),
            f.get(c_success).and_then(|s| s.parse::<f64>().ok()),
        ) else {
            continue;
        };
        if robot.is_empty() {
            continue;
        }
        let k = series
            .iter()
            .position(|d| d.robot == robot)
            .unwrap_or_else(|| {
                series.push(GetUpSeries {
                    robot: robot.to_owned(),
                    points: Vec::new(),
                });
                outcomes.push(Vec::new());
                series.len() - 1
            });
        outcomes[k].push(success);
        let window = &outcomes[k][outcomes[k].len().saturating_sub(SUCCESS_WINDOW)..];
        let share = window.iter().sum::<f64>() / window.len() as f64;
        series[k].points.push((step, share));
    }
    series
}

/// How many of a design's latest fall-start episodes a point of the
/// get-up curve averages.
pub const SUCCESS_WINDOW: usize = 100;

/// The get-up curve of a training run: per design, the share of get-ups
/// among its last [`SUCCESS_WINDOW`] fall-start episodes against env steps,
/// from the `robot`, `start` and `success` columns of the run's
/// `episodes.csv`. Returns false, writing nothing, where the log has no
/// such rows (a run logged before the columns existed).
pub fn success_curve(episodes_csv: &Path, out: &Path, title: &str) -> Result<bool, ReportError> {
    let designs = get_up_series(&read_episodes(episodes_csv)?);
    if designs.is_empty() {
        return Ok(false);
    }
    let max_x = designs
        .iter()
        .filter_map(|d| d.points.last().map(|p| p.0))
        .fold(1.0, f64::max);
    let root = BitMapBackend::new(out, (900, 540)).into_drawing_area();
    let y_desc = format!("get-ups, last {SUCCESS_WINDOW} falls");
    let mut chart = training_chart(&root, out, title, max_x, 0.0..1.0, &y_desc)?;
    for (k, GetUpSeries { robot, points }) in designs.into_iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| err(out, e))?
            .label(robot)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(out, e))?;
    root.present().map_err(|e| err(out, e))?;
    Ok(true)
}
