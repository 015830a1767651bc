//! RL searcher: a proposer network trained by deterministic policy gradient.
//!
//! The paper's settings: a policy-gradient method with a two-layer MLP of 64
//! units each, learning rate 1e-3, exploration noise 0.1 and an experience
//! replay of 1000 with batches of 32.
//!
//! Morphology search is treated as a one-step (bandit) problem and solved in
//! the manner of DDPG (Lillicrap et al. 2016) without a state:
//!
//! * the **proposer** (actor) `π_θ(z)` maps a latent sample `z ~ N(0, I)`
//!   through a 64-64 ReLU MLP and a sigmoid to a point of `[0, 1]^d`;
//!   a proposal is `clip(π_θ(z) + ε)`, with exploration noise `ε ~ N(0, 0.1² I)`;
//! * scored proposals go to a replay of the last 1000 pairs `(x, score)`;
//! * the **score model** (critic) `Q_φ(x)`, also a 64-64 ReLU MLP, is fitted
//!   by mean-squared error to the standardised scores of replay batches of 32;
//! * the proposer ascends the score model: its loss is `−mean Q_φ(π_θ(z))`
//!   over a batch of latents, whose gradient is the deterministic policy
//!   gradient `∇_θ π_θ(z) ∇_x Q_φ(x)|_{x = π_θ(z)}`.
//!
//! Both networks are trained with Adam (β = (0.9, 0.999), ε = 1e-8, no
//! weight decay), `updates_per_observation` critic and proposer steps per
//! told pair. Until the replay holds `warmup` pairs, proposals are uniform.
//!
//! Networks are the agents' own fused MLP and Adam
//! ([`robocraft_agents::nn`]), the ones the control policy trains with:
//! weights initialised LeCun-uniform (`U(±√(3/fan_in))`) from the
//! searcher's seeded [`ChaCha8Rng`], and the weights and Adam's moments are
//! part of the serialisable [`RlState`], so a resumed search continues
//! exactly.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use robocraft_agents::nn::{Adam, AdamConfig, Mlp, MlpCache, MlpSpec, Mode, brn::BrnConfig};
use serde::{Deserialize, Serialize};

use super::spec::{
    CodesignBudget, SearcherKind, SearcherSpec, config_of, edit_config, state_of, to_value,
};
use super::{
    BestSoFar, Result, SearchError, SearchProgress, Searcher, SearcherState, check_dim,
    check_range, clip_to_box, uniform_point, validate_tell,
};

/// The RL searcher in the registry.
pub(crate) const SPEC: SearcherSpec = SearcherSpec {
    name: "rl",
    label: "RL",
    about: "deterministic policy gradient: an MLP proposer ascends a learned score model",
    default_config: || to_value(&RlConfig::default()),
    check_config: |c| config_of::<RlConfig>("rl", c).and_then(|c| c.validate()),
    build: |dim, seed, c| Ok(Box::new(RlSearcher::new(dim, seed, config_of("rl", c)?)?)),
    restore: |state| Ok(Box::new(RlSearcher::from_state(state_of("rl", state)?)?)),
    fit_codesign: |c, budget: CodesignBudget| {
        edit_config("rl", c, |c: &mut RlConfig| c.warmup = budget.per_iteration)
    },
};

/// Hyperparameters of [`RlSearcher`]; the defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlConfig {
    /// Units in each of the two hidden layers (64).
    pub hidden: usize,
    /// Adam learning rate of both networks (1e-3).
    pub learning_rate: f64,
    /// Standard deviation of the Gaussian exploration noise, in box units (0.1).
    pub exploration_noise: f64,
    /// Capacity of the replay (1000).
    pub replay_size: usize,
    /// Batch size of the updates (32).
    pub batch_size: usize,
    /// Dimension of the proposer's latent input (8).
    pub latent_dim: usize,
    /// Critic and proposer updates per told pair (1).
    pub updates_per_observation: usize,
    /// Uniform proposals until the replay holds this many pairs (32).
    pub warmup: usize,
}

impl Default for RlConfig {
    fn default() -> Self {
        RlConfig {
            hidden: 64,
            learning_rate: 1e-3,
            exploration_noise: 0.1,
            replay_size: 1000,
            batch_size: 32,
            latent_dim: 8,
            updates_per_observation: 1,
            warmup: 32,
        }
    }
}

impl RlConfig {
    fn validate(&self) -> Result<()> {
        if self.hidden == 0 || self.replay_size == 0 || self.batch_size == 0 || self.latent_dim == 0
        {
            return Err(SearchError::Config(
                "rl hidden, replay_size, batch_size and latent_dim must be at least 1".into(),
            ));
        }
        check_range("rl learning_rate", self.learning_rate, 0.0..=10.0)?;
        check_range("rl exploration_noise", self.exploration_noise, 0.0..=10.0)?;
        Ok(())
    }
}

/// A network's weights and its Adam state, as plain numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetState {
    /// The flat parameter buffer (layout of [`Mlp::param_slots`]).
    pub params: Vec<f32>,
    /// Adam's steps taken.
    pub t: u64,
    /// Adam's first moments.
    pub m: Vec<f32>,
    /// Adam's second moments.
    pub v: Vec<f32>,
}

/// One of the searcher's two networks with its optimiser and scratch.
#[derive(Debug, Clone)]
struct Net {
    mlp: Mlp,
    adam: Adam,
    cache: MlpCache,
    grads: Vec<f32>,
}

impl Net {
    /// A ReLU MLP of the given widths (no batch renormalisation), weights from `rng`.
    fn new(widths: &[usize], lr: f64, rng: &mut ChaCha8Rng) -> Self {
        let mlp = Mlp::new(spec(widths), BrnConfig::default(), rng);
        let n = mlp.params().len();
        Net {
            mlp,
            adam: Adam::new(adam_config(lr), n),
            cache: MlpCache::default(),
            grads: vec![0.0; n],
        }
    }

    fn state(&self) -> NetState {
        NetState {
            params: self.mlp.params().to_vec(),
            t: self.adam.t,
            m: self.adam.m.clone(),
            v: self.adam.v.clone(),
        }
    }

    fn from_state(s: &NetState, widths: &[usize], lr: f64, what: &str) -> Result<Self> {
        // The initial weights are overwritten; any generator will do.
        let mut net = Net::new(widths, lr, &mut ChaCha8Rng::seed_from_u64(0));
        let n = net.mlp.params().len();
        if s.params.len() != n || s.m.len() != n || s.v.len() != n {
            return Err(SearchError::State(format!(
                "the RL searcher's {what} network has {n} parameters for widths {widths:?}, \
                 but its state holds {} weights and {} / {} Adam moments",
                s.params.len(),
                s.m.len(),
                s.v.len()
            )));
        }
        net.mlp.params_mut().copy_from_slice(&s.params);
        net.adam.t = s.t;
        net.adam.m.clone_from(&s.m);
        net.adam.v.clone_from(&s.v);
        Ok(net)
    }

    /// Forward over `rows` rows; `train` keeps what a parameter-gradient backward needs.
    fn forward(&mut self, x: &[f32], rows: usize, train: bool) -> &[f32] {
        let mode = if train { Mode::Train } else { Mode::Eval };
        self.mlp.forward(x, rows, mode, &mut self.cache, 1);
        self.cache.output()
    }

    /// Backward of a training forward from `d_out`, then one Adam step.
    fn step(&mut self, d_out: &[f32]) {
        self.grads.fill(0.0);
        self.mlp
            .backward(&mut self.cache, d_out, Some(&mut self.grads), None, 1);
        self.adam.step(self.mlp.params_mut(), &self.grads);
    }

    /// Gradient with respect to the input of the last (evaluation) forward.
    fn input_gradient(&mut self, d_out: &[f32], rows: usize) -> Vec<f32> {
        let mut d_in = vec![0f32; rows * self.mlp.spec().input];
        self.mlp
            .backward(&mut self.cache, d_out, None, Some(&mut d_in), 1);
        d_in
    }
}

fn spec(widths: &[usize]) -> MlpSpec {
    MlpSpec {
        input: widths[0],
        hidden: widths[1..widths.len() - 1].to_vec(),
        output: widths[widths.len() - 1],
        batch_norm: false,
    }
}

/// Adam with β = (0.9, 0.999), ε = 1e-8 at learning rate `lr`.
fn adam_config(lr: f64) -> AdamConfig {
    AdamConfig {
        lr: lr as f32,
        ..AdamConfig::default()
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The serialisable state of an [`RlSearcher`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RlState {
    config: RlConfig,
    dim: usize,
    rng: ChaCha8Rng,
    /// Replay of told pairs, oldest overwritten first once full.
    replay: Vec<(Vec<f64>, f64)>,
    /// Next slot to overwrite once the replay is full.
    replay_next: usize,
    actor: NetState,
    critic: NetState,
    best: BestSoFar,
}

/// Deterministic-policy-gradient morphology searcher (see the module docs).
///
#[derive(Debug, Clone)]
pub struct RlSearcher {
    config: RlConfig,
    dim: usize,
    rng: ChaCha8Rng,
    replay: Vec<(Vec<f64>, f64)>,
    replay_next: usize,
    actor: Net,
    critic: Net,
    best: BestSoFar,
}

impl RlSearcher {
    /// A searcher over `[0, 1]^dim` with the given seed and hyperparameters.
    pub fn new(dim: usize, seed: u64, config: RlConfig) -> Result<Self> {
        check_dim(dim)?;
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actor = Net::new(&actor_widths(&config, dim), config.learning_rate, &mut rng);
        let critic = Net::new(&critic_widths(&config, dim), config.learning_rate, &mut rng);
        Ok(RlSearcher {
            config,
            dim,
            rng,
            replay: Vec::new(),
            replay_next: 0,
            actor,
            critic,
            best: BestSoFar::default(),
        })
    }

    /// Restores a searcher from its state.
    pub fn from_state(s: RlState) -> Result<Self> {
        check_dim(s.dim)?;
        s.config.validate()?;
        if s.replay.iter().any(|(x, _)| x.len() != s.dim) || s.replay.len() > s.config.replay_size {
            return Err(SearchError::State(
                "RL replay does not match the dimension or capacity".into(),
            ));
        }
        let lr = s.config.learning_rate;
        let actor = Net::from_state(&s.actor, &actor_widths(&s.config, s.dim), lr, "proposer")?;
        let critic = Net::from_state(&s.critic, &critic_widths(&s.config, s.dim), lr, "score")?;
        Ok(RlSearcher {
            config: s.config,
            dim: s.dim,
            rng: s.rng,
            replay: s.replay,
            replay_next: s.replay_next,
            actor,
            critic,
            best: s.best,
        })
    }

    /// Number of pairs in the replay.
    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// `rows × cols` standard normal samples from the searcher's RNG.
    fn normal(&mut self, rows: usize, cols: usize) -> Vec<f32> {
        (0..rows * cols)
            .map(|_| StandardNormal.sample(&mut self.rng))
            .collect()
    }

    /// Proposer output `π_θ(z)` in `[0, 1]^d` for `rows` latents.
    fn propose(&mut self, z: &[f32], rows: usize, train: bool) -> Vec<f32> {
        self.actor
            .forward(z, rows, train)
            .iter()
            .map(|&u| sigmoid(u))
            .collect()
    }

    /// One critic step and one proposer step on a replay batch.
    fn update(&mut self) {
        let b = self.config.batch_size;
        let n = self.replay.len();
        let (mean, std) = {
            let mean = self.replay.iter().map(|(_, s)| s).sum::<f64>() / n as f64;
            let var = self
                .replay
                .iter()
                .map(|(_, s)| (s - mean).powi(2))
                .sum::<f64>()
                / n as f64;
            (mean, if var.sqrt() > 1e-12 { var.sqrt() } else { 1.0 })
        };
        let mut xs = Vec::with_capacity(b * self.dim);
        let mut ys = Vec::with_capacity(b);
        for _ in 0..b {
            let (x, s) = &self.replay[self.rng.random_range(0..n)];
            // The score model sees points centred to [−1, 1].
            xs.extend(x.iter().map(|&v| 2.0 * v as f32 - 1.0));
            ys.push(((s - mean) / std) as f32);
        }

        // Score model: regress the standardised scores (mean squared error).
        let q = self.critic.forward(&xs, b, true);
        let d_q: Vec<f32> = q
            .iter()
            .zip(&ys)
            .map(|(q, y)| 2.0 * (q - y) / b as f32)
            .collect();
        self.critic.step(&d_q);

        // Proposer: ascend the score model (deterministic policy gradient),
        // loss −mean Q(2 σ(u) − 1) over a batch of latents u = π_θ(z).
        let z = self.normal(b, self.config.latent_dim);
        let x = self.propose(&z, b, true);
        let centred: Vec<f32> = x.iter().map(|&v| 2.0 * v - 1.0).collect();
        self.critic.forward(&centred, b, false);
        let d_x = self.critic.input_gradient(&vec![-1.0 / b as f32; b], b);
        let d_u: Vec<f32> = d_x
            .iter()
            .zip(&x)
            .map(|(g, s)| g * 2.0 * s * (1.0 - s))
            .collect();
        self.actor.step(&d_u);
    }
}

fn actor_widths(c: &RlConfig, dim: usize) -> Vec<usize> {
    vec![c.latent_dim, c.hidden, c.hidden, dim]
}

fn critic_widths(c: &RlConfig, dim: usize) -> Vec<usize> {
    vec![dim, c.hidden, c.hidden, 1]
}

impl Searcher for RlSearcher {
    fn ask(&mut self, n: usize) -> Result<Vec<Vec<f64>>> {
        if self.replay.len() < self.config.warmup.max(1) {
            return Ok((0..n)
                .map(|_| uniform_point(&mut self.rng, self.dim))
                .collect());
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let z = self.normal(n, self.config.latent_dim);
        let means = self.propose(&z, n, false);
        let sd = self.config.exploration_noise;
        Ok(means
            .chunks(self.dim)
            .map(|row| {
                let mut x: Vec<f64> = row
                    .iter()
                    .map(|&m| {
                        let eps: f64 = StandardNormal.sample(&mut self.rng);
                        f64::from(m) + sd * eps
                    })
                    .collect();
                clip_to_box(&mut x);
                x
            })
            .collect())
    }

    fn tell(&mut self, candidates: &[Vec<f64>], scores: &[f64]) -> Result<()> {
        validate_tell(self.dim, candidates, scores)?;
        self.best.update(candidates, scores);
        for (x, &s) in candidates.iter().zip(scores) {
            if self.replay.len() < self.config.replay_size {
                self.replay.push((x.clone(), s));
            } else {
                self.replay[self.replay_next] = (x.clone(), s);
                self.replay_next = (self.replay_next + 1) % self.config.replay_size;
            }
        }
        if self.replay.len() >= self.config.warmup.max(1) {
            for _ in 0..candidates.len() * self.config.updates_per_observation {
                self.update();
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
        Some(SearchProgress::new(
            self.actor.adam.t as usize,
            "proposer updates",
        ))
    }

    fn name(&self) -> &'static str {
        "rl"
    }

    fn state(&self) -> Result<SearcherState> {
        SearcherState::new(
            SearcherKind::of(&SPEC),
            &RlState {
                config: self.config.clone(),
                dim: self.dim,
                rng: self.rng.clone(),
                replay: self.replay.clone(),
                replay_next: self.replay_next,
                actor: self.actor.state(),
                critic: self.critic.state(),
                best: self.best.clone(),
            },
        )
    }
}
