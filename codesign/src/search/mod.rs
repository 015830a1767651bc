//! Morphology searchers behind one ask/tell trait.
//!
//! A [`Searcher`] proposes candidate morphologies as points of the unit box
//! `[0, 1]^d` (the design space maps them to physical parameters) and learns
//! from their scores. Scores are **maximised** and are expected to be noisy
//! (each is the mean return of a few episodes).
//!
//! The paper's "algorithm toolbox" (Section IV-B and the optimiser settings of
//! the experimental setup) has four searchers, each readable top to bottom in
//! its own file:
//!
//! | kind    | file               | method                                               |
//! |---------|--------------------|------------------------------------------------------|
//! | `evo`   | `evolutionary.rs`   | genetic algorithm: tournament, BLX-α, Gaussian mutation, elitism |
//! | `cmaes` | `cmaes.rs`          | CMA-ES with full covariance and cumulative step-size control |
//! | `bo`    | `bayesopt.rs`       | Gaussian process (RBF) + Expected Improvement, constant-liar batches |
//! | `rl`    | `rl.rs`             | deterministic policy gradient: an MLP proposer ascends a learned score model |
//!
//! Common contract (tested for every searcher in `tests/searchers.rs`):
//!
//! * every candidate returned by [`Searcher::ask`] lies in `[0, 1]^d`;
//! * [`Searcher::tell`] validates its input before changing any state: a
//!   length mismatch, a candidate of the wrong dimension or outside the box,
//!   or a NaN/infinite score is a [`SearchError`] naming the index and value;
//! * all randomness comes from a seeded [`ChaCha8Rng`] stored in the state;
//! * [`Searcher::state`] returns a serde-serialisable [`SearcherState`] from
//!   which [`SearcherState::restore`] builds a searcher that asks exactly (bit
//!   for bit) what the uninterrupted one would have asked. This holds at any
//!   point, including between an `ask` and its `tell`.
//!
//! A new searcher is one file: its type implements [`Searcher`] and its
//! `SPEC` ([`SearcherSpec`]: name, label, how to build, restore and fit it
//! to a co-design budget) is listed in [`REGISTRY`] (`registry.rs`; the types are in `spec.rs`). Its name
//! then parses as a [`SearcherKind`], its config section
//! (`[searchers.<name>]`) is read by [`SearcherConfig`], its snapshots by
//! [`SearcherState`], and the CLI, grid files and reports offer it.

mod bayesopt;
mod cmaes;
mod evolutionary;
mod registry;
mod rl;
mod spec;
pub mod test_functions;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use bayesopt::{BayesOpt, BayesOptConfig, BayesOptState};
pub use cmaes::{CmaEs, CmaEsConfig};
pub use evolutionary::{EvolutionaryConfig, EvolutionarySearcher};
pub use registry::{REGISTRY, make_searcher, searcher_names};
pub use rl::{RlConfig, RlSearcher, RlState};
pub use spec::{
    CodesignBudget, SearcherConfig, SearcherKind, SearcherSpec, SearcherState, config_of,
    edit_config, state_of, to_value,
};

/// Everything that can go wrong when asking or telling a searcher.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// `tell` got a different number of candidates and scores.
    #[error("tell got {candidates} candidates but {scores} scores: they must pair up one to one")]
    LengthMismatch {
        /// Number of candidates given.
        candidates: usize,
        /// Number of scores given.
        scores: usize,
    },
    /// A score is NaN or infinite.
    #[error("score {index} is {value}: scores must be finite numbers")]
    NonFiniteScore {
        /// Index of the offending score.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A told candidate has the wrong number of coordinates.
    #[error("candidate {index} has {got} coordinates, the search space has {expected}")]
    DimensionMismatch {
        /// Index of the offending candidate.
        index: usize,
        /// Dimension of the search space.
        expected: usize,
        /// Length of the candidate.
        got: usize,
    },
    /// A told candidate has a coordinate outside `[0, 1]` (or NaN).
    #[error(
        "candidate {index} has coordinate {coordinate} = {value}: candidates must lie in the unit box [0, 1]"
    )]
    OutOfBox {
        /// Index of the offending candidate.
        index: usize,
        /// Index of the offending coordinate.
        coordinate: usize,
        /// The value given.
        value: f64,
    },
    /// A searcher name that is not in the registry.
    #[error("unknown searcher '{name}' (allowed: {allowed})")]
    UnknownKind {
        /// The name asked for.
        name: String,
        /// The registered names, separated by commas.
        allowed: String,
    },
    /// A configuration value out of its valid range.
    #[error("invalid searcher configuration: {0}")]
    Config(String),
    /// A serialised state that cannot be restored.
    #[error("invalid searcher state: {0}")]
    State(String),
}

/// Result type of the searchers.
pub type Result<T, E = SearchError> = std::result::Result<T, E>;

/// A morphology searcher over the unit box `[0, 1]^d` that maximises a noisy score.
///
/// The protocol is ask/tell: [`ask`](Searcher::ask) for `n` candidates,
/// evaluate them, [`tell`](Searcher::tell) their scores. `ask` may be called
/// several times before `tell`, and `tell` may report any points of the box
/// (not only asked ones), in any grouping; each searcher documents how it
/// handles that.
pub trait Searcher: Send {
    /// Proposes `n` candidates, each a point of `[0, 1]^d`.
    fn ask(&mut self, n: usize) -> Result<Vec<Vec<f64>>>;

    /// Reports the scores (to be maximised) of `candidates`.
    ///
    /// Errors, without changing the searcher, when the lengths differ, a
    /// candidate has the wrong dimension or leaves the box, or a score is not
    /// finite.
    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()>;

    /// The best candidate told so far and its score (`None` before any tell).
    ///
    /// Scores are noisy, so this is the best *reported* score, not a
    /// de-noised estimate.
    fn best(&self) -> Option<(Vec<f64>, f64)>;

    /// Dimension `d` of the search space.
    fn dim(&self) -> usize;

    /// Short name of the searcher kind (`"evo"`, `"cmaes"`, `"bo"`, `"rl"`).
    fn name(&self) -> &'static str;

    /// A snapshot of the whole state, from which [`SearcherState::restore`]
    /// continues exactly.
    fn state(&self) -> Result<SearcherState>;

    /// How far the searcher's model has moved (generations, model updates),
    /// counted from its state; `None` for a searcher that does not say.
    fn progress(&self) -> Option<SearchProgress> {
        None
    }
}

/// How many times a searcher has updated its model: what tells a search
/// from random sampling in a small budget.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SearchProgress {
    /// Updates made so far.
    pub count: usize,
    /// What one update is (`"generations"`, `"model updates"`, ...).
    pub unit: String,
}

impl SearchProgress {
    pub(crate) fn new(count: usize, unit: &str) -> Self {
        Self {
            count,
            unit: unit.into(),
        }
    }
}

/// Checks a `tell` call: lengths pair up, candidates have `dim` coordinates in
/// `[0, 1]`, scores are finite. Every searcher calls this before changing state.
pub fn validate_tell(dim: usize, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()> {
    if candidates.len() != scores.len() {
        return Err(SearchError::LengthMismatch {
            candidates: candidates.len(),
            scores: scores.len(),
        });
    }
    for (index, (x, &score)) in candidates.iter().zip(scores).enumerate() {
        if !score.is_finite() {
            return Err(SearchError::NonFiniteScore {
                index,
                value: score,
            });
        }
        if x.len() != dim {
            return Err(SearchError::DimensionMismatch {
                index,
                expected: dim,
                got: x.len(),
            });
        }
        if let Some((coordinate, &value)) = x
            .iter()
            .enumerate()
            .find(|&(_, v)| !(0.0..=1.0).contains(v))
        {
            return Err(SearchError::OutOfBox {
                index,
                coordinate,
                value,
            });
        }
    }
    Ok(())
}

/// Errors unless `dim ≥ 1`.
pub(crate) fn check_dim(dim: usize) -> Result<()> {
    if dim == 0 {
        return Err(SearchError::Config(
            "the search space dimension must be at least 1".into(),
        ));
    }
    Ok(())
}

/// Errors unless `value` lies in `range` (used by the config checks).
pub(crate) fn check_range(
    name: &str,
    value: f64,
    range: std::ops::RangeInclusive<f64>,
) -> Result<()> {
    if !range.contains(&value) {
        return Err(SearchError::Config(format!(
            "{name} = {value} is outside [{}, {}]",
            range.start(),
            range.end()
        )));
    }
    Ok(())
}

/// The best candidate told so far (ties keep the earlier one).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BestSoFar {
    /// The candidate and its score, `None` before the first tell.
    pub best: Option<(Vec<f64>, f64)>,
}

impl BestSoFar {
    /// Takes every told pair into account.
    pub fn update(&mut self, candidates: &[Vec<f64>], scores: &[f64]) {
        for (x, &s) in candidates.iter().zip(scores) {
            if self.best.as_ref().is_none_or(|(_, b)| s > *b) {
                self.best = Some((x.clone(), s));
            }
        }
    }

    /// The best pair, cloned.
    pub fn get(&self) -> Option<(Vec<f64>, f64)> {
        self.best.clone()
    }
}

/// A point drawn uniformly from `[0, 1]^dim`.
pub fn uniform_point(rng: &mut ChaCha8Rng, dim: usize) -> Vec<f64> {
    (0..dim).map(|_| rng.random::<f64>()).collect()
}

/// Clamps every coordinate into `[0, 1]` (NaN becomes 0.5, the centre).
pub fn clip_to_box(x: &mut [f64]) {
    for v in x.iter_mut() {
        *v = if v.is_nan() { 0.5 } else { v.clamp(0.0, 1.0) };
    }
}
