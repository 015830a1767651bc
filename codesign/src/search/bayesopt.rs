//! Bayesian optimisation: a Gaussian process with an RBF kernel and Expected Improvement.
//!
//! The paper's settings: RBF kernel with length scale 1.0, noise level 1e-5,
//! Expected Improvement, and an initial design of 10 uniform random points.
//!
//! # Model
//!
//! Scores are standardised, `ỹ = (y − mean)/std`, over the observations told
//! so far, and modelled by a zero-mean GP with kernel
//! `k(x, x') = s² exp(−‖x − x'‖² / (2ℓ²))` (signal variance `s² = 1`,
//! length scale `ℓ = 1.0` in box units) and observation noise `σ_n² = 1e-5`.
//! With `L Lᵀ = K + σ_n² I` (Cholesky), `β = L⁻¹ ỹ` and `v(x) = L⁻¹ k(X, x)`:
//!
//! ```text
//! μ(x)  = v(x)ᵀ β
//! s²(x) = k(x, x) − v(x)ᵀ v(x)
//! EI(x) = (μ − τ − ξ) Φ(z) + s φ(z),   z = (μ − τ − ξ)/s,   τ = max ỹ
//! ```
//!
//! (Jones, Schonlau & Welch 1998). The margin ξ defaults to 0, plain EI:
//! on standardised scores scikit-optimize's ξ = 0.01 is a sizeable fraction
//! of the spread and measurably slows the final approach to the optimum.
//!
//! # Incremental Cholesky factor
//!
//! The kernel matrix depends only on the points, not on the scores, so the
//! factor `L` is never refactorised when a point is added: a new point `x`
//! appends one row, `l = L⁻¹ k(X, x)` (a forward substitution, O(n²)) and
//! the pivot `√(k(x, x) + σ_n² − lᵀl)` (floored at `σ_n²/2` against
//! round-off). Re-standardising the scores only changes `β`, one more
//! forward substitution. A round at 3000 observations therefore costs O(n²)
//! per point instead of the O(n³) of a refactorisation. `L` lives in a
//! buffer with spare capacity so appending does not copy it. It is not
//! serialised: a restored searcher rebuilds it by appending its rows in the
//! same order with the same arithmetic, which gives the identical factor.
//!
//! Optionally (`fit_hyperparameters`, off by default as in the paper), the
//! length scale is re-chosen after each tell, while at most
//! `fit_max_observations` are held, by maximising the log marginal likelihood
//! of the observed scores over 25 log-spaced values from 0.01 to 3; the
//! factor is then rebuilt. (The paper's fixed ℓ = 1 is long for a unit box:
//! on Branin it does not get within 0.05 of the optimum in 40 evaluations,
//! a fitted ℓ does.)
//!
//! # Maximising the acquisition
//!
//! Each ask scores a pool of `n_candidates` points with EI: a share
//! `local_fraction` are Gaussian perturbations (σ = `local_scale`) of the
//! five best observed points, the rest uniform in the box. For each
//! candidate to propose, the `refine_starts` best pool points are refined by
//! `refine_rounds` rounds of batched local random search (`refine_samples`
//! Gaussian perturbations per start, radius `refine_scale`, halved every
//! round, keeping any improvement), and the best point found is proposed.
//! The work of an ask grows as `n²` with `n` held points; past
//! `max_acquisition_work` the pool and the number of refinement rounds
//! shrink in proportion, which keeps a round of 10 at 3000 observations
//! within a second (at 3000: a pool of 155 and one round).
//! All evaluations are batched: the triangular solves for many points run
//! as one blocked solve whose work is matrix-matrix products.
//!
//! # Batches: constant liar
//!
//! `ask(n)` with `n > 1` proposes sequentially with the constant-liar
//! heuristic (Ginsbourger, Le Riche & Carraro 2010): after each proposal the
//! point joins the model as a *pending* observation whose score is the lie
//! `liar` (by default the worst observed score, which pushes later proposals
//! of the batch away from it), then the next point is chosen. The pool's
//! posterior is updated for each lie in O(n · pool) without re-solving.
//! When `tell` reports a pending point (bit-identical coordinates), the lie
//! is replaced by the told score; the factor is unchanged, since it depends
//! only on the points. Points told without having been asked are appended.
//! Pending points never told stay in the model with the lie refreshed at
//! every ask, as is right for evaluations still in flight.
//!
//! The first `n_initial` candidates handed out are uniform random (the
//! initial design), and so is every candidate asked before any score has
//! been told.

use nalgebra::{DMatrix, DMatrixView, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::spec::{CodesignBudget, SearcherKind, SearcherSpec, config_of, state_of, to_value};
use super::{
    BestSoFar, Result, SearchError, SearchProgress, Searcher, SearcherState, check_dim,
    check_range, clip_to_box, uniform_point, validate_tell,
};

/// The score given to pending points in constant-liar batches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Liar {
    /// The worst observed score (pessimistic lie: more spread in a batch).
    Min,
    /// The mean observed score.
    Mean,
    /// The best observed score (optimistic lie: more exploitation).
    Max,
}

/// Bayesian optimisation in the registry.
pub(crate) const SPEC: SearcherSpec = SearcherSpec {
    name: "bo",
    label: "Bayesian optimization",
    about: "Gaussian process (RBF kernel) and Expected Improvement, constant-liar batches",
    default_config: || to_value(&BayesOptConfig::default()),
    check_config: |c| config_of::<BayesOptConfig>("bo", c).and_then(|c| c.validate()),
    build: |dim, seed, c| Ok(Box::new(BayesOpt::new(dim, seed, config_of("bo", c)?)?)),
    restore: |state| Ok(Box::new(BayesOpt::from_state(state_of("bo", state)?)?)),
    // Its model needs no population: the budget changes nothing.
    fit_codesign: |_, _: CodesignBudget| Ok(()),
};

/// Hyperparameters of [`BayesOpt`]; the defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BayesOptConfig {
    /// RBF length scale ℓ in box units (1.0; the initial value if fitted).
    pub length_scale: f64,
    /// Signal variance s² of the kernel, on standardised scores (1.0).
    pub signal_variance: f64,
    /// Observation noise variance σ_n², on standardised scores (1e-5).
    pub noise: f64,
    /// Number of uniform random candidates before the model is used (10).
    pub n_initial: usize,
    /// Exploration margin ξ of Expected Improvement, on standardised scores (0).
    pub xi: f64,
    /// Lie used for pending points in batches (worst observed score).
    pub liar: Liar,
    /// Re-choose the length scale by maximum marginal likelihood (false).
    pub fit_hyperparameters: bool,
    /// Stop re-fitting once this many observations are held (300).
    pub fit_max_observations: usize,
    /// Pool of points scored per ask: the random starts (512).
    pub n_candidates: usize,
    /// Share of the pool drawn around the best observed points (0.5).
    pub local_fraction: f64,
    /// Standard deviation of those draws, in box units (0.1).
    pub local_scale: f64,
    /// Pool points refined per proposal (4).
    pub refine_starts: usize,
    /// Perturbations per start and round (8).
    pub refine_samples: usize,
    /// Refinement rounds (3).
    pub refine_rounds: usize,
    /// Initial refinement radius, halved every round (0.05).
    pub refine_scale: f64,
    /// Cap on the work of the triangular solves of one ask, modelled as
    /// `n² · (pool + batch · refine_rounds · max(refine_starts · refine_samples, 32))`
    /// multiply-adds for `n` held points (4e9, about 0.2 s of arithmetic).
    /// Beyond it the pool and the number of refinement rounds shrink in
    /// proportion (to no fewer than 64 and 1): the rule that keeps a round of
    /// 10 at 3000 observations within a second.
    pub max_acquisition_work: f64,
}

impl Default for BayesOptConfig {
    fn default() -> Self {
        BayesOptConfig {
            length_scale: 1.0,
            signal_variance: 1.0,
            noise: 1e-5,
            n_initial: 10,
            xi: 0.0,
            liar: Liar::Min,
            fit_hyperparameters: false,
            fit_max_observations: 300,
            n_candidates: 512,
            local_fraction: 0.5,
            local_scale: 0.1,
            refine_starts: 4,
            refine_samples: 8,
            refine_rounds: 3,
            refine_scale: 0.05,
            max_acquisition_work: 4e9,
        }
    }
}

impl BayesOptConfig {
    fn validate(&self) -> Result<()> {
        check_range("bo length_scale", self.length_scale, 1e-6..=1e6)?;
        check_range("bo signal_variance", self.signal_variance, 1e-9..=1e9)?;
        check_range("bo noise", self.noise, 0.0..=1e6)?;
        check_range("bo xi", self.xi, 0.0..=1e3)?;
        check_range("bo local_fraction", self.local_fraction, 0.0..=1.0)?;
        check_range("bo local_scale", self.local_scale, 0.0..=10.0)?;
        check_range("bo refine_scale", self.refine_scale, 0.0..=10.0)?;
        check_range(
            "bo max_acquisition_work",
            self.max_acquisition_work,
            1.0..=1e300,
        )?;
        if self.n_candidates == 0 {
            return Err(SearchError::Config(
                "bo n_candidates must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// Lower-triangular Cholesky factor that grows one row at a time.
///
/// Stored column-major in a square buffer with spare capacity; the factor is
/// its leading `n × n` block.
#[derive(Debug, Clone, Default)]
struct GrowingCholesky {
    buf: DMatrix<f64>,
    n: usize,
}

impl GrowingCholesky {
    /// Number of rows.
    fn len(&self) -> usize {
        self.n
    }

    /// The factor L as an `n × n` view.
    fn factor(&self) -> DMatrixView<'_, f64> {
        self.buf.view((0, 0), (self.n, self.n))
    }

    /// Forward substitution `L⁻¹ b`, column by column over contiguous memory.
    fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        let (n, cap) = (self.n, self.buf.nrows());
        let data = self.buf.as_slice();
        let mut x = b.clone();
        let x = x.as_mut_slice();
        for j in 0..n {
            let col = &data[j * cap..j * cap + n];
            let xj = x[j] / col[j];
            x[j] = xj;
            for (xi, &l) in x[j + 1..].iter_mut().zip(&col[j + 1..]) {
                *xi -= xj * l;
            }
        }
        DVector::from_column_slice(x)
    }

    /// Blocked forward substitution `L⁻¹ B` for many right-hand sides; the
    /// off-diagonal blocks are matrix products.
    fn solve_many(&self, mut b: DMatrix<f64>) -> DMatrix<f64> {
        const BLOCK: usize = 256;
        let n = self.n;
        let l = self.factor();
        let mut i0 = 0;
        while i0 < n {
            let i1 = (i0 + BLOCK).min(n);
            if i0 > 0 {
                let (done, mut rows) = b.rows_range_pair_mut(0..i0, i0..i1);
                rows.gemm(-1.0, &l.view((i0, 0), (i1 - i0, i0)), &done, 1.0);
            }
            let diag = l.view((i0, i0), (i1 - i0, i1 - i0)).into_owned();
            let mut rows = b.rows_mut(i0, i1 - i0);
            diag.solve_lower_triangular_mut(&mut rows);
            i0 = i1;
        }
        b
    }

    /// Appends the row of a new point with kernel column `k` (against the
    /// existing points) and diagonal `k(x, x) + σ_n²`; returns the new row's
    /// off-diagonal part `l = L⁻¹ k` and its pivot.
    fn append(&mut self, k: &DVector<f64>, diag: f64, min_pivot_sq: f64) -> (DVector<f64>, f64) {
        let n = self.n;
        let l = self.solve(k);
        let pivot = (diag - l.dot(&l)).max(min_pivot_sq).sqrt();
        if n + 1 > self.buf.nrows() {
            let cap = (2 * self.buf.nrows()).max(64);
            let mut buf = DMatrix::zeros(cap, cap);
            buf.view_mut((0, 0), (n, n)).copy_from(&self.factor());
            self.buf = buf;
        }
        for (j, &v) in l.iter().enumerate() {
            self.buf[(n, j)] = v;
        }
        self.buf[(n, n)] = pivot;
        self.n = n + 1;
        (l, pivot)
    }
}

/// The serialisable state of a [`BayesOpt`]: everything but the Cholesky
/// factor, which [`BayesOpt::from_state`] rebuilds exactly.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BayesOptState {
    config: BayesOptConfig,
    dim: usize,
    rng: ChaCha8Rng,
    /// Length scale in use (fitted or configured).
    length_scale: f64,
    /// Points held by the model, in the order of the factor's rows.
    x: Vec<Vec<f64>>,
    /// Their scores (the current lie for pending points).
    y: Vec<f64>,
    /// Whether each point is pending (asked in a batch, not yet told).
    pending: Vec<bool>,
    /// Candidates handed out so far.
    n_asked: usize,
    best: BestSoFar,
}

/// GP + EI Bayesian optimisation (see the module docs).
#[derive(Debug, Clone)]
pub struct BayesOpt {
    state: BayesOptState,
    /// The points of `state.x` as the leading rows of a column-major buffer
    /// with spare rows, for matrix products.
    points: PointBuffer,
    factor: GrowingCholesky,
}

/// Points as the rows of a column-major `capacity × d` matrix that grows by doubling.
#[derive(Debug, Clone)]
struct PointBuffer {
    buf: DMatrix<f64>,
    n: usize,
}

impl PointBuffer {
    fn new(dim: usize) -> Self {
        PointBuffer {
            buf: DMatrix::zeros(0, dim),
            n: 0,
        }
    }

    fn push(&mut self, x: &[f64]) {
        if self.n == self.buf.nrows() {
            let cap = (2 * self.n).max(64);
            let mut buf = DMatrix::zeros(cap, self.buf.ncols());
            buf.rows_mut(0, self.n).copy_from(&self.buf.rows(0, self.n));
            self.buf = buf;
        }
        for (j, &v) in x.iter().enumerate() {
            self.buf[(self.n, j)] = v;
        }
        self.n += 1;
    }

    /// The points as an `n × d` view.
    fn view(&self) -> DMatrixView<'_, f64> {
        self.buf.rows(0, self.n)
    }
}

/// The RBF kernel `s² exp(−r²/(2ℓ²))`.
#[derive(Debug, Clone, Copy)]
struct Rbf {
    signal_variance: f64,
    length_scale: f64,
}

impl Rbf {
    fn of_sq_dist(&self, r2: f64) -> f64 {
        self.signal_variance * (-r2 / (2.0 * self.length_scale * self.length_scale)).exp()
    }

    /// `k(X_{0..rows}, x)`, the kernel of `x` against the first `rows`
    /// points. This one function serves live appends and rebuilds alike, so
    /// that both give bit-identical factors.
    fn column(&self, points: &PointBuffer, rows: usize, x: &[f64]) -> DVector<f64> {
        let mut r2 = DVector::zeros(rows);
        for (j, &xj) in x.iter().enumerate() {
            let col = points.buf.column(j);
            for (i, acc) in r2.iter_mut().enumerate() {
                let diff = col[i] - xj;
                *acc += diff * diff;
            }
        }
        r2.map(|v| self.of_sq_dist(v))
    }

    /// `k(X, P)` (n × m) for the points in the columns of `p`, with squared
    /// distances from one matrix product.
    fn cross(&self, points: &PointBuffer, p: &DMatrix<f64>) -> DMatrix<f64> {
        let x = points.view();
        let x_sq: Vec<f64> = x.row_iter().map(|r| r.norm_squared()).collect();
        let p_sq: Vec<f64> = p.column_iter().map(|c| c.norm_squared()).collect();
        let mut k = x * p;
        for (j, mut col) in k.column_iter_mut().enumerate() {
            for (i, v) in col.iter_mut().enumerate() {
                *v = self.of_sq_dist((x_sq[i] + p_sq[j] - 2.0 * *v).max(0.0));
            }
        }
        k
    }

    /// The Cholesky factor of `k(X, X) + σ_n² I`, built by appending the
    /// points' rows in order.
    fn factor(&self, points: &PointBuffer, noise: f64, min_pivot_sq: f64) -> GrowingCholesky {
        let mut factor = GrowingCholesky::default();
        let mut x = vec![0.0; points.buf.ncols()];
        for t in 0..points.n {
            for (j, v) in x.iter_mut().enumerate() {
                *v = points.buf[(t, j)];
            }
            let k = self.column(points, t, &x);
            factor.append(&k, self.signal_variance + noise, min_pivot_sq);
        }
        factor
    }
}

/// Posterior quantities for a batch of points.
struct Prediction {
    /// `V = L⁻¹ k(X, P)`.
    v: DMatrix<f64>,
    mean: DVector<f64>,
    var: DVector<f64>,
}

impl BayesOpt {
    /// A searcher over `[0, 1]^dim` with the given seed and hyperparameters.
    pub fn new(dim: usize, seed: u64, config: BayesOptConfig) -> Result<Self> {
        check_dim(dim)?;
        config.validate()?;
        Ok(BayesOpt {
            state: BayesOptState {
                length_scale: config.length_scale,
                config,
                dim,
                rng: ChaCha8Rng::seed_from_u64(seed),
                x: Vec::new(),
                y: Vec::new(),
                pending: Vec::new(),
                n_asked: 0,
                best: BestSoFar::default(),
            },
            points: PointBuffer::new(dim),
            factor: GrowingCholesky::default(),
        })
    }

    /// Restores a searcher from its state, rebuilding the Cholesky factor by
    /// appending the rows in order (O(n³) once).
    pub fn from_state(state: BayesOptState) -> Result<Self> {
        check_dim(state.dim)?;
        state.config.validate()?;
        let n = state.x.len();
        if state.y.len() != n
            || state.pending.len() != n
            || state.x.iter().any(|x| x.len() != state.dim)
        {
            return Err(SearchError::State(format!(
                "BO state has {} points, {} scores and {} pending flags of dimension {}",
                n,
                state.y.len(),
                state.pending.len(),
                state.dim
            )));
        }
        if !(state.length_scale.is_finite() && state.length_scale > 0.0)
            || state.y.iter().any(|v| !v.is_finite())
        {
            return Err(SearchError::State(
                "BO state holds a non-finite length scale or score".into(),
            ));
        }
        let mut points = PointBuffer::new(state.dim);
        for x in &state.x {
            points.push(x);
        }
        let mut bo = BayesOpt {
            state,
            points,
            factor: GrowingCholesky::default(),
        };
        bo.rebuild_factor();
        Ok(bo)
    }

    /// The length scale in use (fitted or configured).
    pub fn length_scale(&self) -> f64 {
        self.state.length_scale
    }

    /// Number of points in the model (told plus pending).
    pub fn len(&self) -> usize {
        self.state.x.len()
    }

    /// Whether the model holds no points yet.
    pub fn is_empty(&self) -> bool {
        self.state.x.is_empty()
    }

    fn n_observed(&self) -> usize {
        self.state.pending.iter().filter(|p| !**p).count()
    }

    fn min_pivot_sq(&self) -> f64 {
        (0.5 * self.state.config.noise).max(1e-12 * self.state.config.signal_variance)
    }

    /// The kernel with the current hyperparameters.
    fn kernel(&self) -> Rbf {
        self.kernel_with(self.state.length_scale)
    }

    fn kernel_with(&self, length_scale: f64) -> Rbf {
        Rbf {
            signal_variance: self.state.config.signal_variance,
            length_scale,
        }
    }

    /// Appends a point to the model and the factor; returns the new row and pivot.
    fn append_point(&mut self, x: &[f64], y: f64, pending: bool) -> (DVector<f64>, f64) {
        let k = self.kernel().column(&self.points, self.len(), x);
        let diag = self.state.config.signal_variance + self.state.config.noise;
        let row = self.factor.append(&k, diag, self.min_pivot_sq());
        self.state.x.push(x.to_vec());
        self.points.push(x);
        self.state.y.push(y);
        self.state.pending.push(pending);
        row
    }

    /// Rebuilds the factor from the held points with the current length
    /// scale, appending row by row exactly as live appends do.
    fn rebuild_factor(&mut self) {
        self.factor =
            self.kernel()
                .factor(&self.points, self.state.config.noise, self.min_pivot_sq());
    }

    /// Mean and standard deviation of the observed (non-pending) scores.
    fn standardisation(&self) -> (f64, f64) {
        let obs: Vec<f64> = self
            .state
            .y
            .iter()
            .zip(&self.state.pending)
            .filter(|(_, p)| !**p)
            .map(|(y, _)| *y)
            .collect();
        if obs.is_empty() {
            return (0.0, 1.0);
        }
        let mean = obs.iter().sum::<f64>() / obs.len() as f64;
        let var = obs.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / obs.len() as f64;
        let std = var.sqrt();
        (mean, if std > 1e-12 { std } else { 1.0 })
    }

    /// The lie for pending points, from the observed scores.
    fn lie(&self) -> f64 {
        let obs = self
            .state
            .y
            .iter()
            .zip(&self.state.pending)
            .filter(|(_, p)| !**p)
            .map(|(y, _)| *y);
        match self.state.config.liar {
            Liar::Min => obs.fold(f64::INFINITY, f64::min),
            Liar::Max => obs.fold(f64::NEG_INFINITY, f64::max),
            Liar::Mean => {
                let (mean, _) = self.standardisation();
                mean
            }
        }
    }

    /// Posterior mean and variance at the columns of `p`, given `β = L⁻¹ ỹ`.
    fn predict(&self, p: &DMatrix<f64>, beta: &DVector<f64>) -> Prediction {
        let s2 = self.state.config.signal_variance;
        let v = self.factor.solve_many(self.kernel().cross(&self.points, p));
        let mean = v.tr_mul(beta);
        let var = DVector::from_iterator(
            v.ncols(),
            v.column_iter().map(|c| (s2 - c.norm_squared()).max(0.0)),
        );
        Prediction { v, mean, var }
    }

    /// Re-chooses the length scale by maximising the log marginal likelihood
    /// of the observed scores over a log-spaced grid.
    fn fit_length_scale(&mut self) {
        let rows: Vec<usize> = (0..self.len())
            .filter(|&i| !self.state.pending[i])
            .collect();
        if rows.len() < 3 {
            return;
        }
        let (mean, std) = self.standardisation();
        let y = DVector::from_iterator(
            rows.len(),
            rows.iter().map(|&i| (self.state.y[i] - mean) / std),
        );
        let mut observed = PointBuffer::new(self.state.dim);
        for &i in &rows {
            observed.push(&self.state.x[i]);
        }
        const GRID: usize = 25;
        let (lo, hi) = (0.01f64.ln(), 3.0f64.ln());
        let mut best = (f64::NEG_INFINITY, self.state.length_scale);
        for g in 0..GRID {
            let ls = (lo + (hi - lo) * g as f64 / (GRID - 1) as f64).exp();
            let f = self.kernel_with(ls).factor(
                &observed,
                self.state.config.noise,
                self.min_pivot_sq(),
            );
            let alpha = f.solve(&y);
            let log_det: f64 = (0..f.len()).map(|i| f.buf[(i, i)].ln()).sum();
            let lml = -0.5 * alpha.norm_squared() - log_det;
            if lml > best.0 {
                best = (lml, ls);
            }
        }
        if best.1 != self.state.length_scale {
            self.state.length_scale = best.1;
            self.rebuild_factor();
        }
    }

    /// Pool size and refinement rounds for an ask of `batch` points, shrunk
    /// in proportion when their work exceeds `max_acquisition_work`.
    ///
    /// The work model counts `n²` multiply-adds per right-hand side of a
    /// triangular solve, and at least 32 right-hand sides per solve: below
    /// that a solve is bound by reading the factor, not by arithmetic.
    fn acquisition_sizes(&self, batch: usize) -> (usize, usize) {
        let cfg = &self.state.config;
        let n2 = (self.len() as f64).powi(2);
        let per_round = (cfg.refine_starts * cfg.refine_samples).max(32) as f64;
        let refine = (batch * cfg.refine_rounds) as f64 * per_round;
        let work = n2 * (cfg.n_candidates.max(32) as f64 + refine);
        if work <= cfg.max_acquisition_work {
            return (cfg.n_candidates, cfg.refine_rounds);
        }
        let shrink = cfg.max_acquisition_work / work;
        let pool =
            ((cfg.n_candidates as f64 * shrink).round() as usize).max(cfg.n_candidates.min(64));
        let rounds =
            ((cfg.refine_rounds as f64 * shrink).round() as usize).max(cfg.refine_rounds.min(1));
        (pool, rounds)
    }

    /// The initial pool of `m` acquisition starts, as columns.
    fn candidate_pool(&mut self, m: usize) -> DMatrix<f64> {
        let cfg = &self.state.config;
        let d = self.state.dim;
        let n_local = (cfg.local_fraction * m as f64).round() as usize;
        let scale = cfg.local_scale;
        // The five best observed points are the centres of the local draws.
        let mut observed: Vec<usize> = (0..self.len())
            .filter(|&i| !self.state.pending[i])
            .collect();
        observed.sort_by(|&a, &b| self.state.y[b].total_cmp(&self.state.y[a]));
        observed.truncate(5);
        let mut pool = DMatrix::zeros(d, m);
        for j in 0..m {
            let mut x = if j < n_local && !observed.is_empty() {
                let centre = &self.state.x[observed[j % observed.len()]];
                centre
                    .iter()
                    .map(|c| {
                        let z: f64 = StandardNormal.sample(&mut self.state.rng);
                        c + scale * z
                    })
                    .collect()
            } else {
                uniform_point(&mut self.state.rng, d)
            };
            clip_to_box(&mut x);
            pool.set_column(j, &DVector::from_vec(x));
        }
        pool
    }

    /// One proposal: refine the best pool points by batched local random
    /// search and return the best point found.
    fn refine(
        &mut self,
        pool: &DMatrix<f64>,
        pool_ei: &[f64],
        beta: &DVector<f64>,
        tau: f64,
        rounds: usize,
    ) -> Vec<f64> {
        let cfg = self.state.config.clone();
        let d = self.state.dim;
        let mut order: Vec<usize> = (0..pool_ei.len()).collect();
        order.sort_by(|&a, &b| pool_ei[b].total_cmp(&pool_ei[a]));
        let starts = cfg.refine_starts.clamp(1, order.len());
        let mut centres: Vec<(Vec<f64>, f64)> = order[..starts]
            .iter()
            .map(|&j| (pool.column(j).iter().copied().collect(), pool_ei[j]))
            .collect();
        let samples = cfg.refine_samples;
        if samples > 0 {
            let mut radius = cfg.refine_scale;
            for _ in 0..rounds {
                let mut trial = DMatrix::zeros(d, starts * samples);
                for (s, (c, _)) in centres.iter().enumerate() {
                    for q in 0..samples {
                        let mut x: Vec<f64> = c
                            .iter()
                            .map(|v| {
                                let z: f64 = StandardNormal.sample(&mut self.state.rng);
                                v + radius * z
                            })
                            .collect();
                        clip_to_box(&mut x);
                        trial.set_column(s * samples + q, &DVector::from_vec(x));
                    }
                }
                let pred = self.predict(&trial, beta);
                for (s, centre) in centres.iter_mut().enumerate() {
                    for q in 0..samples {
                        let j = s * samples + q;
                        let ei =
                            expected_improvement(pred.mean[j], pred.var[j].sqrt(), tau, cfg.xi);
                        if ei > centre.1 {
                            *centre = (trial.column(j).iter().copied().collect(), ei);
                        }
                    }
                }
                radius *= 0.5;
            }
        }
        centres
            .into_iter()
            .reduce(|a, b| if b.1 > a.1 { b } else { a })
            .map(|(x, _)| x)
            .expect("at least one refinement start")
    }

    /// Proposes `n` points by EI with constant-liar batches.
    fn propose(&mut self, n: usize) -> Vec<Vec<f64>> {
        let (mean, std) = self.standardisation();
        let lie = self.lie();
        for i in 0..self.len() {
            if self.state.pending[i] {
                self.state.y[i] = lie;
            }
        }
        let y_std =
            DVector::from_iterator(self.len(), self.state.y.iter().map(|y| (y - mean) / std));
        let mut beta = self.factor.solve(&y_std);
        let tau = self
            .state
            .y
            .iter()
            .zip(&self.state.pending)
            .filter(|(_, p)| !**p)
            .map(|(y, _)| (y - mean) / std)
            .fold(f64::NEG_INFINITY, f64::max);
        let lie_std = (lie - mean) / std;
        let xi = self.state.config.xi;

        let (pool_size, rounds) = self.acquisition_sizes(n);
        let pool = self.candidate_pool(pool_size);
        let Prediction {
            v: pool_v,
            mean: mut pool_mean,
            var: mut pool_var,
        } = self.predict(&pool, &beta);
        let n0 = pool_v.nrows();
        let mut extra_rows: Vec<DVector<f64>> = Vec::new();

        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let pool_ei: Vec<f64> = (0..pool.ncols())
                .map(|j| expected_improvement(pool_mean[j], pool_var[j].sqrt(), tau, xi))
                .collect();
            let x = self.refine(&pool, &pool_ei, &beta, tau, rounds);
            // The proposal joins the model as a pending point scored by the lie.
            let (l, pivot) = self.append_point(&x, lie, true);
            let beta_new = (lie_std - l.dot(&beta)) / pivot;
            let kernel = self.kernel();
            let k_pool = DVector::from_iterator(
                pool.ncols(),
                pool.column_iter().map(|c| {
                    let r2: f64 = c.iter().zip(&x).map(|(a, b)| (a - b) * (a - b)).sum();
                    kernel.of_sq_dist(r2)
                }),
            );
            let mut v_new = k_pool - pool_v.tr_mul(&l.rows(0, n0));
            for (k, row) in extra_rows.iter().enumerate() {
                v_new.axpy(-l[n0 + k], row, 1.0);
            }
            v_new /= pivot;
            pool_mean.axpy(beta_new, &v_new, 1.0);
            pool_var -= v_new.component_mul(&v_new);
            pool_var.apply(|v| *v = v.max(0.0));
            extra_rows.push(v_new);
            beta = beta.push(beta_new);
            out.push(x);
        }
        out
    }
}

/// Expected Improvement over `tau` with margin `xi`, for maximisation.
pub fn expected_improvement(mean: f64, sd: f64, tau: f64, xi: f64) -> f64 {
    let gain = mean - tau - xi;
    if sd <= 1e-12 {
        return gain.max(0.0);
    }
    let z = gain / sd;
    gain * normal_cdf(z) + sd * normal_pdf(z)
}

/// Standard normal density φ.
fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// Standard normal distribution function Φ.
fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Complementary error function (Numerical Recipes' Chebyshev fit,
/// fractional error below 1.2e-7 everywhere).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

impl Searcher for BayesOpt {
    fn ask(&mut self, n: usize) -> Result<Vec<Vec<f64>>> {
        let mut out = Vec::with_capacity(n);
        let observed = self.n_observed();
        while out.len() < n
            && (self.state.n_asked + out.len() < self.state.config.n_initial || observed == 0)
        {
            out.push(uniform_point(&mut self.state.rng, self.state.dim));
        }
        let rest = n - out.len();
        if rest > 0 {
            out.extend(self.propose(rest));
        }
        self.state.n_asked += n;
        Ok(out)
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()> {
        validate_tell(self.state.dim, candidates, scores)?;
        self.state.best.update(candidates, scores);
        for (x, &score) in candidates.iter().zip(scores) {
            let pending_row = (0..self.len()).find(|&i| {
                self.state.pending[i]
                    && self.state.x[i]
                        .iter()
                        .zip(x)
                        .all(|(a, b)| a.to_bits() == b.to_bits())
            });
            match pending_row {
                Some(i) => {
                    self.state.y[i] = score;
                    self.state.pending[i] = false;
                }
                None => {
                    self.append_point(x, score, false);
                }
            }
        }
        if self.state.config.fit_hyperparameters
            && self.n_observed() <= self.state.config.fit_max_observations
        {
            self.fit_length_scale();
        }
        Ok(())
    }

    fn best(&self) -> Option<(Vec<f64>, f64)> {
        self.state.best.get()
    }

    fn dim(&self) -> usize {
        self.state.dim
    }

    fn progress(&self) -> Option<SearchProgress> {
        Some(SearchProgress::new(
            self.n_observed(),
            "observations in the Gaussian process",
        ))
    }

    fn name(&self) -> &'static str {
        "bo"
    }

    fn state(&self) -> Result<SearcherState> {
        SearcherState::new(SearcherKind::of(&SPEC), &self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incremental_factor_matches_direct_cholesky() {
        let mut bo = BayesOpt::new(3, 1, BayesOptConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for i in 0..40 {
            let x = uniform_point(&mut rng, 3);
            bo.append_point(&x, i as f64, false);
        }
        let n = bo.len();
        let k = DMatrix::from_fn(n, n, |i, j| {
            let r2: f64 = bo.state.x[i]
                .iter()
                .zip(&bo.state.x[j])
                .map(|(a, b)| (a - b).powi(2))
                .sum();
            (-r2 / 2.0).exp() + if i == j { 1e-5 } else { 0.0 }
        });
        let direct = k.cholesky().unwrap().l();
        let diff = (direct - bo.factor.factor()).abs().max();
        assert!(
            diff < 1e-8,
            "incremental and direct factors differ by {diff}"
        );
    }

    #[test]
    fn blocked_solve_matches_vector_solve() {
        let mut bo = BayesOpt::new(2, 3, BayesOptConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for i in 0..300 {
            let x = uniform_point(&mut rng, 2);
            bo.append_point(&x, i as f64, false);
        }
        let b = DMatrix::from_fn(300, 3, |i, j| ((i * 3 + j) as f64).sin());
        let many = bo.factor.solve_many(b.clone());
        for j in 0..3 {
            let one = bo.factor.solve(&b.column(j).into_owned());
            let diff = (one - many.column(j)).abs().max();
            assert!(diff < 1e-6 * many.column(j).abs().max().max(1.0), "{diff}");
        }
    }

    #[test]
    fn erfc_matches_known_values() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207_050_285_1).abs() < 1e-7);
        assert!((erfc(-1.0) - 1.842_700_792_949_715).abs() < 1e-7);
        assert!((normal_cdf(1.96) - 0.975_002_104_851_780).abs() < 1e-7);
    }
}
