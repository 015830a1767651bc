//! Evolutionary search: a real-coded genetic algorithm on the unit box.
//!
//! The paper's settings (Section V, "optimizer settings"): population 50,
//! tournament selection of size 3, blend crossover BLX-α with α = 0.3,
//! Gaussian mutation with rate 0.1 and strength 0.1, and 10 % elitism.
//!
//! One generation, top to bottom:
//!
//! 1. **Selection.** Each parent is the fittest of `tournament_size`
//!    individuals drawn uniformly (with replacement) from the population.
//! 2. **Crossover (BLX-α, Eshelman & Schaffer 1993).** For every gene, with
//!    parents' values `a ≤ b` and `I = b − a`, the child's gene is drawn
//!    uniformly from `[a − αI, b + αI]`.
//! 3. **Mutation.** Each gene, with probability `mutation_rate`, gets
//!    Gaussian noise of standard deviation `mutation_strength` added.
//! 4. **Repair.** Genes are clipped to `[0, 1]`.
//! 5. **Elitism.** The `ceil(elite_fraction · population)` best individuals
//!    of the current population survive unchanged (and are not re-evaluated);
//!    the rest of the next population is the evaluated offspring.
//!
//! The first generation is `population` points drawn uniformly from the box.
//!
//! # Ask/tell with any batch size
//!
//! The searcher is generational but may be asked for any `n`. It keeps a
//! queue of generated, not yet handed out candidates: `ask(n)` hands out the
//! front of the queue and, whenever the queue runs short, generates another
//! batch from the current population (a whole first generation, or the
//! `population − elites` offspring of a later one). `tell` accumulates the
//! told pairs; as soon as one generation's worth has been told (the
//! population size at first, `population − elites` later) they become the
//! next population, in the order told. Told points need not have been asked.
//! Candidates still queued from an older population stay valid and are
//! handed out first.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

use super::spec::{
    CodesignBudget, SearcherKind, SearcherSpec, config_of, edit_config, state_of, to_value,
};
use super::{
    BestSoFar, Result, SearchError, SearchProgress, Searcher, SearcherState, check_dim,
    check_range, clip_to_box, uniform_point, validate_tell,
};

/// The evolutionary searcher in the registry.
pub(crate) const SPEC: SearcherSpec = SearcherSpec {
    name: "evo",
    label: "Evolutionary search",
    about: "genetic algorithm: tournament, BLX-α crossover, Gaussian mutation, elitism",
    default_config: || to_value(&EvolutionaryConfig::default()),
    check_config: |c| config_of::<EvolutionaryConfig>("evo", c).and_then(|c| c.validate()),
    build: |dim, seed, c| {
        Ok(Box::new(EvolutionarySearcher::new(
            dim,
            seed,
            config_of("evo", c)?,
        )?))
    },
    restore: |state| {
        let s: EvolutionarySearcher = state_of("evo", state)?;
        s.validate()?;
        Ok(Box::new(s))
    },
    fit_codesign: |c, budget: CodesignBudget| {
        edit_config("evo", c, |c: &mut EvolutionaryConfig| {
            c.population = budget.per_iteration.max(2);
            // Local search around the initial design: most of the ±50 %
            // box's random morphologies score below ψ0 (measured in
            // docs/notebook/finetuning.md).
            c.initial_spread = Some(0.15);
        })
    },
};

/// Hyperparameters of [`EvolutionarySearcher`]; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvolutionaryConfig {
    /// Number of individuals in a generation (50).
    pub population: usize,
    /// Number of individuals competing in a tournament (3).
    pub tournament_size: usize,
    /// BLX-α extension of the parents' interval (0.3).
    pub blx_alpha: f64,
    /// Probability that a gene is mutated (0.1).
    pub mutation_rate: f64,
    /// Standard deviation of the Gaussian mutation, in box units (0.1).
    pub mutation_strength: f64,
    /// Fraction of the population kept unchanged, rounded up (0.1).
    pub elite_fraction: f64,
    /// The first population: `None`, uniform over the box (the paper's);
    /// `Some(s)`, Gaussian around the box's centre (the initial design)
    /// with standard deviation `s` in box units, clipped to the box.
    #[serde(default)]
    pub initial_spread: Option<f64>,
}

impl Default for EvolutionaryConfig {
    fn default() -> Self {
        EvolutionaryConfig {
            population: 50,
            tournament_size: 3,
            blx_alpha: 0.3,
            mutation_rate: 0.1,
            mutation_strength: 0.1,
            elite_fraction: 0.1,
            initial_spread: None,
        }
    }
}

impl EvolutionaryConfig {
    /// Number of elites, `ceil(elite_fraction · population)`.
    pub fn elites(&self) -> usize {
        (self.elite_fraction * self.population as f64 - 1e-9).ceil() as usize
    }

    fn validate(&self) -> Result<()> {
        if self.population < 2 {
            return Err(SearchError::Config(format!(
                "evolutionary population = {} must be at least 2",
                self.population
            )));
        }
        if self.tournament_size == 0 {
            return Err(SearchError::Config(
                "evolutionary tournament_size must be at least 1".into(),
            ));
        }
        check_range("evolutionary blx_alpha", self.blx_alpha, 0.0..=10.0)?;
        check_range("evolutionary mutation_rate", self.mutation_rate, 0.0..=1.0)?;
        check_range(
            "evolutionary mutation_strength",
            self.mutation_strength,
            0.0..=10.0,
        )?;
        check_range(
            "evolutionary elite_fraction",
            self.elite_fraction,
            0.0..=1.0,
        )?;
        if self.elites() >= self.population {
            return Err(SearchError::Config(format!(
                "evolutionary elite_fraction = {} keeps the whole population: no offspring",
                self.elite_fraction
            )));
        }
        if let Some(sd) = self.initial_spread {
            check_range("evolutionary initial_spread", sd, 1e-6..=10.0)?;
        }
        Ok(())
    }
}

/// An evaluated member of the population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Individual {
    /// Genes: a point of `[0, 1]^d`.
    pub x: Vec<f64>,
    /// Its told score (higher is fitter).
    pub score: f64,
}

/// Real-coded genetic algorithm (see the module docs); its whole state is serialisable.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvolutionarySearcher {
    config: EvolutionaryConfig,
    dim: usize,
    rng: ChaCha8Rng,
    /// Current evaluated population, sorted by descending score (empty before
    /// the first generation has been told).
    population: Vec<Individual>,
    /// Generated candidates not yet handed out.
    queue: VecDeque<Vec<f64>>,
    /// Told pairs not yet merged into a generation.
    told: Vec<Individual>,
    /// Number of completed generations.
    generation: usize,
    best: BestSoFar,
}

impl EvolutionarySearcher {
    /// A searcher over `[0, 1]^dim` with the given seed and hyperparameters.
    pub fn new(dim: usize, seed: u64, config: EvolutionaryConfig) -> Result<Self> {
        check_dim(dim)?;
        config.validate()?;
        Ok(EvolutionarySearcher {
            config,
            dim,
            rng: ChaCha8Rng::seed_from_u64(seed),
            population: Vec::new(),
            queue: VecDeque::new(),
            told: Vec::new(),
            generation: 0,
            best: BestSoFar::default(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &EvolutionaryConfig {
        &self.config
    }

    /// The current evaluated population, best first (empty before the first generation).
    pub fn population(&self) -> &[Individual] {
        &self.population
    }

    /// Best score in the current population; with elitism it never decreases.
    pub fn population_best(&self) -> Option<f64> {
        self.population.first().map(|ind| ind.score)
    }

    /// Number of completed generations.
    pub fn generation(&self) -> usize {
        self.generation
    }

    pub(crate) fn validate(&self) -> Result<()> {
        check_dim(self.dim)?;
        self.config.validate()?;
        let bad = |v: &Vec<f64>| v.len() != self.dim;
        if self.population.iter().any(|i| bad(&i.x))
            || self.told.iter().any(|i| bad(&i.x))
            || self.queue.iter().any(bad)
        {
            return Err(SearchError::State(format!(
                "evolutionary state holds a point whose dimension is not {}",
                self.dim
            )));
        }
        Ok(())
    }

    /// Number of told individuals that complete the next generation.
    fn generation_size(&self) -> usize {
        if self.population.is_empty() {
            self.config.population
        } else {
            self.config.population - self.config.elites()
        }
    }

    /// Appends one batch of candidates to the queue: the initial uniform
    /// population, or one generation of offspring.
    fn generate_batch(&mut self) {
        if self.population.is_empty() {
            for _ in 0..self.config.population {
                let x = match self.config.initial_spread {
                    None => uniform_point(&mut self.rng, self.dim),
                    Some(sd) => {
                        let mut x: Vec<f64> = (0..self.dim)
                            .map(|_| {
                                let e: f64 = StandardNormal.sample(&mut self.rng);
                                0.5 + sd * e
                            })
                            .collect();
                        clip_to_box(&mut x);
                        x
                    }
                };
                self.queue.push_back(x);
            }
            return;
        }
        for _ in 0..self.generation_size() {
            let a = self.tournament();
            let b = self.tournament();
            let mut child = self.blx_alpha(a, b);
            self.mutate(&mut child);
            clip_to_box(&mut child);
            self.queue.push_back(child);
        }
    }

    /// Index of the winner of a tournament of `tournament_size` uniform draws.
    fn tournament(&mut self) -> usize {
        let n = self.population.len();
        let mut winner = self.rng.random_range(0..n);
        for _ in 1..self.config.tournament_size {
            let rival = self.rng.random_range(0..n);
            if self.population[rival].score > self.population[winner].score {
                winner = rival;
            }
        }
        winner
    }

    /// BLX-α crossover of the parents at indices `a` and `b`.
    fn blx_alpha(&mut self, a: usize, b: usize) -> Vec<f64> {
        let alpha = self.config.blx_alpha;
        let (pa, pb) = (&self.population[a].x, &self.population[b].x);
        pa.iter()
            .zip(pb)
            .map(|(&ga, &gb)| {
                let (lo, hi) = (ga.min(gb), ga.max(gb));
                let interval = hi - lo;
                let (lo, hi) = (lo - alpha * interval, hi + alpha * interval);
                lo + (hi - lo) * self.rng.random::<f64>()
            })
            .collect()
    }

    /// Gaussian mutation of each gene with probability `mutation_rate`.
    fn mutate(&mut self, x: &mut [f64]) {
        let noise = Normal::new(0.0, self.config.mutation_strength)
            .expect("mutation_strength is validated to be finite and non-negative");
        for gene in x.iter_mut() {
            if self.rng.random::<f64>() < self.config.mutation_rate {
                *gene += noise.sample(&mut self.rng);
            }
        }
    }

    /// Forms the next population from the told offspring and the elites.
    fn next_generation(&mut self) {
        let size = self.generation_size();
        let offspring: Vec<Individual> = self.told.drain(..size).collect();
        let elites = if self.population.is_empty() {
            0
        } else {
            self.config.elites()
        };
        let mut next: Vec<Individual> = self.population[..elites].to_vec();
        next.extend(offspring);
        // Stable sort: ties keep elites first, then the told order.
        next.sort_by(|a, b| b.score.total_cmp(&a.score));
        self.population = next;
        self.generation += 1;
    }
}

impl Searcher for EvolutionarySearcher {
    fn ask(&mut self, n: usize) -> Result<Vec<Vec<f64>>> {
        while self.queue.len() < n {
            self.generate_batch();
        }
        Ok(self.queue.drain(..n).collect())
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()> {
        validate_tell(self.dim, candidates, scores)?;
        self.best.update(candidates, scores);
        for (x, &score) in candidates.iter().zip(scores) {
            self.told.push(Individual {
                x: x.clone(),
                score,
            });
            if self.told.len() >= self.generation_size() {
                self.next_generation();
            }
        }
        Ok(())
    }

    fn best(&self) -> Option<(Vec<f64>, f64)> {
        self.best.get()
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn progress(&self) -> Option<SearchProgress> {
        Some(SearchProgress::new(self.generation, "generations"))
    }

    fn name(&self) -> &'static str {
        "evo"
    }

    fn state(&self) -> Result<SearcherState> {
        SearcherState::new(SearcherKind::of(&SPEC), self)
    }
}
