//! CMA-ES: the covariance matrix adaptation evolution strategy.
//!
//! Follows N. Hansen, "The CMA Evolution Strategy: A Tutorial" (2016),
//! written for maximisation on the unit box. The paper's settings: start at the
//! centre of the box, initial step size σ0 = 0.3, full covariance matrix
//! adaptation and cumulative step-size adaptation (CSA). All other
//! parameters are Hansen's defaults for dimension `n` (positive recombination
//! weights on the best half):
//!
//! ```text
//! λ = 4 + ⌊3 ln n⌋,  μ = ⌊λ/2⌋,  w_i ∝ ln((λ+1)/2) − ln i  (i = 1..μ, Σ w_i = 1)
//! μ_eff = 1 / Σ w_i²
//! c_σ = (μ_eff + 2) / (n + μ_eff + 5)
//! d_σ = 1 + 2 max(0, √((μ_eff − 1)/(n + 1)) − 1) + c_σ
//! c_c = (4 + μ_eff/n) / (n + 4 + 2 μ_eff/n)
//! c_1 = 2 / ((n + 1.3)² + μ_eff)
//! c_μ = min(1 − c_1, 2 (μ_eff − 2 + 1/μ_eff) / ((n + 2)² + μ_eff))
//! E‖N(0, I)‖ ≈ √n (1 − 1/(4n) + 1/(21n²))
//! ```
//!
//! One generation:
//!
//! 1. sample `z_k ~ N(0, I)`, `y_k = B D z_k`, `x_k = m + σ y_k` (k = 1..λ);
//! 2. **boundary handling**: `x_k` is clipped into `[0, 1]^n` and the clipped
//!    point is what is asked and evaluated. For the update, the step is
//!    recomputed from the point actually told, `y_k = (x_k − m)/σ`, and, as
//!    for injected solutions (Hansen 2011, "Injecting external solutions
//!    into CMA-ES"), its Mahalanobis length `‖C^{-1/2} y_k‖` is limited to
//!    `√n + 2n/(n+2)`. Clipping only shortens steps, so every candidate stays
//!    in the box and the update remains that of a valid CMA-ES step;
//! 3. rank the told points by score, best first, and recombine the best μ:
//!    `⟨y⟩_w = Σ w_i y_{i:λ}`, `m ← m + c_m σ ⟨y⟩_w` (c_m = 1);
//! 4. CSA: `p_σ ← (1 − c_σ) p_σ + √(c_σ(2 − c_σ) μ_eff) C^{-1/2} ⟨y⟩_w`;
//! 5. `h_σ = 1` if `‖p_σ‖ / √(1 − (1 − c_σ)^{2(g+1)}) < (1.4 + 2/(n+1)) E‖N(0,I)‖`, else 0;
//!    `p_c ← (1 − c_c) p_c + h_σ √(c_c(2 − c_c) μ_eff) ⟨y⟩_w`;
//! 6. `C ← (1 + c_1 δ(h_σ) − c_1 − c_μ) C + c_1 p_c p_cᵀ + c_μ Σ w_i y_{i:λ} y_{i:λ}ᵀ`,
//!    with `δ(h_σ) = (1 − h_σ) c_c (2 − c_c)`;
//! 7. `σ ← σ exp((c_σ/d_σ)(‖p_σ‖/E‖N(0,I)‖ − 1))`;
//! 8. every `λ / ((c_1 + c_μ) n 10)` generations, eigendecompose `C = B D² Bᵀ`
//!    (nalgebra's `SymmetricEigen`) to refresh `B`, `D` and `C^{-1/2}`.
//!
//! # Ask/tell with any batch size
//!
//! `ask(n)` hands out candidates from a queue that is refilled, one
//! generation of λ samples at a time, from the current distribution. `tell`
//! accumulates told pairs and performs one update per λ pairs, in the order
//! told. Since the update recomputes each step from the told point, points
//! sampled before an update, or never asked at all, are handled correctly.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::spec::{
    CodesignBudget, SearcherKind, SearcherSpec, config_of, edit_config, state_of, to_value,
};
use super::{
    BestSoFar, Result, SearchError, SearchProgress, Searcher, SearcherState, check_dim,
    check_range, clip_to_box, validate_tell,
};

/// CMA-ES in the registry.
pub(crate) const SPEC: SearcherSpec = SearcherSpec {
    name: "cmaes",
    label: "CMA-ES",
    about: "CMA-ES with full covariance and cumulative step-size control",
    default_config: || to_value(&CmaEsConfig::default()),
    // The initial mean's length is checked against the dimension at build.
    check_config: |c| config_of::<CmaEsConfig>("cmaes", c).map(drop),
    build: |dim, seed, c| Ok(Box::new(CmaEs::new(dim, seed, config_of("cmaes", c)?)?)),
    restore: |state| {
        let s: CmaEs = state_of("cmaes", state)?;
        s.validate()?;
        Ok(Box::new(s))
    },
    fit_codesign: |c, budget: CodesignBudget| {
        edit_config("cmaes", c, |c: &mut CmaEsConfig| {
            c.population = Some(budget.per_round.max(2));
            // A local search around the initial design, as the evolutionary
            // searcher's.
            c.sigma0 = 0.15;
        })
    },
};

/// Hyperparameters of [`CmaEs`]; the defaults are the paper's (the rest are Hansen's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CmaEsConfig {
    /// Initial step size σ0, in box units (0.3).
    pub sigma0: f64,
    /// Population size λ; `None` is Hansen's default `4 + ⌊3 ln n⌋`.
    pub population: Option<usize>,
    /// Initial mean; `None` is the centre of the box.
    pub initial_mean: Option<Vec<f64>>,
}

impl Default for CmaEsConfig {
    fn default() -> Self {
        CmaEsConfig {
            sigma0: 0.3,
            population: None,
            initial_mean: None,
        }
    }
}

impl CmaEsConfig {
    fn validate(&self, dim: usize) -> Result<()> {
        check_range("cmaes sigma0", self.sigma0, 1e-12..=10.0)?;
        if let Some(lambda) = self.population
            && lambda < 2
        {
            return Err(SearchError::Config(format!(
                "cmaes population = {lambda} must be at least 2"
            )));
        }
        if let Some(m) = &self.initial_mean {
            if m.len() != dim {
                return Err(SearchError::Config(format!(
                    "cmaes initial_mean has {} coordinates, the search space has {dim}",
                    m.len()
                )));
            }
            if m.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(SearchError::Config(
                    "cmaes initial_mean must lie in the unit box [0, 1]".into(),
                ));
            }
        }
        Ok(())
    }
}

/// Hansen's default strategy parameters for dimension `n` and population `λ`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmaParameters {
    /// Population size λ.
    pub lambda: usize,
    /// Number of parents μ.
    pub mu: usize,
    /// Recombination weights `w_1 ≥ … ≥ w_μ > 0`, summing to 1.
    pub weights: Vec<f64>,
    /// Variance-effective selection mass μ_eff.
    pub mu_eff: f64,
    /// Learning rate of the step-size path, c_σ.
    pub c_sigma: f64,
    /// Damping of the step-size update, d_σ.
    pub d_sigma: f64,
    /// Learning rate of the covariance path, c_c.
    pub c_c: f64,
    /// Rank-one learning rate, c_1.
    pub c_1: f64,
    /// Rank-μ learning rate, c_μ.
    pub c_mu: f64,
    /// Expected length of an `N(0, I)` vector, E‖N(0, I)‖.
    pub chi_n: f64,
    /// Mahalanobis length above which told steps are shortened, `√n + 2n/(n+2)`.
    pub max_step_norm: f64,
}

impl CmaParameters {
    /// Hansen's defaults; `lambda = None` uses `4 + ⌊3 ln n⌋`.
    pub fn new(n: usize, lambda: Option<usize>) -> Self {
        let nf = n as f64;
        let lambda = lambda.unwrap_or(4 + (3.0 * nf.ln()).floor() as usize);
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let max_step_norm = nf.sqrt() + 2.0 * nf / (nf + 2.0);
        CmaParameters {
            lambda,
            mu,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            max_step_norm,
        }
    }
}

/// CMA-ES on `[0, 1]^n` (see the module docs); its whole state is serialisable.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CmaEs {
    config: CmaEsConfig,
    params: CmaParameters,
    rng: ChaCha8Rng,
    /// Distribution mean m.
    mean: DVector<f64>,
    /// Step size σ.
    sigma: f64,
    /// Covariance matrix C.
    cov: DMatrix<f64>,
    /// Eigenvectors of C (columns), B.
    b: DMatrix<f64>,
    /// Square roots of the eigenvalues of C, D.
    d: DVector<f64>,
    /// C^{-1/2} = B D^{-1} Bᵀ.
    inv_sqrt_cov: DMatrix<f64>,
    /// Evolution path of σ, p_σ.
    p_sigma: DVector<f64>,
    /// Evolution path of C, p_c.
    p_c: DVector<f64>,
    /// Number of completed generations, g.
    generation: usize,
    /// Generation of the last eigendecomposition.
    eigen_generation: usize,
    /// Sampled candidates not yet handed out.
    queue: VecDeque<Vec<f64>>,
    /// Told pairs not yet used in an update.
    told: Vec<(Vec<f64>, f64)>,
    best: BestSoFar,
}

impl CmaEs {
    /// A CMA-ES over `[0, 1]^dim` with the given seed and hyperparameters.
    pub fn new(dim: usize, seed: u64, config: CmaEsConfig) -> Result<Self> {
        check_dim(dim)?;
        config.validate(dim)?;
        let params = CmaParameters::new(dim, config.population);
        let mean = match &config.initial_mean {
            Some(m) => DVector::from_column_slice(m),
            None => DVector::from_element(dim, 0.5),
        };
        Ok(CmaEs {
            sigma: config.sigma0,
            config,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            mean,
            cov: DMatrix::identity(dim, dim),
            b: DMatrix::identity(dim, dim),
            d: DVector::from_element(dim, 1.0),
            inv_sqrt_cov: DMatrix::identity(dim, dim),
            p_sigma: DVector::zeros(dim),
            p_c: DVector::zeros(dim),
            generation: 0,
            eigen_generation: 0,
            queue: VecDeque::new(),
            told: Vec::new(),
            best: BestSoFar::default(),
        })
    }

    /// The strategy parameters in use.
    pub fn params(&self) -> &CmaParameters {
        &self.params
    }

    /// The current distribution mean m.
    pub fn mean(&self) -> &[f64] {
        self.mean.as_slice()
    }

    /// The current step size σ.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Number of completed generations.
    pub fn generation(&self) -> usize {
        self.generation
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let n = self.mean.len();
        check_dim(n)?;
        let square = |m: &DMatrix<f64>| m.nrows() == n && m.ncols() == n;
        if !(square(&self.cov) && square(&self.b) && square(&self.inv_sqrt_cov))
            || self.d.len() != n
            || self.p_sigma.len() != n
            || self.p_c.len() != n
            || self.params.weights.len() != self.params.mu
            || self.told.iter().any(|(x, _)| x.len() != n)
            || self.queue.iter().any(|x| x.len() != n)
        {
            return Err(SearchError::State(format!(
                "CMA-ES state is inconsistent with dimension {n}"
            )));
        }
        Ok(())
    }

    /// Samples one generation of λ candidates into the queue.
    fn sample_generation(&mut self) {
        let n = self.mean.len();
        for _ in 0..self.params.lambda {
            let z = DVector::from_fn(n, |_, _| StandardNormal.sample(&mut self.rng));
            let y = &self.b * self.d.component_mul(&z);
            let mut x: Vec<f64> = (&self.mean + self.sigma * y).iter().copied().collect();
            clip_to_box(&mut x);
            self.queue.push_back(x);
        }
    }

    /// One CMA-ES update from the first λ told pairs.
    fn update(&mut self) {
        let n = self.mean.len();
        let nf = n as f64;
        let p = self.params.clone();
        let mut generation: Vec<(Vec<f64>, f64)> = self.told.drain(..p.lambda).collect();
        // Rank by score, best first (stable: ties keep the told order).
        generation.sort_by(|a, b| b.1.total_cmp(&a.1));

        // Steps of the μ best, recomputed from the told points and limited in
        // Mahalanobis length (boundary repair / injection).
        let steps: Vec<DVector<f64>> = generation[..p.mu]
            .iter()
            .map(|(x, _)| {
                let y = (DVector::from_column_slice(x) - &self.mean) / self.sigma;
                let norm = (&self.inv_sqrt_cov * &y).norm();
                if norm > p.max_step_norm {
                    y * (p.max_step_norm / norm)
                } else {
                    y
                }
            })
            .collect();

        // Recombination: m ← m + σ ⟨y⟩_w.
        let mut y_w = DVector::zeros(n);
        for (w, y) in p.weights.iter().zip(&steps) {
            y_w.axpy(*w, y, 1.0);
        }
        self.mean += self.sigma * &y_w;

        // Cumulative step-size adaptation path.
        let c_inv_sqrt_y_w = &self.inv_sqrt_cov * &y_w;
        self.p_sigma = (1.0 - p.c_sigma) * &self.p_sigma
            + (p.c_sigma * (2.0 - p.c_sigma) * p.mu_eff).sqrt() * c_inv_sqrt_y_w;

        // Heaviside h_σ stalls the covariance path when p_σ is long.
        let g1 = (self.generation + 1) as f64;
        let ps_norm = self.p_sigma.norm();
        let h_sigma = ps_norm / (1.0 - (1.0 - p.c_sigma).powf(2.0 * g1)).sqrt()
            < (1.4 + 2.0 / (nf + 1.0)) * p.chi_n;
        let h = if h_sigma { 1.0 } else { 0.0 };
        self.p_c = (1.0 - p.c_c) * &self.p_c + h * (p.c_c * (2.0 - p.c_c) * p.mu_eff).sqrt() * &y_w;

        // Covariance matrix adaptation: rank-one plus rank-μ update.
        let delta_h = (1.0 - h) * p.c_c * (2.0 - p.c_c);
        let mut rank_mu = DMatrix::zeros(n, n);
        for (w, y) in p.weights.iter().zip(&steps) {
            rank_mu.ger(*w, y, y, 1.0);
        }
        self.cov = (1.0 + p.c_1 * delta_h - p.c_1 - p.c_mu) * &self.cov
            + p.c_1 * &self.p_c * self.p_c.transpose()
            + p.c_mu * rank_mu;

        // Step-size update.
        self.sigma *= ((p.c_sigma / p.d_sigma) * (ps_norm / p.chi_n - 1.0)).exp();

        self.generation += 1;

        // Lazy eigendecomposition C = B D² Bᵀ.
        let gap = p.lambda as f64 / ((p.c_1 + p.c_mu) * nf * 10.0);
        if (self.generation - self.eigen_generation) as f64 >= gap {
            self.eigendecompose();
        }
    }

    /// Refreshes B, D and C^{-1/2} from C (symmetrised; eigenvalues floored).
    fn eigendecompose(&mut self) {
        self.eigen_generation = self.generation;
        let n = self.cov.nrows();
        let sym = (&self.cov + self.cov.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym.clone());
        let max_ev = eig.eigenvalues.max().max(f64::MIN_POSITIVE);
        let floor = max_ev * 1e-20;
        let d = eig.eigenvalues.map(|ev| ev.max(floor).sqrt());
        let b = eig.eigenvectors;
        let mut inv_sqrt = DMatrix::zeros(n, n);
        for k in 0..n {
            let col = b.column(k);
            inv_sqrt.ger(1.0 / d[k], &col, &col, 1.0);
        }
        self.cov = sym;
        self.b = b;
        self.d = d;
        self.inv_sqrt_cov = inv_sqrt;
    }
}

impl Searcher for CmaEs {
    fn ask(&mut self, n: usize) -> Result<Vec<Vec<f64>>> {
        while self.queue.len() < n {
            self.sample_generation();
        }
        Ok(self.queue.drain(..n).collect())
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()> {
        validate_tell(self.mean.len(), candidates, scores)?;
        self.best.update(candidates, scores);
        for (x, &s) in candidates.iter().zip(scores) {
            self.told.push((x.clone(), s));
            if self.told.len() >= self.params.lambda {
                self.update();
            }
        }
        Ok(())
    }

    fn best(&self) -> Option<(Vec<f64>, f64)> {
        self.best.get()
    }

    fn dim(&self) -> usize {
        self.mean.len()
    }

    fn progress(&self) -> Option<SearchProgress> {
        Some(SearchProgress::new(self.generation, "generations"))
    }

    fn name(&self) -> &'static str {
        "cmaes"
    }

    fn state(&self) -> Result<SearcherState> {
        SearcherState::new(SearcherKind::of(&SPEC), self)
    }
}
