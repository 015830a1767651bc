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
//! Networks run on candle's CPU device. candle's own random number generator
//! cannot be seeded, so the weights are initialised (PyTorch's default
//! `U(−1/√fan_in, 1/√fan_in)`) from the searcher's seeded [`ChaCha8Rng`], and
//! Adam is implemented here over candle [`Var`]s so that its moments, like
//! the weights, are part of the serialisable [`RlState`].

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::Linear;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::{
    BestSoFar, Result, SearchError, SearchProgress, Searcher, SearcherState, check_dim,
    check_range, clip_to_box, uniform_point, validate_tell,
};

/// Hyperparameters of [`RlSearcher`]; the defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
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

/// A tensor as plain numbers (f32 values stored exactly as f64).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorState {
    /// Shape of the tensor.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f64>,
}

impl TensorState {
    fn of(t: &Tensor) -> Result<Self> {
        Ok(TensorState {
            shape: t.dims().to_vec(),
            data: t
                .flatten_all()?
                .to_vec1::<f32>()?
                .into_iter()
                .map(f64::from)
                .collect(),
        })
    }

    fn tensor(&self) -> Result<Tensor> {
        let n: usize = self.shape.iter().product();
        if n != self.data.len() {
            return Err(SearchError::State(format!(
                "tensor of shape {:?} holds {} values",
                self.shape,
                self.data.len()
            )));
        }
        let data: Vec<f32> = self.data.iter().map(|&v| v as f32).collect();
        Ok(Tensor::from_vec(data, self.shape.as_slice(), &Device::Cpu)?)
    }
}

/// A multilayer perceptron: ReLU between layers, linear output.
///
/// Not `Clone`: candle variables share storage, so a clone would train the
/// original's weights.
#[derive(Debug)]
struct Mlp {
    /// Weight `(out, in)` and bias `(out)` of every layer.
    layers: Vec<(Var, Var)>,
}

impl Mlp {
    /// Layers of the given widths, initialised `U(−1/√fan_in, 1/√fan_in)` from `rng`.
    fn new(widths: &[usize], rng: &mut ChaCha8Rng) -> Result<Self> {
        let mut layers = Vec::new();
        for w in widths.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f64).sqrt();
            let mut uniform = |n: usize| -> Vec<f32> {
                (0..n)
                    .map(|_| (rng.random_range(-bound..bound)) as f32)
                    .collect()
            };
            let weight =
                Tensor::from_vec(uniform(fan_in * fan_out), (fan_out, fan_in), &Device::Cpu)?;
            let bias = Tensor::from_vec(uniform(fan_out), fan_out, &Device::Cpu)?;
            layers.push((Var::from_tensor(&weight)?, Var::from_tensor(&bias)?));
        }
        Ok(Mlp { layers })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let layer = Linear::new(w.as_tensor().clone(), Some(b.as_tensor().clone()));
            h = layer.forward(&h)?;
            if i + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    fn state(&self) -> Result<Vec<TensorState>> {
        self.vars()
            .iter()
            .map(|v| TensorState::of(v.as_tensor()))
            .collect()
    }

    fn from_state(params: &[TensorState], widths: &[usize]) -> Result<Self> {
        if params.len() != 2 * (widths.len() - 1) {
            return Err(SearchError::State(format!(
                "network has {} tensors, expected {}",
                params.len(),
                2 * (widths.len() - 1)
            )));
        }
        let mut layers = Vec::new();
        for (k, w) in widths.windows(2).enumerate() {
            let weight = params[2 * k].tensor()?;
            let bias = params[2 * k + 1].tensor()?;
            if weight.dims() != [w[1], w[0]] || bias.dims() != [w[1]] {
                return Err(SearchError::State(format!(
                    "layer {k} has shapes {:?} and {:?}, expected [{}, {}] and [{}]",
                    weight.dims(),
                    bias.dims(),
                    w[1],
                    w[0],
                    w[1]
                )));
            }
            layers.push((Var::from_tensor(&weight)?, Var::from_tensor(&bias)?));
        }
        Ok(Mlp { layers })
    }
}

/// Adam (Kingma & Ba 2015) over candle variables, with serialisable moments.
#[derive(Debug)]
struct Adam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
    lr: f64,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const ADAM_EPS: f64 = 1e-8;

impl Adam {
    fn new(vars: Vec<Var>, lr: f64) -> Result<Self> {
        let zeros = |v: &Var| Tensor::zeros(v.dims(), DType::F32, &Device::Cpu);
        let m = vars.iter().map(zeros).collect::<candle_core::Result<_>>()?;
        let v = vars.iter().map(zeros).collect::<candle_core::Result<_>>()?;
        Ok(Adam {
            vars,
            m,
            v,
            t: 0,
            lr,
        })
    }

    /// One step on the gradients of `loss` (variables without a gradient are left alone).
    fn step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.t += 1;
        let t = self.t as i32;
        let step = self.lr / (1.0 - BETA1.powi(t));
        let v_scale = 1.0 / (1.0 - BETA2.powi(t));
        for ((var, m), v) in self.vars.iter().zip(&mut self.m).zip(&mut self.v) {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            *m = ((&*m * BETA1)? + (g * (1.0 - BETA1))?)?;
            *v = ((&*v * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?;
            let denom = ((&*v * v_scale)?.sqrt()? + ADAM_EPS)?;
            let update = ((&*m * step)? / denom)?;
            var.set(&(var.as_tensor() - update)?)?;
        }
        Ok(())
    }

    fn state(&self) -> Result<AdamState> {
        Ok(AdamState {
            t: self.t,
            m: self.m.iter().map(TensorState::of).collect::<Result<_>>()?,
            v: self.v.iter().map(TensorState::of).collect::<Result<_>>()?,
        })
    }

    fn from_state(vars: Vec<Var>, lr: f64, s: &AdamState) -> Result<Self> {
        if s.m.len() != vars.len() || s.v.len() != vars.len() {
            return Err(SearchError::State(
                "Adam state does not match the network".into(),
            ));
        }
        let m =
            s.m.iter()
                .map(TensorState::tensor)
                .collect::<Result<Vec<_>>>()?;
        let v =
            s.v.iter()
                .map(TensorState::tensor)
                .collect::<Result<Vec<_>>>()?;
        for ((var, m), v) in vars.iter().zip(&m).zip(&v) {
            if m.dims() != var.dims() || v.dims() != var.dims() {
                return Err(SearchError::State(
                    "Adam moment shapes do not match the network".into(),
                ));
            }
        }
        Ok(Adam {
            vars,
            m,
            v,
            t: s.t,
            lr,
        })
    }
}

/// Adam's step count and moments, as plain numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// Steps taken.
    pub t: u64,
    /// First moments, one per parameter tensor.
    pub m: Vec<TensorState>,
    /// Second moments, one per parameter tensor.
    pub v: Vec<TensorState>,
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
    actor: Vec<TensorState>,
    critic: Vec<TensorState>,
    actor_adam: AdamState,
    critic_adam: AdamState,
    best: BestSoFar,
}

/// Deterministic-policy-gradient morphology searcher (see the module docs).
///
/// Not `Clone` (its candle variables share storage); copy it through
/// [`Searcher::state`] and [`SearcherState::restore`] instead.
#[derive(Debug)]
pub struct RlSearcher {
    config: RlConfig,
    dim: usize,
    rng: ChaCha8Rng,
    replay: Vec<(Vec<f64>, f64)>,
    replay_next: usize,
    actor: Mlp,
    critic: Mlp,
    actor_adam: Adam,
    critic_adam: Adam,
    best: BestSoFar,
}

impl RlSearcher {
    /// A searcher over `[0, 1]^dim` with the given seed and hyperparameters.
    pub fn new(dim: usize, seed: u64, config: RlConfig) -> Result<Self> {
        check_dim(dim)?;
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actor = Mlp::new(&actor_widths(&config, dim), &mut rng)?;
        let critic = Mlp::new(&critic_widths(&config, dim), &mut rng)?;
        let actor_adam = Adam::new(actor.vars(), config.learning_rate)?;
        let critic_adam = Adam::new(critic.vars(), config.learning_rate)?;
        Ok(RlSearcher {
            config,
            dim,
            rng,
            replay: Vec::new(),
            replay_next: 0,
            actor,
            critic,
            actor_adam,
            critic_adam,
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
        let actor = Mlp::from_state(&s.actor, &actor_widths(&s.config, s.dim))?;
        let critic = Mlp::from_state(&s.critic, &critic_widths(&s.config, s.dim))?;
        let actor_adam = Adam::from_state(actor.vars(), s.config.learning_rate, &s.actor_adam)?;
        let critic_adam = Adam::from_state(critic.vars(), s.config.learning_rate, &s.critic_adam)?;
        Ok(RlSearcher {
            config: s.config,
            dim: s.dim,
            rng: s.rng,
            replay: s.replay,
            replay_next: s.replay_next,
            actor,
            critic,
            actor_adam,
            critic_adam,
            best: s.best,
        })
    }

    /// Number of pairs in the replay.
    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// A `(rows, cols)` tensor of standard normal samples from the searcher's RNG.
    fn normal_tensor(&mut self, rows: usize, cols: usize) -> Result<Tensor> {
        let data: Vec<f32> = (0..rows * cols)
            .map(|_| StandardNormal.sample(&mut self.rng))
            .collect();
        Ok(Tensor::from_vec(data, (rows, cols), &Device::Cpu)?)
    }

    /// Proposer output `π_θ(z)` in `[0, 1]^d` for a batch of latents.
    fn propose(&self, z: &Tensor) -> Result<Tensor> {
        Ok(candle_nn::ops::sigmoid(&self.actor.forward(z)?)?)
    }

    /// Score model `Q_φ(x)` for a batch of points in `[0, 1]^d` (centred to `[−1, 1]`).
    fn score_model(&self, x: &Tensor) -> Result<Tensor> {
        self.critic.forward(&x.affine(2.0, -1.0)?)
    }

    /// One critic step and one proposer step on a replay batch.
    fn update(&mut self) -> Result<()> {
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
            xs.extend(x.iter().map(|&v| v as f32));
            ys.push(((s - mean) / std) as f32);
        }
        let x = Tensor::from_vec(xs, (b, self.dim), &Device::Cpu)?;
        let y = Tensor::from_vec(ys, (b, 1), &Device::Cpu)?;

        // Score model: regress the standardised scores.
        let critic_loss = (self.score_model(&x)? - y)?.sqr()?.mean_all()?;
        self.critic_adam.step(&critic_loss)?;

        // Proposer: ascend the score model (deterministic policy gradient).
        let z = self.normal_tensor(b, self.config.latent_dim)?;
        let actor_loss = self.score_model(&self.propose(&z)?)?.mean_all()?.neg()?;
        self.actor_adam.step(&actor_loss)?;
        Ok(())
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
        let z = self.normal_tensor(n, self.config.latent_dim)?;
        let means = self.propose(&z)?.to_vec2::<f32>()?;
        let sd = self.config.exploration_noise;
        Ok(means
            .into_iter()
            .map(|row| {
                let mut x: Vec<f64> = row
                    .into_iter()
                    .map(|m| {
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
                self.update()?;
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
            self.actor_adam.t as usize,
            "proposer updates",
        ))
    }

    fn name(&self) -> &'static str {
        "rl"
    }

    fn state(&self) -> Result<SearcherState> {
        Ok(SearcherState::Rl(Box::new(RlState {
            config: self.config.clone(),
            dim: self.dim,
            rng: self.rng.clone(),
            replay: self.replay.clone(),
            replay_next: self.replay_next,
            actor: self.actor.state()?,
            critic: self.critic.state()?,
            actor_adam: self.actor_adam.state()?,
            critic_adam: self.critic_adam.state()?,
            best: self.best.clone(),
        })))
    }
}
