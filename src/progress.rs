//! How `robocraft codesign` shows its progress: indicatif's bar on a
//! terminal; timestamped lines on stdout where stderr is not one (CI, logs,
//! a Slurm job), since indicatif then hides the bar and every line printed
//! through it.
//!
//! In a log, a phase that reports nothing for minutes (the final
//! evaluations, the selection of ψN, a finetuning, a slow search round)
//! looks hung, so the lines come with a heartbeat: whenever no line has
//! been printed for [`heartbeat_interval`] (30 s, or
//! `ROBOCRAFT_PROGRESS_SECONDS`), a thread prints one saying which phase is
//! running, for how long, and how many evaluations are done.

use std::io::IsTerminal;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use robocraft_codesign::Event;
use robocraft_codesign::report::fixed;

/// The environment variable that sets the heartbeat interval (whole
/// seconds, at least 1).
pub const INTERVAL_VAR: &str = "ROBOCRAFT_PROGRESS_SECONDS";

/// The heartbeat interval without [`INTERVAL_VAR`].
const DEFAULT_INTERVAL: Duration = Duration::from_secs(30);

/// The longest silence between two progress lines: [`INTERVAL_VAR`] when
/// it holds a whole number of seconds ≥ 1 (else a warning and 30 s).
pub fn heartbeat_interval() -> Duration {
    match std::env::var(INTERVAL_VAR) {
        Err(_) => DEFAULT_INTERVAL,
        Ok(v) => match v.trim().parse::<u64>() {
            Ok(s) if s >= 1 => Duration::from_secs(s),
            _ => {
                eprintln!(
                    "robocraft: {INTERVAL_VAR}='{v}': expected whole seconds >= 1; using {} s",
                    DEFAULT_INTERVAL.as_secs()
                );
                DEFAULT_INTERVAL
            }
        },
    }
}

/// What the lines have said so far (shared with the heartbeat thread).
struct Said {
    /// When the run (or its resumption) started.
    started: Instant,
    /// When the last line was printed.
    last_line: Instant,
    /// The phase running, as its last stage line named it.
    phase: String,
    /// When it started.
    phase_since: Instant,
    /// Evaluations done and in all.
    done: usize,
    total: usize,
    /// The last tenth of the evaluations shown.
    shown_tenth: Option<usize>,
}

impl Said {
    fn stamp(&self) -> String {
        let t = self.started.elapsed().as_secs();
        format!("[{:02}:{:02}:{:02}]", t / 3600, t / 60 % 60, t % 60)
    }

    fn line(&mut self, text: &str) {
        println!("{} {text}", self.stamp());
        self.last_line = Instant::now();
    }
}

/// Plain lines with a heartbeat thread; the thread ends when this is dropped.
pub struct Lines {
    said: Arc<Mutex<Said>>,
    stop: Option<mpsc::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Lines {
    fn new(total: usize, interval: Duration) -> Self {
        let now = Instant::now();
        let said = Arc::new(Mutex::new(Said {
            started: now,
            last_line: now,
            phase: "starting".into(),
            phase_since: now,
            done: 0,
            total,
            shown_tenth: None,
        }));
        let (stop, stopped) = mpsc::channel::<()>();
        let shared = said.clone();
        let tick = interval.min(Duration::from_secs(1));
        let thread = std::thread::spawn(move || {
            loop {
                match stopped.recv_timeout(tick) {
                    Err(RecvTimeoutError::Timeout) => {}
                    _ => return,
                }
                let mut s = shared.lock().unwrap_or_else(|p| p.into_inner());
                if s.last_line.elapsed() >= interval {
                    let text = format!(
                        "still {} ({} s so far; {}/{} evaluations)",
                        s.phase,
                        s.phase_since.elapsed().as_secs(),
                        s.done,
                        s.total
                    );
                    s.line(&text);
                }
            }
        });
        Self {
            said,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    fn show(&self, event: Event) {
        let mut s = self.said.lock().unwrap_or_else(|p| p.into_inner());
        match event {
            Event::Evaluated { done, total, score } => {
                s.done = done;
                s.total = total;
                let tenth = done * 10 / total.max(1);
                if s.shown_tenth != Some(tenth) {
                    s.shown_tenth = Some(tenth);
                    s.line(&format!(
                        "{done}/{total} evaluations, last J {}",
                        fixed(score, 2)
                    ));
                }
            }
            Event::Iteration { index, best, mean } => {
                s.line(&iteration_line(index, best, mean));
                s.phase = format!("after iteration {index}");
                s.phase_since = Instant::now();
            }
            Event::Stage(text) => {
                s.line(&text);
                s.phase = text;
                s.phase_since = Instant::now();
            }
        }
    }
}

impl Drop for Lines {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A co-design run's progress display (see the module docs).
pub enum Progress {
    /// The bar, with the iteration lines printed above it.
    Bar(ProgressBar),
    /// Timestamped lines with a heartbeat.
    Lines(Lines),
}

impl Progress {
    /// The display for a run of `total` evaluations: a bar where stderr is
    /// a terminal, else lines (printing the first one now).
    pub fn new(total: usize) -> Self {
        if !std::io::stderr().is_terminal() {
            return Self::Lines(Lines::new(total, heartbeat_interval()));
        }
        let bar = ProgressBar::new(total as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} evaluations {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        // A tick a second: the elapsed time moves while a phase is silent.
        bar.enable_steady_tick(Duration::from_secs(1));
        Self::Bar(bar)
    }

    /// Whether this display writes plain lines.
    pub fn is_lines(&self) -> bool {
        matches!(self, Self::Lines(_))
    }

    /// Shows one event of the run.
    pub fn show(&mut self, event: Event) {
        match self {
            Self::Bar(bar) => match event {
                Event::Evaluated { done, score, .. } => {
                    bar.set_position(done as u64);
                    bar.set_message(format!("last J {}", fixed(score, 2)));
                }
                Event::Iteration { index, best, mean } => {
                    bar.println(iteration_line(index, best, mean))
                }
                Event::Stage(s) => bar.set_message(s),
            },
            Self::Lines(lines) => lines.show(event),
        }
    }

    /// Clears the bar (lines: stops the heartbeat).
    pub fn finish(self) {
        if let Self::Bar(bar) = self {
            bar.finish_and_clear();
        }
    }
}

fn iteration_line(index: usize, best: f64, mean: f64) -> String {
    format!(
        "iteration {index}: buffer best {}, mean {}",
        fixed(best, 2),
        fixed(mean, 2)
    )
}
