//! Algorithm 1: iterative joint optimisation of the control policy and the
//! morphology of one design.
//!
//! ```text
//! π ← π0 (pretrained over the initial designs)
//! for i in 0..N_i:
//!     F_i ← iteration i's search falls (a seeded stream, see crate::falls)
//!     for j in 0..N_r:  S_i += N_s morphologies asked from the searcher Ω,
//!                       each scored J(π_i, ψ) over F_i; tell Ω
//!     if i = 0: B_0 = Top-K(S_0)
//!     else:     re-evaluate B_{i−1} under π_i over F_i;  B_i = Top-K(B_{i−1} ∪ S_i)
//!     finetune π_i on episodes of B_i's morphologies (and ψ0's share) → π'
//!     accept = "always":    π_{i+1} = π'
//!     accept = "if_better": π_{i+1} = π' if J(π', B_i ∪ ψ0) beats J(π_i, B_i ∪ ψ0)
//!                           by guard_z standard errors over iteration i's
//!                           guard falls (paired), else π_i
//! finally: J(π0|πN, ψ0|ψN) over the held-out falls (RQ1, RQ2)
//! ```
//!
//! A buffer member's score changes between iterations for two reasons, both
//! intended: it is re-scored under the newer policy π_i, and on iteration
//! i's new falls (so a score that was luck on one set of falls regresses).
//!
//! A run is a folder (see [`RunPaths`]). Its progress is a small
//! `state.json`, rewritten atomically after every finished evaluation, with
//! the searcher's snapshot in a versioned file beside it; morphologies are
//! stored once by content hash; the policy of each iteration is a
//! checkpoint. A run killed at any point resumes with [`CodesignRun::resume`]
//! and ends with exactly the result of an uninterrupted run: evaluations are
//! pure functions of (policy, morphology, falls); an interrupted finetuning
//! restarts from the iteration's checkpoint; and the uninterrupted run
//! continues from the checkpoint it just wrote, like a resumed one does.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use robocraft_env::fall_recovery::episodes_batched;
use robocraft_env::fall_recovery::{EpisodeRecord, EvalSummary, FallRecoveryEnv, evaluate_batched};
use robocraft_env::morphology::{DesignSpace, MorphologyCache, MorphologyStore};
use robocraft_env::vector::VectorEnv;
use robocraft_env::{CompiledRobot, robots};
use robocraft_fsutil::{read_json_sealed, write_json_sealed};
use serde::{Deserialize, Serialize};

use crate::config::CodesignConfig;
use crate::controller::{Controller, ControllerError, ControllerLoader, FinetuneStats};
use crate::decomposition::FourEvaluations;
use crate::falls::{FallSet, Stream, set_seed};
use crate::finetune::{Accept, FinetuneLog, FinetuneRecord, finetune_pool};
use crate::paired::PairedGain;
use crate::priority_buffer::{PriorityBuffer, Scored};
use crate::result::{HeldOutReturns, IterationSummary, ParameterValue, RunFalls, RunResult};
use crate::search::{Searcher, SearcherState, make_searcher};
use robocraft_agents::run::mean;
use robocraft_agents::run::tensorboard::{EventWriter, ScalarSink, SharedWriter};

/// Errors of a co-design run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] crate::config_error::ConfigError),
    /// The env or the design space failed.
    #[error(transparent)]
    Env(#[from] robocraft_env::EnvError),
    /// The searcher failed.
    #[error(transparent)]
    Search(#[from] crate::search::SearchError),
    /// The policy side failed.
    #[error("policy: {0}")]
    Controller(ControllerError),
    /// A run-folder problem.
    #[error("{path}: {message}")]
    Folder {
        /// The path.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// A file utility's error arrives as the env error that wraps it, as
/// everything the env crate reports does.
impl From<robocraft_fsutil::FsError> for RunError {
    fn from(e: robocraft_fsutil::FsError) -> Self {
        Self::Env(e.into())
    }
}

/// Result type of runs.
pub type Result<T, E = RunError> = std::result::Result<T, E>;

/// The files of a run folder.
#[derive(Clone, Debug)]
pub struct RunPaths {
    /// The folder.
    pub root: PathBuf,
}

impl RunPaths {
    /// The run's settings (TOML).
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// Progress of the loop.
    pub fn state(&self) -> PathBuf {
        self.root.join("state.json")
    }
    /// Searcher snapshot number `v`.
    pub fn searcher(&self, v: u64) -> PathBuf {
        self.root.join("searcher").join(format!("{v:08}.json"))
    }
    /// Buffer and samples of iteration `i`.
    pub fn iteration(&self, i: usize) -> PathBuf {
        self.root.join("iterations").join(format!("{i:04}.json"))
    }
    /// Every evaluated morphology's MJCF, named by hash.
    pub fn morphologies(&self) -> PathBuf {
        self.root.join("morphologies")
    }
    /// Policy checkpoint π_i.
    pub fn policy(&self, i: usize) -> PathBuf {
        self.root.join("policy").join(format!("iter_{i:04}"))
    }
    /// The final finetuning's policy (`[final_finetune]`).
    pub fn final_policy(&self) -> PathBuf {
        self.root.join("policy").join("final")
    }
    /// TensorBoard event files.
    pub fn tensorboard(&self) -> PathBuf {
        self.root.join("tensorboard")
    }
    /// The best morphology's MJCF.
    pub fn best_mjcf(&self) -> PathBuf {
        self.root.join("best.xml")
    }
    /// The run's result (the reports' input).
    pub fn result(&self) -> PathBuf {
        self.root.join("result.json")
    }
    /// The run's own report folder.
    pub fn report(&self) -> PathBuf {
        self.root.join("report")
    }
}

/// Where the loop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
enum Stage {
    Sample,
    Rescore,
    Finetune,
    /// `accept = "if_better"`: scoring π_i and the finetuned π' on the buffer.
    Guard,
    Final,
    Done,
}

/// What a guard found: whether the finetuned policy is kept, both
/// policies' mean scores, the gain it asked for, and the falls.
struct GuardVerdict {
    accepted: bool,
    before: f64,
    after: f64,
    margin: f64,
    falls: FallSet,
}

impl GuardVerdict {
    /// Writes the verdict into a finetuning's record.
    fn record_in(&self, r: &mut FinetuneRecord) {
        r.guard_before = Some(self.before);
        r.guard_after = Some(self.after);
        r.guard_margin = Some(self.margin);
        r.guard_falls = Some(self.falls);
        r.accepted = self.accepted;
    }
}

/// A finetuning's record before any guard has scored it.
fn unguarded_record(stats: &FinetuneStats, accept: Accept, accepted: bool) -> FinetuneRecord {
    FinetuneRecord {
        steps: stats.steps,
        train_return: stats.mean_return,
        accept,
        guard_before: None,
        guard_after: None,
        guard_margin: None,
        guard_falls: None,
        kept_checkpoint: stats.kept_at,
        accepted,
    }
}

/// The final evaluations, in the order they are run.
const FINALS: [&str; 4] = ["pi0_psi0", "pi0_psin", "pin_psi0", "pin_psin"];

/// A final evaluation's name as the reports write it (`pi0_psin`: `J(π0, ψN)`).
fn final_label(name: &str) -> &'static str {
    match name {
        "pi0_psi0" => "J(π0, ψ0)",
        "pi0_psin" => "J(π0, ψN)",
        "pin_psi0" => "J(πN, ψ0)",
        _ => "J(πN, ψN)",
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct LoopState {
    iteration: usize,
    stage: Stage,
    round: usize,
    /// Candidates asked in the current round (unit box), empty until asked.
    candidates: Vec<Vec<f64>>,
    /// Finished evaluations of the current round.
    round_scores: Vec<Scored>,
    /// Finished samples of the current iteration (all rounds told).
    samples: Vec<Scored>,
    /// Re-evaluated buffer members of the current iteration.
    rescored: Vec<Scored>,
    /// Whether the initial design has been scored (`include_initial`).
    #[serde(default)]
    initial_done: bool,
    /// Returns under πN of ψ0, then of the final buffer's members, per
    /// selection fall (`select_episodes`). An earlier version's state kept
    /// only their means, under `selection`, which a resume ignores: those
    /// runs score the selection again, on the same falls.
    #[serde(default)]
    selection_returns: Vec<Vec<f64>>,
    buffer: PriorityBuffer,
    searcher_version: u64,
    /// Current policy π_i, relative to the run folder (`None`: π0 itself).
    policy: Option<PathBuf>,
    /// The finished finetuning of the current iteration, until the guard decides.
    #[serde(default)]
    finetuned: Option<FinetuneRecord>,
    /// The final finetuning of πN on ψN (`[final_finetune]`), once trained;
    /// `accepted` is final once `final_finetune_done`.
    #[serde(default)]
    final_finetuned: Option<FinetuneRecord>,
    #[serde(default)]
    final_finetune_done: bool,
    /// Guard returns of π_i, then of π': per buffer member, per guard fall
    /// (the final finetuning's guard: of ψN alone).
    #[serde(default)]
    guard_before: Vec<Vec<f64>>,
    #[serde(default)]
    guard_after: Vec<Vec<f64>>,
    curve: Vec<IterationSummary>,
    finals: Vec<(String, EvalSummary)>,
    /// Each held-out fall's return of the finished final evaluations, in
    /// `finals`' order (an earlier version's state has none: its result
    /// then records no per-fall returns).
    #[serde(default)]
    final_returns: Vec<(String, Vec<f64>)>,
    evaluations_done: usize,
    elapsed_seconds: f64,
    /// `config.toml` as the run started, to refuse a resume with edited
    /// settings. Every sealed state has it (the seal came after it), so a
    /// resume refuses a state without it rather than skip the check.
    #[serde(default)]
    config_text: Option<String>,
    /// This run's id, inside the sealed part of its searcher snapshots, so
    /// that another run's snapshot is refused (`None`: a run of an earlier
    /// version, whose snapshots name no run).
    #[serde(default)]
    run_id: Option<String>,
}

/// What the loop reports as it goes (for progress bars and logs).
#[derive(Clone, Debug)]
pub enum Event {
    /// One morphology was evaluated.
    Evaluated {
        /// Evaluations finished so far.
        done: usize,
        /// Evaluations in the whole run.
        total: usize,
        /// Its score.
        score: f64,
    },
    /// An iteration's buffer was updated.
    Iteration {
        /// The iteration.
        index: usize,
        /// Best buffer score.
        best: f64,
        /// Mean buffer score.
        mean: f64,
    },
    /// A stage started (free text).
    Stage(String),
}

/// What a run builds from its config: the design space and its compiled
/// morphologies, the initial design, and the evaluation envs.
struct Parts {
    space: Arc<DesignSpace>,
    cache: MorphologyCache,
    base: Arc<CompiledRobot>,
    venv: VectorEnv<FallRecoveryEnv>,
}

/// A co-design run (see the module docs).
pub struct CodesignRun {
    config: CodesignConfig,
    paths: RunPaths,
    parts: Parts,
    loader: Box<dyn ControllerLoader>,
    controller: Box<dyn Controller>,
    searcher: Box<dyn Searcher>,
    state: LoopState,
    started: Instant,
    /// TensorBoard scalars of this session (a new event file per session),
    /// shared with the finetuning trainer; `Err` once it could not be opened.
    tensorboard: Option<std::result::Result<SharedWriter, ()>>,
    /// The run folder's one-writer lock, held while this value lives.
    _lock: robocraft_fsutil::RunLock,
}

fn folder_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Folder {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

/// The one setting a resumed run may change: whether a diverging step stops
/// the run or ends its episode. A run stopped by a diverging design would
/// otherwise stop again at the same step on every resume.
const RESUMABLE_SETTING: &str = "env.on_unstable";

/// The settings that differ between two config texts: (key, old, new).
fn changed_settings(old: &str, new: &str) -> Vec<(String, String, String)> {
    fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<(String, String)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => flatten(&key, t, out),
                v => out.push((key, v.to_string())),
            }
        }
    }
    let table = |text: &str| {
        let mut out = Vec::new();
        if let Ok(t) = text.parse::<toml::Table>() {
            flatten("", &t, &mut out);
        }
        out
    };
    let (a, b) = (table(old), table(new));
    let get = |v: &[(String, String)], k: &str| {
        v.iter()
            .find(|(key, _)| key == k)
            .map_or("(absent)".to_string(), |(_, v)| v.clone())
    };
    let mut keys: Vec<&String> = a.iter().chain(&b).map(|(k, _)| k).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| get(&a, k) != get(&b, k))
        .map(|k| (k.clone(), get(&a, k), get(&b, k)))
        .collect()
}

/// A new run's id: its settings, folder, process and start time, hashed
/// with the standard library's randomly keyed hasher, so that two runs
/// (even of one config in one folder) never share one.
fn new_run_id(config_text: &str, dir: &Path) -> String {
    use std::hash::BuildHasher;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let h = std::collections::hash_map::RandomState::new().hash_one((
        config_text,
        dir,
        std::process::id(),
        nanos,
    ));
    format!("{h:016x}")
}

/// Writes a searcher snapshot, sealed and bound to the run `run_id` (none:
/// a run of an earlier version, whose snapshots are unbound).
fn write_snapshot(path: &Path, snapshot: &SearcherState, run_id: Option<&str>) -> Result<()> {
    match run_id {
        Some(id) => robocraft_fsutil::write_json_sealed_for(path, snapshot, id)?,
        None => write_json_sealed(path, snapshot)?,
    }
    Ok(())
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| folder_err(path, e))?;
    robocraft_fsutil::write_atomic(path, text.as_bytes())?;
    Ok(())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| folder_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| folder_err(path, format!("corrupt: {e}")))
}

impl CodesignRun {
    /// Starts a new run in `dir` (which must not hold a run already): writes
    /// its settings, searcher and state at iteration 0, then opens it as
    /// [`CodesignRun::resume`] does, so a new run and a resumed one are built
    /// by the same code.
    pub fn start(
        config: CodesignConfig,
        dir: &Path,
        pi0: &Path,
        make_loader: &dyn Fn(&CodesignConfig) -> Box<dyn ControllerLoader>,
    ) -> Result<Self> {
        config.validate()?;
        let paths = RunPaths {
            root: dir.to_owned(),
        };
        // Taken before the check: of two runs started on one folder, one runs
        // and the other is told who holds it.
        let lock = robocraft_fsutil::RunLock::acquire(dir)?;
        if paths.state().exists() {
            return Err(folder_err(
                dir,
                "holds a run already: resume it with --resume, or choose another --out",
            ));
        }
        let mut config = config;
        config.policy = Some(pi0.to_owned());
        // π0 and the robot are checked before anything is written.
        make_loader(&config)
            .load(pi0)
            .map_err(RunError::Controller)?;
        let base = robots::compile(&config.robot)?;
        let searcher = make_searcher(
            config.searcher,
            DesignSpace::for_robot(&base)?.dim(),
            config.seed,
            &config.searchers,
        )?;
        std::fs::create_dir_all(dir).map_err(|e| folder_err(dir, e))?;
        let text = toml::to_string_pretty(&config).map_err(|e| folder_err(&paths.config(), e))?;
        robocraft_fsutil::write_atomic(paths.config(), text.as_bytes())?;
        let state = LoopState {
            iteration: 0,
            stage: Stage::Sample,
            round: 0,
            candidates: Vec::new(),
            round_scores: Vec::new(),
            samples: Vec::new(),
            rescored: Vec::new(),
            initial_done: false,
            selection_returns: Vec::new(),
            buffer: PriorityBuffer::new(config.buffer_size),
            searcher_version: 0,
            policy: None,
            finetuned: None,
            final_finetuned: None,
            final_finetune_done: false,
            guard_before: Vec::new(),
            guard_after: Vec::new(),
            curve: Vec::new(),
            finals: Vec::new(),
            final_returns: Vec::new(),
            evaluations_done: 0,
            elapsed_seconds: 0.0,
            run_id: Some(new_run_id(&text, dir)),
            config_text: Some(text),
        };
        write_snapshot(
            &paths.searcher(state.searcher_version),
            &searcher.state()?,
            state.run_id.as_deref(),
        )?;
        write_json_sealed(paths.state(), &state)?;
        Self::open(paths, lock, make_loader)
    }

    /// Resumes the run in `dir` where it stopped.
    pub fn resume(
        dir: &Path,
        make_loader: &dyn Fn(&CodesignConfig) -> Box<dyn ControllerLoader>,
    ) -> Result<Self> {
        let paths = RunPaths {
            root: dir.to_owned(),
        };
        if !paths.state().exists() {
            return Err(folder_err(
                dir,
                "is not a co-design run folder (no state.json)",
            ));
        }
        let lock = robocraft_fsutil::RunLock::acquire(dir)?;
        Self::open(paths, lock, make_loader)
    }

    /// Opens the run folder whose lock this process holds, checking that its
    /// settings are still those it started with.
    fn open(
        paths: RunPaths,
        lock: robocraft_fsutil::RunLock,
        make_loader: &dyn Fn(&CodesignConfig) -> Box<dyn ControllerLoader>,
    ) -> Result<Self> {
        let text =
            std::fs::read_to_string(paths.config()).map_err(|e| folder_err(&paths.config(), e))?;
        let config =
            crate::config::parse_run_config(&text).map_err(|e| folder_err(&paths.config(), e))?;
        config.validate()?;
        let loader = make_loader(&config);
        let mut state: LoopState = read_json_sealed(paths.state())?;
        let Some(started) = &state.config_text else {
            return Err(folder_err(
                &paths.state(),
                "records no config_text (the settings the run started with), which every state \
                 this program seals has: a resume checks its settings against them; restore the \
                 file, or start a new run",
            ));
        };
        if *started != text {
            let changed = changed_settings(started, &text);
            if changed.is_empty() || changed.iter().any(|(k, _, _)| k != RESUMABLE_SETTING) {
                let list: Vec<String> = changed
                    .iter()
                    .map(|(k, old, new)| format!("{k}: {old} → {new}"))
                    .collect();
                let list = if list.is_empty() {
                    "its text, not its values".to_string()
                } else {
                    list.join(", ")
                };
                return Err(folder_err(
                    &paths.config(),
                    format!(
                        "changed since the run started ({list}): a resumed run keeps its settings \
                         (all but {RESUMABLE_SETTING}); restore the file, or start a new run with --out"
                    ),
                ));
            }
            // The run goes on under the changed rule, and the state says so.
            state.config_text = Some(text.clone());
        }
        let path = paths.searcher(state.searcher_version);
        let snapshot: SearcherState = match &state.run_id {
            Some(id) => robocraft_fsutil::read_json_sealed_for(&path, id)?,
            None => read_json_sealed(&path)?,
        };
        let searcher = snapshot.restore()?;
        let policy = match &state.policy {
            Some(p) => paths.root.join(p),
            None => config
                .policy
                .clone()
                .ok_or_else(|| folder_err(&paths.config(), "names no policy"))?,
        };
        let controller = loader.load(&policy).map_err(RunError::Controller)?;
        let parts = Self::build(&config, &paths)?;
        Ok(Self {
            config,
            paths,
            parts,
            loader,
            controller,
            searcher,
            state,
            started: Instant::now(),
            tensorboard: None,
            _lock: lock,
        })
    }

    fn build(config: &CodesignConfig, paths: &RunPaths) -> Result<Parts> {
        let base = robots::compile(&config.robot)?;
        let space = Arc::new(DesignSpace::for_robot(&base)?);
        let cache = MorphologyCache::new(space.clone())
            .with_store(MorphologyStore::open(paths.morphologies())?)
            .with_capacity(256);
        // `threads` is at least 1 (checked with the config), so the
        // vector env runs on exactly that many.
        let venv = VectorEnv::fall_recovery(
            std::slice::from_ref(&base),
            &config.env,
            config.envs,
            config.threads,
        )?;
        Ok(Parts {
            space,
            cache,
            base,
            venv,
        })
    }

    /// The run's folder layout.
    pub fn paths(&self) -> &RunPaths {
        &self.paths
    }

    /// The settings.
    pub fn config(&self) -> &CodesignConfig {
        &self.config
    }

    fn save_state(&mut self) -> Result<()> {
        self.state.elapsed_seconds += self.started.elapsed().as_secs_f64();
        self.started = Instant::now();
        write_json_sealed(self.paths.state(), &self.state)?;
        Ok(())
    }

    fn save_searcher(&self) -> Result<()> {
        write_snapshot(
            &self.paths.searcher(self.state.searcher_version),
            &self.searcher.state()?,
            self.state.run_id.as_deref(),
        )
    }

    /// Writes a new searcher snapshot, then the state that points at it, then
    /// drops the old snapshot: a kill between the two writes leaves the state
    /// pointing at the previous, still present, snapshot.
    fn commit_searcher(&mut self) -> Result<()> {
        let old = self.state.searcher_version;
        self.state.searcher_version += 1;
        self.save_searcher()?;
        self.save_state()?;
        let _ = std::fs::remove_file(self.paths.searcher(old));
        Ok(())
    }

    /// This session's TensorBoard writer, opened on first use. Logging
    /// never stops the run: a file that cannot be written is reported once.
    fn tensorboard(&mut self) -> Option<SharedWriter> {
        if self.tensorboard.is_none() {
            let dir = self.paths.tensorboard();
            let _ = std::fs::create_dir_all(&dir);
            self.tensorboard = Some(EventWriter::create(&dir).map(SharedWriter::new).map_err(
                |e| {
                    eprintln!("TensorBoard logging off: {e}");
                },
            ));
        }
        self.tensorboard
            .as_ref()
            .and_then(|t| t.as_ref().ok())
            .cloned()
    }

    /// TensorBoard: the buffer's best and mean, and every sample's score.
    fn log_iteration(&mut self, summary: &IterationSummary) {
        let Some(mut tb) = self.tensorboard() else {
            return;
        };
        let step = summary.iteration as u64;
        tb.scalar("codesign/best", step, summary.best);
        tb.scalar("codesign/buffer_mean", step, summary.buffer_mean);
        for (k, score) in summary.samples.iter().enumerate() {
            tb.scalar(&format!("codesign/sample_{k:02}"), step, *score);
        }
        tb.flush();
    }

    /// TensorBoard, per iteration `i`: the finetuning's mean training return
    /// and, with a guard, π_i's and the finetuned policy's guard scores (on
    /// guard falls no search or finetuning saw) and whether it was kept.
    fn log_finetune(&mut self, i: usize, record: &FinetuneRecord) {
        let Some(mut tb) = self.tensorboard() else {
            return;
        };
        let step = i as u64;
        if let Some(r) = record.train_return {
            tb.scalar("codesign/finetune_train_return", step, r);
        }
        if let (Some(before), Some(after)) = (record.guard_before, record.guard_after) {
            tb.scalar("codesign/guard_before", step, before);
            tb.scalar("codesign/guard_after", step, after);
        }
        tb.scalar(
            "codesign/finetune_kept",
            step,
            f64::from(u8::from(record.accepted)),
        );
        tb.flush();
    }

    /// Iteration `i`'s search falls (its samples and the re-scored buffer).
    fn search_falls(&self, i: usize) -> FallSet {
        FallSet {
            seed: set_seed(self.config.seed, Stream::Search, i),
            episodes: self.config.eval_episodes,
        }
    }

    /// Iteration `i`'s guard falls (`accept = "if_better"`).
    fn guard_falls(&self, i: usize) -> FallSet {
        FallSet {
            seed: set_seed(self.config.seed, Stream::Guard, i),
            episodes: self.config.finetune.guard_episodes,
        }
    }

    /// The held-out falls of the four final evaluations.
    fn held_out_falls(&self) -> FallSet {
        FallSet {
            seed: set_seed(self.config.seed, Stream::HeldOut, 0),
            episodes: self.config.final_episodes,
        }
    }

    /// The selection falls of ψN (`select_episodes`).
    fn selection_falls(&self) -> FallSet {
        FallSet {
            seed: set_seed(self.config.seed, Stream::Select, 0),
            episodes: self.config.select_episodes,
        }
    }

    /// Every fall set the run uses (recorded in `result.json`).
    fn run_falls(&self) -> RunFalls {
        let n = self.config.iterations;
        let guarded =
            self.config.finetune.enabled && self.config.finetune.accept == Accept::IfBetter;
        RunFalls {
            search: (0..n).map(|i| self.search_falls(i)).collect(),
            guard: if guarded {
                (0..n).map(|i| self.guard_falls(i)).collect()
            } else {
                Vec::new()
            },
            held_out: self.held_out_falls(),
            selection: (self.config.select_episodes > 0).then(|| self.selection_falls()),
            training_pool_seed: self.config.env.falls.seed,
            training_pool_size: self.config.env.falls.pool_size,
        }
    }

    fn robot_at(&self, unit: &[f64]) -> Result<Arc<CompiledRobot>> {
        let point = self.parts.space.from_unit(unit)?;
        Ok(self.parts.cache.get_or_compile(&point)?)
    }

    /// The current policy's summary over `episodes` falls of `seed`.
    fn evaluate(
        &mut self,
        robot: Arc<CompiledRobot>,
        episodes: usize,
        seed: u64,
    ) -> Result<EvalSummary> {
        Ok(evaluate_batched(
            &mut self.parts.venv,
            &mut *self.controller,
            robot,
            episodes,
            seed,
            self.config.env.episode_seconds,
        )?)
    }

    /// Each fall's episode, in fall order.
    fn episodes(
        &mut self,
        controller: Option<&mut dyn Controller>,
        robot: Arc<CompiledRobot>,
        falls: FallSet,
    ) -> Result<Vec<EpisodeRecord>> {
        let policy: &mut dyn robocraft_env::Policy = match controller {
            Some(c) => c,
            None => &mut *self.controller,
        };
        Ok(episodes_batched(
            &mut self.parts.venv,
            policy,
            robot,
            falls.episodes,
            falls.seed,
        )?)
    }

    /// Each fall's return, in fall order.
    fn episode_returns(
        &mut self,
        controller: Option<&mut dyn Controller>,
        robot: Arc<CompiledRobot>,
        falls: FallSet,
    ) -> Result<Vec<f64>> {
        let records = self.episodes(controller, robot, falls)?;
        Ok(records.iter().map(|r| r.ret).collect())
    }

    fn score(&mut self, unit: &[f64], falls: FallSet) -> Result<Scored> {
        let robot = self.robot_at(unit)?;
        let hash = robot.hash.clone();
        let s = self.evaluate(robot, falls.episodes, falls.seed)?;
        Ok(Scored {
            point: unit.to_vec(),
            hash,
            score: s.mean_return,
        })
    }

    /// [`Self::score`], counted as one of the run's `total` morphology
    /// evaluations and told to `on_event`.
    fn score_counted(
        &mut self,
        unit: &[f64],
        falls: FallSet,
        total: usize,
        on_event: &mut dyn FnMut(Event),
    ) -> Result<Scored> {
        let s = self.score(unit, falls)?;
        self.state.evaluations_done += 1;
        on_event(Event::Evaluated {
            done: self.state.evaluations_done,
            total,
            score: s.score,
        });
        Ok(s)
    }

    /// Runs (or continues) the loop to the end and writes `result.json`.
    pub fn run(&mut self, on_event: &mut dyn FnMut(Event)) -> Result<RunResult> {
        let total = self.config.total_evaluations();
        while self.state.stage != Stage::Final && self.state.stage != Stage::Done {
            let i = self.state.iteration;
            match self.state.stage {
                Stage::Sample => {
                    if i == 0 && self.config.include_initial && !self.state.initial_done {
                        let centre = self.parts.space.to_unit(&self.parts.space.initial())?;
                        let s =
                            self.score_counted(&centre, self.search_falls(0), total, on_event)?;
                        self.searcher.tell(&[centre], &[s.score])?;
                        self.state.samples.push(s);
                        self.state.initial_done = true;
                        self.commit_searcher()?;
                    }
                    while self.state.round < self.config.rounds {
                        if self.state.candidates.is_empty() {
                            self.state.candidates = self.searcher.ask(self.config.samples)?;
                            self.commit_searcher()?;
                        }
                        while self.state.round_scores.len() < self.state.candidates.len() {
                            let unit = self.state.candidates[self.state.round_scores.len()].clone();
                            let s =
                                self.score_counted(&unit, self.search_falls(i), total, on_event)?;
                            self.state.round_scores.push(s);
                            self.save_state()?;
                        }
                        let scores: Vec<f64> =
                            self.state.round_scores.iter().map(|s| s.score).collect();
                        self.searcher.tell(&self.state.candidates, &scores)?;
                        let finished = std::mem::take(&mut self.state.round_scores);
                        self.state.samples.extend(finished);
                        self.state.candidates.clear();
                        self.state.round += 1;
                        self.commit_searcher()?;
                    }
                    self.state.stage = Stage::Rescore;
                    self.save_state()?;
                }
                Stage::Rescore => {
                    let members = self.state.buffer.members.clone();
                    if i > 0 {
                        while self.state.rescored.len() < members.len() {
                            let m = &members[self.state.rescored.len()];
                            let s = self.score_counted(
                                &m.point,
                                self.search_falls(i),
                                total,
                                on_event,
                            )?;
                            self.state.rescored.push(s);
                            self.save_state()?;
                        }
                    }
                    let rescored = std::mem::take(&mut self.state.rescored);
                    let samples = std::mem::take(&mut self.state.samples);
                    self.state.buffer.update(rescored, &samples);
                    let summary = IterationSummary {
                        iteration: i,
                        best: self.state.buffer.best().map_or(f64::NAN, |b| b.score),
                        buffer_mean: self.state.buffer.mean_score(),
                        samples: samples.iter().map(|s| s.score).collect(),
                        search_falls: Some(self.search_falls(i)),
                        finetune: None,
                    };
                    write_json(
                        &self.paths.iteration(i),
                        &serde_json::json!({ "iteration": i, "buffer": self.state.buffer, "samples": samples, "summary": summary }),
                    )?;
                    self.log_iteration(&summary);
                    on_event(Event::Iteration {
                        index: i,
                        best: summary.best,
                        mean: summary.buffer_mean,
                    });
                    self.state.curve.push(summary);
                    self.state.round = 0;
                    self.state.stage = Stage::Finetune;
                    self.save_state()?;
                }
                Stage::Finetune => {
                    if self.config.finetune.enabled {
                        self.finetune(i, on_event)?;
                    } else {
                        self.next_iteration()?;
                    }
                }
                Stage::Guard => self.guard(i, on_event)?,
                Stage::Final | Stage::Done => unreachable!("the loop condition excludes them"),
            }
        }
        if self.state.stage == Stage::Final {
            self.final_evaluations(on_event)?;
        }
        let result: RunResult = read_json_sealed(self.paths.result())?;
        Ok(result)
    }

    /// Finetunes π_i into π' on the buffer's morphologies and ψ0's share,
    /// saves π' as `policy/iter_{i+1}`, then accepts it or hands over to the guard.
    fn finetune(&mut self, i: usize, on_event: &mut dyn FnMut(Event)) -> Result<()> {
        on_event(Event::Stage(format!("finetuning iteration {i}")));
        let members = self.buffer_robots()?;
        let settings = self.config.finetune.clone();
        let pool = finetune_pool(members, self.parts.base.clone(), settings.base_share);
        let seed = self.finetune_seed(i);
        let logger = self.tensorboard().map(|tb| {
            Box::new(FinetuneLog::new(tb, i, settings.steps, self.config.envs))
                as Box<dyn ScalarSink>
        });
        let stats = self
            .controller
            .finetune(pool, &settings, seed, logger)
            .map_err(RunError::Controller)?;
        let dir = self.paths.policy(i + 1);
        self.controller.save(&dir).map_err(RunError::Controller)?;
        self.state.finetuned = Some(unguarded_record(&stats, settings.accept, true));
        if stats.kept_at == Some(0) {
            // `keep_best_every` gave back the policy it started from: π_i
            // stays without a guard (which would score it against itself),
            // reloaded from its checkpoint as a resumed run would.
            on_event(Event::Stage(format!(
                "finetuning iteration {i}: no checkpoint beat π_{i} on its own falls; π_{i} kept"
            )));
            if let Some(r) = self.state.finetuned.as_mut() {
                r.accepted = false;
            }
            self.reload_current_policy()?;
            return self.keep(i, false);
        }
        if settings.accept == Accept::IfBetter {
            // π' is on disk; the guard reloads both policies from there, as a resumed run does.
            self.reload_current_policy()?;
            self.state.stage = Stage::Guard;
            return self.save_state();
        }
        self.keep(i, true)
    }

    /// The priority buffer's morphologies, compiled.
    fn buffer_robots(&self) -> Result<Vec<Arc<CompiledRobot>>> {
        self.state
            .buffer
            .members
            .iter()
            .map(|m| self.robot_at(&m.point))
            .collect()
    }

    /// Where π_i's checkpoint is.
    fn current_policy_path(&self) -> Result<PathBuf> {
        match &self.state.policy {
            Some(p) => Ok(self.paths.root.join(p)),
            None => self
                .config
                .policy
                .clone()
                .ok_or_else(|| folder_err(&self.paths.config(), "names no policy")),
        }
    }

    /// Makes π_i's checkpoint the controller again, as a resumed run loads it.
    fn reload_current_policy(&mut self) -> Result<()> {
        self.controller = self
            .loader
            .load(&self.current_policy_path()?)
            .map_err(RunError::Controller)?;
        Ok(())
    }

    /// Makes the checkpoint at `dir`, inside the run folder, the current policy.
    fn set_current_policy(&mut self, dir: &Path) {
        self.state.policy = Some(dir.strip_prefix(&self.paths.root).unwrap_or(dir).to_owned());
    }

    /// The seed of iteration `i`'s finetuning (`i = N`: the final one's).
    fn finetune_seed(&self, i: usize) -> u64 {
        self.config
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add(i as u64)
    }

    /// A guard's comparison: the current policy, then the one at
    /// `candidate`, on each of `robots` over `falls`, carrying on from the
    /// returns the state already holds; the paired decision at `z`, and
    /// the candidate as loaded.
    fn guard_compare(
        &mut self,
        robots: &[Arc<CompiledRobot>],
        candidate: &Path,
        falls: FallSet,
        z: f64,
    ) -> Result<(GuardVerdict, Box<dyn Controller>)> {
        let mut pi_new = self.loader.load(candidate).map_err(RunError::Controller)?;
        while self.state.guard_before.len() < robots.len() {
            let robot = robots[self.state.guard_before.len()].clone();
            let returns = self.episode_returns(None, robot, falls)?;
            self.state.guard_before.push(returns);
            self.save_state()?;
        }
        while self.state.guard_after.len() < robots.len() {
            let robot = robots[self.state.guard_after.len()].clone();
            let returns = self.episode_returns(Some(&mut *pi_new), robot, falls)?;
            self.state.guard_after.push(returns);
            self.save_state()?;
        }
        let before: Vec<f64> = self.state.guard_before.concat();
        let after: Vec<f64> = self.state.guard_after.concat();
        let (accepted, margin) = crate::paired::guard_decision(&before, &after, z);
        let verdict = GuardVerdict {
            accepted,
            before: mean(&before),
            after: mean(&after),
            margin,
            falls,
        };
        Ok((verdict, pi_new))
    }

    /// `accept = "if_better"`: scores π_i, then π', on every buffer member
    /// and ψ0 over iteration `i`'s guard falls, and keeps π' when its mean
    /// paired gain reaches `guard_z` standard errors.
    fn guard(&mut self, i: usize, on_event: &mut dyn FnMut(Event)) -> Result<()> {
        let falls = self.guard_falls(i);
        on_event(Event::Stage(format!(
            "guard of iteration {i}: π_{i} against the finetuned policy on {} falls per morphology",
            falls.episodes
        )));
        // The buffer's morphologies and ψ0: a policy that gains on the new
        // designs by forgetting the initial one is not kept.
        let mut robots = self.buffer_robots()?;
        robots.push(self.parts.base.clone());
        let candidate = self.paths.policy(i + 1);
        let (verdict, pi_new) =
            self.guard_compare(&robots, &candidate, falls, self.config.finetune.guard_z)?;
        if let Some(r) = self.state.finetuned.as_mut() {
            verdict.record_in(r);
        }
        let GuardVerdict {
            accepted,
            before,
            after,
            margin,
            ..
        } = verdict;
        on_event(Event::Stage(format!(
            "guard of iteration {i}: π_{i} {before:.2}, finetuned {after:.2} (needs +{margin:.2}): {}",
            if accepted {
                "finetuned kept".to_string()
            } else {
                format!("π_{i} kept")
            }
        )));
        if accepted {
            self.controller = pi_new;
        }
        self.keep(i, accepted)
    }

    /// Ends iteration `i`'s policy update: π_{i+1} = π' (`accepted`) or π_i,
    /// recorded in the iteration's JSON and the curve.
    fn keep(&mut self, i: usize, accepted: bool) -> Result<()> {
        if accepted {
            let dir = self.paths.policy(i + 1);
            if self.state.stage == Stage::Finetune {
                // Continue from the checkpoint just written, exactly as a resumed run would.
                self.controller = self.loader.load(&dir).map_err(RunError::Controller)?;
            }
            self.set_current_policy(&dir);
        }
        let record = self.state.finetuned.take();
        if let Some(r) = &record {
            self.log_finetune(i, r);
        }
        if let Some(summary) = self.state.curve.get_mut(i) {
            summary.finetune = record;
            let path = self.paths.iteration(i);
            let mut file: serde_json::Value = read_json(&path)?;
            file["summary"] = serde_json::to_value(&*summary).map_err(|e| folder_err(&path, e))?;
            write_json(&path, &file)?;
        }
        self.state.guard_before.clear();
        self.state.guard_after.clear();
        self.next_iteration()
    }

    fn next_iteration(&mut self) -> Result<()> {
        self.state.iteration += 1;
        self.state.stage = if self.state.iteration >= self.config.iterations {
            Stage::Final
        } else {
            Stage::Sample
        };
        self.save_state()
    }

    /// ψN: the buffer's best by its last in-loop score, or, with
    /// `select_episodes > 0`, the choice among ψ0 and the buffer under πN
    /// over selection falls of their own (a validation set: the in-loop best
    /// is the maximum of noisy scores, so it overestimates, and it may be no
    /// better than ψ0). A member replaces ψ0 only when its paired gain over
    /// ψ0 clears `select_z` standard errors ([`crate::paired::select`]).
    /// Also returns each member's gain over ψ0 (empty without a selection).
    fn select_final_morphology(
        &mut self,
        on_event: &mut dyn FnMut(Event),
    ) -> Result<(Scored, Vec<PairedGain>)> {
        let best = self
            .state
            .buffer
            .best()
            .cloned()
            .ok_or_else(|| folder_err(&self.paths.root, "empty priority buffer"))?;
        if self.config.select_episodes == 0 {
            return Ok((best, Vec::new()));
        }
        let falls = self.selection_falls();
        let centre = self.parts.space.to_unit(&self.parts.space.initial())?;
        let mut candidates = vec![centre];
        candidates.extend(self.state.buffer.members.iter().map(|m| m.point.clone()));
        if self.state.selection_returns.len() < candidates.len() {
            on_event(Event::Stage(format!(
                "selecting ψN among ψ0 and the buffer's {} over {} falls",
                candidates.len() - 1,
                falls.episodes
            )));
        }
        while self.state.selection_returns.len() < candidates.len() {
            let robot = self.robot_at(&candidates[self.state.selection_returns.len()])?;
            let returns = self.episode_returns(None, robot, falls)?;
            self.state.selection_returns.push(returns);
            self.save_state()?;
        }
        let (k, gains) = crate::paired::select(&self.state.selection_returns, self.config.select_z);
        let hash = self.robot_at(&candidates[k])?.hash.clone();
        let chosen = Scored {
            point: candidates.swap_remove(k),
            hash,
            score: mean(&self.state.selection_returns[k]),
        };
        Ok((chosen, gains))
    }

    /// `[final_finetune]`: finetunes πN on ψN alone (and ψ0's share) into
    /// `policy/final`, then keeps it as the πN of the final evaluations
    /// when its checkpoint is not πN itself and, with `accept =
    /// "if_better"`, it beats πN on ψN over the guard falls of iteration N.
    /// A run killed during the finetuning trains it again on resume, as an
    /// iteration's finetuning does; one killed during its guard carries on.
    fn final_finetune(
        &mut self,
        psi_n: &Arc<CompiledRobot>,
        on_event: &mut dyn FnMut(Event),
    ) -> Result<()> {
        let Some(settings) = self.config.final_finetune.clone().filter(|f| f.enabled) else {
            return Ok(());
        };
        if self.state.final_finetune_done {
            return Ok(());
        }
        let n = self.config.iterations;
        let candidate = self.paths.final_policy();
        if self.state.final_finetuned.is_none() {
            on_event(Event::Stage(format!(
                "final finetuning: πN on ψN for {} env steps",
                settings.steps
            )));
            let pool = finetune_pool(
                vec![psi_n.clone()],
                self.parts.base.clone(),
                settings.base_share,
            );
            let seed = self.finetune_seed(n);
            let (in_loop_steps, envs) = (self.config.finetune.steps, self.config.envs);
            let logger = self.tensorboard().map(|tb| {
                Box::new(FinetuneLog::new(tb, n, in_loop_steps, envs)) as Box<dyn ScalarSink>
            });
            // From πN's checkpoint, not the policy in memory after the
            // selection's episodes: a resumed run trains the same one.
            self.reload_current_policy()?;
            let stats = self
                .controller
                .finetune(pool, &settings, seed, logger)
                .map_err(RunError::Controller)?;
            self.controller
                .save(&candidate)
                .map_err(RunError::Controller)?;
            // The guard scores πN as the current controller, as a resumed run would.
            self.reload_current_policy()?;
            self.state.final_finetuned = Some(unguarded_record(&stats, settings.accept, false));
            self.state.guard_before.clear();
            self.state.guard_after.clear();
            self.save_state()?;
        }
        let started_from_n = self
            .state
            .final_finetuned
            .as_ref()
            .is_some_and(|r| r.kept_checkpoint == Some(0));
        let accepted = if started_from_n {
            on_event(Event::Stage(
                "final finetuning: no checkpoint beat πN on its own falls; πN kept".into(),
            ));
            false
        } else if settings.accept == Accept::IfBetter {
            let falls = FallSet {
                seed: set_seed(self.config.seed, Stream::Guard, n),
                episodes: settings.guard_episodes,
            };
            on_event(Event::Stage(format!(
                "guard of the final finetuning: πN against it on ψN over {} falls",
                falls.episodes
            )));
            let (verdict, _) = self.guard_compare(
                std::slice::from_ref(psi_n),
                &candidate,
                falls,
                settings.guard_z,
            )?;
            if let Some(r) = self.state.final_finetuned.as_mut() {
                verdict.record_in(r);
            }
            on_event(Event::Stage(format!(
                "guard of the final finetuning: πN {:.2}, finetuned {:.2} (needs +{:.2}): {}",
                verdict.before,
                verdict.after,
                verdict.margin,
                if verdict.accepted {
                    "finetuned kept"
                } else {
                    "πN kept"
                }
            )));
            verdict.accepted
        } else {
            true
        };
        if accepted {
            // Loaded afresh, as a run resumed from here loads it.
            self.controller = self.loader.load(&candidate).map_err(RunError::Controller)?;
            self.set_current_policy(&candidate);
        }
        let record = self.state.final_finetuned.as_mut().map(|r| {
            r.accepted = accepted;
            r.clone()
        });
        if let Some(r) = &record {
            self.log_finetune(n, r);
        }
        self.state.guard_before.clear();
        self.state.guard_after.clear();
        self.state.final_finetune_done = true;
        self.save_state()
    }

    fn final_evaluations(&mut self, on_event: &mut dyn FnMut(Event)) -> Result<()> {
        on_event(Event::Stage(format!(
            "final evaluations over {} falls",
            self.config.final_episodes
        )));
        let (best, gains) = self.select_final_morphology(on_event)?;
        let psi_n = self.robot_at(&best.point)?;
        self.final_finetune(&psi_n, on_event)?;
        let psi_0 = self.parts.base.clone();
        let pi0_path = self
            .config
            .policy
            .clone()
            .ok_or_else(|| folder_err(&self.paths.config(), "names no policy"))?;
        let mut pi0 = self.loader.load(&pi0_path).map_err(RunError::Controller)?;
        let held_out = self.held_out_falls();
        let episodes = held_out.episodes;
        for (k, name) in FINALS.into_iter().enumerate() {
            if self.state.finals.iter().any(|(n, _)| n == name) {
                continue;
            }
            on_event(Event::Stage(format!(
                "final evaluation {} of {}: {} over {episodes} held-out falls",
                k + 1,
                FINALS.len(),
                final_label(name)
            )));
            let robot = if name.ends_with("psi0") {
                psi_0.clone()
            } else {
                psi_n.clone()
            };
            let controller: Option<&mut dyn Controller> = if name.starts_with("pi0") {
                Some(&mut *pi0)
            } else {
                None
            };
            let records = self.episodes(controller, robot, held_out)?;
            let s = EvalSummary::from_episodes(&records, self.config.env.episode_seconds);
            self.state.finals.push((name.to_string(), s));
            self.state
                .final_returns
                .push((name.to_string(), records.iter().map(|r| r.ret).collect()));
            self.save_state()?;
        }
        let returns_of = |name: &str| {
            self.state
                .final_returns
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, r)| r.clone())
        };
        let held_out_returns = (|| {
            Some(HeldOutReturns {
                pi0_psi0: returns_of("pi0_psi0")?,
                pi0_psin: returns_of("pi0_psin")?,
                pin_psi0: returns_of("pin_psi0")?,
                pin_psin: returns_of("pin_psin")?,
            })
        })();
        let get = |name: &str, f: fn(&EvalSummary) -> f64| {
            self.state
                .finals
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, s)| f(s))
                .expect("all four were run")
        };
        let four = |f: fn(&EvalSummary) -> f64| FourEvaluations {
            pi0_psi0: get("pi0_psi0", f),
            pi0_psin: get("pi0_psin", f),
            pin_psi0: get("pin_psi0", f),
            pin_psin: get("pin_psin", f),
        };
        let evaluations = four(|s| s.mean_return);
        let best_point = self.parts.space.from_unit(&best.point)?;
        let initial = self.parts.space.initial();
        let parameters = self
            .parts
            .space
            .parameters()
            .iter()
            .zip(initial.iter().zip(&best_point))
            .map(|(p, (a, b))| ParameterValue {
                name: p.name.clone(),
                initial: *a,
                optimised: *b,
                low: Some(p.low),
                high: Some(p.high),
            })
            .collect();
        let xml = self
            .parts
            .cache
            .store()
            .map(|s| s.read(&best.hash))
            .transpose()?;
        if let Some(xml) = xml {
            robocraft_fsutil::write_atomic(self.paths.best_mjcf(), xml.as_bytes())?;
        }
        let result = RunResult {
            robot: self.config.robot.clone(),
            searcher: self.config.searcher.as_str().into(),
            finetune: self.config.finetune.enabled,
            accept: self.config.finetune.accept.as_str().into(),
            preset: self.config.preset.as_str().into(),
            seed: self.config.seed,
            episode_seconds: self.config.env.episode_seconds,
            iterations: self.config.iterations,
            final_episodes: episodes,
            evaluations,
            success: four(|s| s.success_rate),
            decomposition: evaluations.decompose(),
            best_hash: best.hash.clone(),
            parameters,
            curve: self.state.curve.clone(),
            in_loop_best: self.state.buffer.best().map_or(f64::NAN, |b| b.score),
            selection: self
                .state
                .selection_returns
                .iter()
                .map(|r| mean(r))
                .collect(),
            selection_margins: gains.iter().map(|g| g.margin).collect(),
            select_z: self.config.select_z,
            eval_episodes: self.config.eval_episodes,
            falls: Some(self.run_falls()),
            search_progress: self.searcher.progress(),
            held_out_returns,
            final_finetune: self.state.final_finetuned.clone(),
            wall_seconds: self.state.elapsed_seconds + self.started.elapsed().as_secs_f64(),
        };
        // Sealed: reports and grids read it as this program wrote it.
        write_json_sealed(self.paths.result(), &result)?;
        // The held-out J of the four cases, at the step after the last iteration.
        if let Some(mut tb) = self.tensorboard() {
            let step = self.config.iterations as u64;
            let e = &result.evaluations;
            for (name, v) in [
                ("pi0_psi0", e.pi0_psi0),
                ("pi0_psin", e.pi0_psin),
                ("pin_psi0", e.pin_psi0),
                ("pin_psin", e.pin_psin),
            ] {
                tb.scalar(&format!("heldout/J_{name}"), step, v);
            }
            tb.flush();
        }
        self.state.stage = Stage::Done;
        self.save_state()
    }
}
