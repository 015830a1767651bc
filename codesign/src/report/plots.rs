//! PNG plots of the reports (plotters, bitmap backend).
//!
//! Every text is drawn in [`FONT`], the system's monospace font, through
//! [`font`]. plotters' `ttf` backend rasterises each glyph (with font-kit)
//! onto its own canvas whose left edge is the pen position, and font-kit's
//! blit, where a glyph reaches left of that edge (a negative left side
//! bearing), shifts the glyph left and drops its rightmost pixel columns:
//! with the default sans-serif (DejaVu Sans here) the stems of `J` and `j`
//! vanish at label sizes ("best _ in the buffer"). A monospace font keeps
//! its glyphs inside their cells; DejaVu Sans Mono has no glyph reaching
//! left among ASCII and the Greek letters the labels use
//! (`codesign/tests/report_text.rs` checks every glyph of the font found).

use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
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

/// The font family of every text in the plots (see the module's notes).
pub const FONT: FontFamily<'static> = FontFamily::Monospace;

/// Size (pixels) of tick labels and legends.
pub const LABEL_SIZE: f64 = 13.0;
/// Size of axis descriptions.
pub const DESC_SIZE: f64 = 15.0;
/// Size of captions.
pub const CAPTION_SIZE: f64 = 22.0;

/// `FONT` at `size` pixels.
pub fn font(size: f64) -> FontDesc<'static> {
    FontDesc::new(FONT, size, FontStyle::Normal)
}

/// The ticks of an iteration axis for iterations `0..=last`: whole
/// numbers, every 1, 2, 5, 10, 20, 50, ... iterations so that at most 11
/// are drawn.
pub fn iteration_ticks(last: usize) -> Vec<f64> {
    let mut step = 1;
    let mut k = 0;
    while last / step > 10 {
        k += 1;
        step = [1, 2, 5][k % 3] * 10usize.pow((k / 3) as u32);
    }
    (0..=last).step_by(step).map(|i| i as f64).collect()
}

/// The label of a tick on a whole-number axis (iterations, env steps): the
/// nearest whole number, never `-0`.
pub fn integer_tick(x: &f64) -> String {
    format!("{}", x.round() as i64)
}

/// The label of a tick on a value axis: at most 5 decimals, at least one,
/// trailing zeros dropped (as plotters' own), but zero is always `0.0`:
/// plotters' own prints a key point a rounding error below zero (-1.4e-17
/// on an axis from -0.11 to 0.73) as `-0.0`.
pub fn value_tick(v: &f64) -> String {
    // Adding 0.0 turns -0.0 into 0.0.
    let r = (v * 1e5).round() / 1e5 + 0.0;
    let s = format!("{r:.5}");
    let t = s.trim_end_matches('0');
    if t.ends_with('.') {
        format!("{t}0")
    } else {
        t.to_owned()
    }
}

/// A file-name-safe slug of a robot as a run names it: a bundled name
/// stays itself (`bez1`), `uhg:bez1` becomes `uhg_bez1`, and a profile
/// path names the robot by its folder when the file is a `profile.toml`
/// (`examples/robots/my_robot/profile.toml` → `my_robot`), else by the
/// file's stem (`tall.toml` → `tall`). Characters other than ASCII
/// letters, digits, `-`, `_` and `.` become `_`.
pub fn robot_slug(robot: &str) -> String {
    let path = Path::new(robot);
    let name = if robot.ends_with(".toml") {
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or(robot);
        match path
            .parent()
            .and_then(|p| p.file_name())
            .and_then(|s| s.to_str())
        {
            Some(folder) if stem == "profile" => folder,
            _ => stem,
        }
    } else {
        robot
    };
    let slug: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if slug.is_empty() {
        "robot".into()
    } else {
        slug
    }
}

/// An f64 axis with ticks (and grid lines) exactly at `ticks`. plotters'
/// own `WithKeyPoints` over an f64 axis has no value formatter, which its
/// mesh requires even where every label is formatted by hand.
struct TickedAxis {
    inner: RangedCoordf64,
    ticks: Vec<f64>,
}

impl TickedAxis {
    fn new(range: Range<f64>, ticks: Vec<f64>) -> Self {
        Self {
            inner: range.into(),
            ticks,
        }
    }
}

impl Ranged for TickedAxis {
    type ValueType = f64;
    // Never used: each chart gives its own label formatter.
    type FormatOption = DefaultFormatting;

    fn range(&self) -> Range<f64> {
        self.inner.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }
}

/// File names handed out once each: a name taken already gets `_2`, `_3`, ...
#[derive(Default)]
struct FileNames(BTreeSet<String>);

impl FileNames {
    fn claim(&mut self, stem: &str) -> String {
        let mut name = stem.to_owned();
        let mut k = 1;
        while !self.0.insert(name.clone()) {
            k += 1;
            name = format!("{stem}_{k}");
        }
        name
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

/// Writes every plot; returns their paths. File names carry the robot's
/// [`robot_slug`], made unique within the report.
pub fn write_plots(results: &[RunResult], out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    let mut by_robot: BTreeMap<&str, Vec<&RunResult>> = BTreeMap::new();
    for r in results {
        by_robot.entry(&r.robot).or_default().push(r);
    }
    let mut slugs = FileNames::default();
    let mut names = FileNames::default();
    for (robot, runs) in &by_robot {
        let slug = slugs.claim(&robot_slug(robot));
        let p = out.join(names.claim(&format!("curve_{slug}")) + ".png");
        curve_plot(robot, runs, &p)?;
        files.push(p);
        for r in runs.iter().filter(|r| !r.parameters.is_empty()) {
            let suffix = if r.finetune { "" } else { "_pretrained" };
            let stem = format!("parameters_{slug}_{}{suffix}", r.searcher);
            let p = out.join(names.claim(&stem) + ".png");
            parameter_plot(r, &p)?;
            files.push(p);
        }
    }
    if results.iter().any(|r| r.finetune) {
        let p = out.join(names.claim("decomposition") + ".png");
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
    let title = format!("{robot}: best score per iteration");
    let last = runs
        .iter()
        .flat_map(|r| r.curve.iter().map(|c| c.iteration))
        .max()
        .unwrap_or(0)
        .max(1);
    let values: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.curve.iter().map(|c| c.best))
        .collect();
    let (lo, hi) = bounds(&values);
    let mut chart = ChartBuilder::on(&root)
        .caption(&title, caption_font(&root, &title))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            TickedAxis::new(0f64..last as f64, iteration_ticks(last)),
            lo..hi,
        )
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .label_style(font(LABEL_SIZE))
        .axis_desc_style(font(DESC_SIZE))
        .x_desc("iteration")
        .y_desc("best J in the buffer")
        .x_label_formatter(&integer_tick)
        .y_label_formatter(&value_tick)
        .draw()
        .map_err(|e| err(path, e))?;
    for (k, r) in runs.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(
                LineSeries::new(
                    r.curve.iter().map(|c| (c.iteration as f64, c.best)),
                    colour.stroke_width(2),
                )
                .point_size(3),
            )
            .map_err(|e| err(path, e))?
            .label(label(r))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight, path)?;
    root.present().map_err(|e| err(path, e))
}

/// The chart's legend, in [`FONT`].
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    path: &Path,
) -> Result<(), ReportError> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(font(LABEL_SIZE))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(path, e))
}

/// [`font`] for `title` as a caption on `root`: [`CAPTION_SIZE`], smaller
/// (down to [`LABEL_SIZE`]) where a long title (a robot given as a
/// profile path) would not fit the width.
fn caption_font(root: &DrawingArea<BitMapBackend<'_>, Shift>, title: &str) -> FontDesc<'static> {
    let room = f64::from(root.dim_in_pixel().0.saturating_sub(30));
    let width = root
        .estimate_text_size(title, &TextStyle::from(font(CAPTION_SIZE)))
        .map_or(0.0, |(w, _)| f64::from(w));
    if width <= room {
        return font(CAPTION_SIZE);
    }
    font((CAPTION_SIZE * room / width).floor().max(LABEL_SIZE))
}

/// Width in pixels of the widest of `labels` in [`font`]`(LABEL_SIZE)`.
fn widest(root: &DrawingArea<BitMapBackend<'_>, Shift>, labels: &[String]) -> u32 {
    let style = TextStyle::from(font(LABEL_SIZE));
    labels
        .iter()
        .filter_map(|l| root.estimate_text_size(l, &style).ok())
        .map(|(w, _)| w)
        .max()
        .unwrap_or(0)
}

/// A horizontal bar chart's frame: one row per label (the first on top),
/// values along x in `lo..hi` (widened on the right for the legend).
fn bar_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    path: &Path,
    title: &str,
    rows: &'a [String],
    (lo, hi): (f64, f64),
    x_desc: &str,
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, TickedAxis>>, ReportError>
{
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let n = rows.len();
    let centres: Vec<f64> = (0..n).map(|k| k as f64 + 0.5).collect();
    // Room for the legend on the right of the longest bar.
    let hi = hi + 0.45 * (hi - lo);
    let mut chart = ChartBuilder::on(root)
        .caption(title, caption_font(root, title))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(widest(root, rows) + 20)
        .build_cartesian_2d(lo..hi, TickedAxis::new(0f64..n as f64, centres))
        .map_err(|e| err(path, e))?;
    let row_label = move |y: &f64| {
        let from_top = n as i64 - 1 - y.floor() as i64;
        usize::try_from(from_top)
            .ok()
            .and_then(|k| rows.get(k))
            .cloned()
            .unwrap_or_default()
    };
    chart
        .configure_mesh()
        .disable_y_mesh()
        .label_style(font(LABEL_SIZE))
        .axis_desc_style(font(DESC_SIZE))
        .x_desc(x_desc)
        .x_label_formatter(&value_tick)
        .y_label_formatter(&row_label)
        .draw()
        .map_err(|e| err(path, e))?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, n as f64)],
            BLACK.stroke_width(1),
        )))
        .map_err(|e| err(path, e))?;
    Ok(chart)
}

/// The bottom of row `k` (from the top) of `n` in a [`bar_chart`].
fn row(n: usize, k: usize) -> f64 {
    (n - 1 - k) as f64
}

/// The RQ2 decomposition: per finetuned run, the control and morphology
/// contributions as stacked horizontal bars (each on the side of zero of
/// its sign) and ΔJ, their sum, as a black mark.
fn decomposition_plot(results: &[RunResult], path: &Path) -> Result<(), ReportError> {
    let runs: Vec<&RunResult> = results.iter().filter(|r| r.finetune).collect();
    let n = runs.len();
    let mut names: Vec<String> = runs
        .iter()
        .map(|r| format!("{}/{}", r.robot, r.searcher))
        .collect();
    // Runs of one robot and searcher differ by their seeds.
    let twice: Vec<bool> = names
        .iter()
        .map(|a| names.iter().filter(|b| *b == a).count() > 1)
        .collect();
    for ((name, r), twice) in names.iter_mut().zip(&runs).zip(twice) {
        if twice {
            name.push_str(&format!(" seed {}", r.seed));
        }
    }
    let root = BitMapBackend::new(path, (900, 170 + 44 * n.max(2) as u32)).into_drawing_area();
    let mut values = vec![0.0];
    for r in &runs {
        let d = r.decomposition;
        values.extend([
            d.delta,
            d.control.min(0.0) + d.morphology.min(0.0),
            d.control.max(0.0) + d.morphology.max(0.0),
        ]);
    }
    let mut chart = bar_chart(
        &root,
        path,
        "ΔJ = control + morphology",
        &names,
        bounds(&values),
        "contribution to ΔJ",
    )?;
    let red = RGBColor(214, 39, 40);
    let teal = RGBColor(0, 128, 128);
    let mut control = Vec::new();
    let mut morphology = Vec::new();
    let mut delta = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let d = r.decomposition;
        let y = row(n, k);
        // Stack each part on the side of zero it belongs to.
        let (mut pos, mut neg) = (0.0, 0.0);
        for (v, bars) in [(d.control, &mut control), (d.morphology, &mut morphology)] {
            let (a, b) = if v >= 0.0 {
                pos += v;
                (pos - v, pos)
            } else {
                neg += v;
                (neg, neg - v)
            };
            bars.push([(a, y + 0.25), (b, y + 0.75)]);
        }
        delta.push(vec![(d.delta, y + 0.12), (d.delta, y + 0.88)]);
    }
    for (bars, colour, name) in [(control, red, "control"), (morphology, teal, "morphology")] {
        chart
            .draw_series(bars.into_iter().map(|b| Rectangle::new(b, colour.filled())))
            .map_err(|e| err(path, e))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], colour.filled()));
    }
    chart
        .draw_series(
            delta
                .into_iter()
                .map(|line| PathElement::new(line, BLACK.stroke_width(3))),
        )
        .map_err(|e| err(path, e))?
        .label("ΔJ")
        .legend(|(x, y)| {
            PathElement::new(vec![(x + 8, y - 7), (x + 8, y + 7)], BLACK.stroke_width(3))
        });
    legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
    root.present().map_err(|e| err(path, e))
}

/// Initial (grey) vs optimised (blue) value of each parameter, one row each.
fn parameter_plot(r: &RunResult, path: &Path) -> Result<(), ReportError> {
    let n = r.parameters.len();
    let root = BitMapBackend::new(path, (900, 170 + 30 * n.max(4) as u32)).into_drawing_area();
    let values: Vec<f64> = r
        .parameters
        .iter()
        .flat_map(|p| [p.initial, p.optimised])
        .chain([0.0])
        .collect();
    let names: Vec<String> = r.parameters.iter().map(|p| p.name.clone()).collect();
    let title = format!(
        "{} / {}: initial vs optimised parameters",
        r.robot,
        label(r)
    );
    let mut chart = bar_chart(
        &root,
        path,
        &title,
        &names,
        bounds(&values),
        "value (scale factor)",
    )?;
    let grey = RGBColor(160, 160, 160);
    let blue = COLOURS[0];
    let rows = |upper: bool, value: fn(&crate::result::ParameterValue) -> f64| {
        let (a, b) = if upper { (0.52, 0.88) } else { (0.12, 0.48) };
        r.parameters
            .iter()
            .enumerate()
            .map(move |(k, p)| {
                let y = row(n, k);
                [(0.0, y + a), (value(p), y + b)]
            })
            .collect::<Vec<_>>()
    };
    for (bars, colour, name) in [
        (rows(true, |p| p.initial), grey, "initial ψ0"),
        (rows(false, |p| p.optimised), blue, "optimised ψN"),
    ] {
        chart
            .draw_series(bars.into_iter().map(|b| Rectangle::new(b, colour.filled())))
            .map_err(|e| err(path, e))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], colour.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight, path)?;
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
        .caption(title, caption_font(root, title))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..max_x, y)
        .map_err(|e| err(out, e))?;
    // Env steps are whole numbers; below 10 plotters' ticks are fractions.
    let x_tick: &dyn Fn(&f64) -> String = if max_x >= 10.0 {
        &integer_tick
    } else {
        &value_tick
    };
    chart
        .configure_mesh()
        .label_style(font(LABEL_SIZE))
        .axis_desc_style(font(DESC_SIZE))
        .x_desc("env steps")
        .y_desc(y_desc)
        .x_label_formatter(x_tick)
        .y_label_formatter(&value_tick)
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
    legend(&mut chart, SeriesLabelPosition::LowerRight, out)?;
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
    // Columns by name, as `robocraft_agents::run::EPISODES_CSV_HEADER` writes them.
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
    legend(&mut chart, SeriesLabelPosition::UpperLeft, out)?;
    root.present().map_err(|e| err(out, e))?;
    Ok(true)
}
