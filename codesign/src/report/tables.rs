//! The RQ1-RQ3 tables, rendered as CSV and Markdown.

use std::collections::BTreeMap;

use crate::decomposition::rq3_ratio;
use crate::finetune::FinetuneRecord;
use crate::result::RunResult;

/// A small table of strings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Column headers.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// An empty table with these column headers.
    pub fn with_header<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// A row of `label` followed by `fill` in every other column.
    pub fn filler_row(&self, label: &str, fill: &str) -> Vec<String> {
        std::iter::once(label.to_string())
            .chain(std::iter::repeat_n(
                fill.to_string(),
                self.header.len().saturating_sub(1),
            ))
            .collect()
    }

    /// CSV text (fields with commas or quotes are quoted).
    pub fn to_csv(&self) -> String {
        let quote = |s: &String| {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.clone()
            }
        };
        std::iter::once(&self.header)
            .chain(&self.rows)
            .map(|r| r.iter().map(quote).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    }

    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        if self.rows.is_empty() {
            return "(no runs for this table)\n".into();
        }
        let mut s = format!(
            "| {} |\n|{}|\n",
            self.header.join(" | "),
            vec!["---"; self.header.len()].join("|")
        );
        for r in &self.rows {
            s.push_str(&format!("| {} |\n", r.join(" | ")));
        }
        s
    }
}

/// `v` with `decimals` decimals; a value that rounds to zero reads `0.00`,
/// never `-0.00`.
pub fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.parse::<f64>() == Ok(0.0) {
        format!("{:.decimals$}", 0.0)
    } else {
        s
    }
}

/// `v` with its sign and `decimals` decimals; a value that rounds to zero
/// reads `+0.0`, never `-0.0`.
pub fn signed(v: f64, decimals: usize) -> String {
    let s = format!("{v:+.decimals$}");
    if s.parse::<f64>() == Ok(0.0) {
        format!("{:+.decimals$}", 0.0)
    } else {
        s
    }
}

fn f2(v: f64) -> String {
    fixed(v, 2)
}

/// RQ1: one row per (robot, searcher) of the finetuned runs.
pub fn rq1(results: &[RunResult]) -> Table {
    let mut t = Table {
        header: [
            "robot",
            "searcher",
            "base J(π0,ψ0)",
            "final J(πN,ψN)",
            "gain %",
            "base success",
            "final success",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for r in results.iter().filter(|r| r.finetune) {
        t.rows.push(vec![
            r.robot.clone(),
            r.searcher.clone(),
            f2(r.base()),
            f2(r.final_score()),
            signed(r.gain_percent(), 1),
            format!("{:.0} %", 100.0 * r.success.pi0_psi0),
            format!("{:.0} %", 100.0 * r.success.pin_psin),
        ]);
    }
    t
}

/// RQ2: the decomposition of each finetuned run.
pub fn rq2(results: &[RunResult]) -> Table {
    let mut t = Table {
        header: [
            "robot",
            "searcher",
            "J(π0,ψ0)",
            "J(π0,ψN)",
            "J(πN,ψ0)",
            "J(πN,ψN)",
            "ΔJ",
            "control",
            "morphology",
            "control share",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for r in results.iter().filter(|r| r.finetune) {
        let e = r.evaluations;
        let d = r.decomposition;
        let share = if d.delta.abs() > 1e-12 {
            f2(d.control / d.delta)
        } else {
            "-".into()
        };
        t.rows.push(vec![
            r.robot.clone(),
            r.searcher.clone(),
            f2(e.pi0_psi0),
            f2(e.pi0_psin),
            f2(e.pin_psi0),
            f2(e.pin_psin),
            f2(d.delta),
            f2(d.control),
            f2(d.morphology),
            share,
        ]);
    }
    t
}

/// RQ3: per robot, the best run without finetuning against the best finetuned run.
pub fn rq3(results: &[RunResult]) -> Table {
    let mut t = Table {
        header: [
            "robot",
            "base",
            "pretrained only (best)",
            "finetuned (best)",
            "ratio",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let mut by_robot: BTreeMap<&str, (Vec<&RunResult>, Vec<&RunResult>)> = BTreeMap::new();
    for r in results {
        let e = by_robot.entry(&r.robot).or_default();
        if r.finetune { e.0.push(r) } else { e.1.push(r) }
    }
    for (robot, (fine, pre)) in by_robot {
        let (Some(f), Some(p)) = (best_run(&fine), best_run(&pre)) else {
            continue;
        };
        let base = f.base();
        let ratio = rq3_ratio(base, p.final_score(), f.final_score()).map_or("-".into(), f2);
        t.rows.push(vec![
            robot.to_string(),
            f2(base),
            f2(p.final_score()),
            f2(f.final_score()),
            ratio,
        ]);
    }
    t
}

fn best_run<'a>(runs: &[&'a RunResult]) -> Option<&'a RunResult> {
    runs.iter()
        .copied()
        .max_by(|a, b| a.final_score().total_cmp(&b.final_score()))
}

/// In-loop against held-out scores, one row per run: what the search saw
/// and what the best morphology does on falls no part of the run saw.
pub fn scores(results: &[RunResult]) -> Table {
    let mut t = Table {
        header: [
            "robot",
            "searcher",
            "in-loop best",
            "in-loop falls",
            "held-out J(π0,ψ0)",
            "held-out J(π0,ψN)",
            "held-out J(πN,ψN)",
            "held-out falls",
            "search progress",
            "policies kept",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    for r in results {
        let e = &r.evaluations;
        let progress = r
            .search_progress
            .as_ref()
            .map_or("-".into(), |p| format!("{} {}", p.count, p.unit));
        let finetuned: Vec<_> = r.curve.iter().filter_map(|c| c.finetune.as_ref()).collect();
        let kept = if finetuned.is_empty() {
            "-".into()
        } else {
            format!(
                "{} of {} finetuned",
                finetuned.iter().filter(|f| f.accepted).count(),
                finetuned.len()
            )
        };
        t.rows.push(vec![
            r.robot.clone(),
            format!(
                "{}{}",
                r.searcher,
                if r.finetune { "" } else { " (no finetuning)" }
            ),
            f2(r.in_loop_best),
            r.eval_episodes.to_string(),
            f2(e.pi0_psi0),
            f2(e.pi0_psin),
            f2(e.pin_psin),
            r.final_episodes.to_string(),
            progress,
            kept,
        ]);
    }
    t
}

/// Per-iteration account of one run: the buffer, the finetuning and its guard.
pub fn iterations(r: &RunResult) -> Table {
    let mut t = Table {
        header: [
            "iteration",
            "buffer best",
            "buffer mean",
            "finetune train return",
            "guard π_i",
            "guard finetuned",
            "kept",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let opt = |v: Option<f64>| v.map_or("-".into(), f2);
    for c in &r.curve {
        let f = c.finetune.as_ref();
        t.rows.push(vec![
            c.iteration.to_string(),
            f2(c.best),
            f2(c.buffer_mean),
            opt(f.and_then(|f| f.train_return)),
            opt(f.and_then(|f| f.guard_before)),
            opt(f.and_then(|f| f.guard_after)),
            f.map_or("-".into(), kept_label),
        ]);
    }
    if let Some(f) = &r.final_finetune {
        t.rows.push(vec![
            "final (πN on ψN)".into(),
            "-".into(),
            "-".into(),
            opt(f.train_return),
            opt(f.guard_before),
            opt(f.guard_after),
            kept_label(f),
        ]);
    }
    t
}

/// Which policy a finetuning left: its own (and which checkpoint) or the previous one.
fn kept_label(f: &FinetuneRecord) -> String {
    if f.accepted {
        match f.kept_checkpoint {
            Some(at) => format!("finetuned (checkpoint at {at} steps)"),
            None => "finetuned".into(),
        }
    } else if f.kept_checkpoint == Some(0) {
        "previous (no checkpoint beat it)".into()
    } else {
        "previous".into()
    }
}
