//! The PPO agent: a tanh-squashed Gaussian actor, a value network, their
//! Adam optimisers, the observation normaliser, and the update on one
//! rollout, top to bottom (as CleanRL's `ppo_continuous_action.py`).
//!
//! # The update
//! For `n_epochs` passes over the rollout in shuffled minibatches of
//! `batch_size`, with `r = π(u|s) / π_old(u|s)` and the minibatch's
//! advantages `Â` (normalised when `normalize_advantage`):
//! - [`policy_loss`]: `−E[min(r Â, clip(r, 1 − ε, 1 + ε) Â)]`;
//! - [`value_loss`]: `E[(V(s) − R)²]` (with `clip_range_vf`, the larger of
//!   that and the loss of the prediction clipped around the rollout's);
//! - [`entropy_loss`]: `E[log π(a|s)]`, minus the entropy estimate (a
//!   squashed Gaussian has no closed form: SB3 uses the same estimate);
//! - loss = policy + `ent_coef` · entropy + `vf_coef` · value; the global
//!   gradient norm clipped to `max_grad_norm`; one Adam step per network.
//!
//! A pass stops early once a minibatch's approximate KL
//! `E[(r − 1) − log r]` exceeds `1.5 · target_kl` (SB3's rule, checked
//! before that minibatch's step). During the value warm-up only the value
//! loss is minimised and the actor stays as it is.
//!
//! The actor outputs `2·A` values per row, the means `μ` and `log σ`
//! (clipped to [−20, 2]), as the SAC/CrossQ actor does, and acts with
//! `a = tanh(u)`, `u ~ N(μ, σ²)`; the rollout keeps `u`, so that the
//! ratio needs only the Gaussian densities (the tanh Jacobian cancels).

use candle_core::{D, Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::ppo::config::PpoConfig;
use crate::algorithm::ppo::nets::{Adam, Net, to_host};
use crate::algorithm::ppo::normalize::ObsNormalizer;
use crate::algorithm::ppo::rollout::{Rollout, explained_variance};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::nn::squash::{LOG_STD_MAX, LOG_STD_MIN, log1m_tanh2};

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_7;

/// What one update on a rollout reports (means over its minibatches).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PpoMetrics {
    /// Clipped surrogate loss.
    pub policy_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Entropy loss (minus the entropy estimate).
    pub entropy_loss: f64,
    /// Approximate KL between the rollout's policy and the updated one.
    pub approx_kl: f64,
    /// Share of samples whose ratio was clipped.
    pub clip_fraction: f64,
    /// Explained variance of the rollout's values for its returns.
    pub explained_variance: f64,
    /// Mean σ of the actor on the last minibatch.
    pub std: f64,
    /// The last minibatch's total loss.
    pub loss: f64,
    /// Gradient steps taken.
    pub minibatches: u64,
    /// Whether the KL limit stopped the epochs early.
    pub stopped_early: bool,
}

/// Actions sampled for a batch of observations.
#[derive(Clone, Debug, Default)]
pub struct Sampled {
    /// Actions in env units (rows × A).
    pub actions: Vec<f32>,
    /// The Gaussian samples `u` (rows × A).
    pub pre_tanh: Vec<f32>,
    /// Their Gaussian log-probabilities (rows).
    pub log_prob: Vec<f32>,
}

/// The PPO agent (see the module docs).
pub struct PpoAgent {
    pub(crate) config: PpoConfig,
    device: Device,
    obs_dim: usize,
    act_dim: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    pub(crate) actor: Net,
    pub(crate) value: Net,
    pub(crate) actor_opt: Adam,
    pub(crate) value_opt: Adam,
    /// The observation normaliser (part of the policy: the actor sees its output).
    pub obs_norm: ObsNormalizer,
    /// The generator of the action noise and the minibatch order.
    pub(crate) rng: ChaCha8Rng,
    pub(crate) n_updates: u64,
    pub(crate) task: Option<TaskRecord>,
}

/// `log N(u; μ, σ²)` summed over the action components (one per row).
fn gaussian_log_prob(mean: &Tensor, log_std: &Tensor, u: &Tensor) -> Result<Tensor> {
    let z = ((u - mean)? / log_std.exp()?)?;
    let per = ((z.sqr()? * -0.5)? - log_std)?.affine(1.0, -HALF_LOG_2PI)?;
    Ok(per.sum(D::Minus1)?)
}

/// The clipped surrogate objective, as a loss.
fn policy_loss(ratio: &Tensor, advantages: &Tensor, clip_range: f64) -> Result<Tensor> {
    let unclipped = (ratio * advantages)?;
    let clipped = (ratio.clamp(1.0 - clip_range, 1.0 + clip_range)? * advantages)?;
    Ok(unclipped.minimum(&clipped)?.mean_all()?.neg()?)
}

/// Mean squared error of the values, optionally clipped around the
/// rollout's values (`old_values`).
fn value_loss(
    values: &Tensor,
    returns: &Tensor,
    old_values: &Tensor,
    clip_range_vf: Option<f64>,
) -> Result<Tensor> {
    let plain = (values - returns)?.sqr()?;
    let Some(c) = clip_range_vf else {
        return Ok(plain.mean_all()?);
    };
    let clipped = (old_values + (values - old_values)?.clamp(-c, c)?)?;
    let clipped = (clipped - returns)?.sqr()?;
    Ok(plain.maximum(&clipped)?.mean_all()?)
}

/// Minus the entropy estimate `−E[log π(a|s)]` of the squashed policy.
fn entropy_loss(log_prob_squashed: &Tensor) -> Result<Tensor> {
    Ok(log_prob_squashed.mean_all()?)
}

/// Mean and standard deviation (unbiased, as torch's) of `x`.
fn mean_std(x: &[f32]) -> (f32, f32) {
    let n = x.len() as f64;
    let m = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = x.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m as f32, var.sqrt() as f32)
}

impl PpoAgent {
    /// A fresh agent for observations of `obs_dim` and actions in
    /// `[low, high]`, its weights drawn from `config.seed`.
    pub fn new(config: PpoConfig, obs_dim: usize, low: Vec<f32>, high: Vec<f32>) -> Result<Self> {
        config.validate("ppo")?;
        if low.len() != high.len() || low.is_empty() || obs_dim == 0 {
            return Err(AgentError::Other(format!(
                "PPO needs a non-empty observation and action space (got {obs_dim} observations, \
                 {} lower and {} upper action bounds)",
                low.len(),
                high.len()
            )));
        }
        let device = config.device.device("ppo.device")?;
        let act_dim = low.len();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut head_bias = vec![0f32; 2 * act_dim];
        head_bias[act_dim..].fill(config.log_std_init);
        let actor = Net::new(
            obs_dim,
            &config.actor_hidden,
            2 * act_dim,
            config.activation,
            0.01,
            &head_bias,
            &device,
            &mut rng,
        )?;
        let value = Net::new(
            obs_dim,
            &config.value_hidden,
            1,
            config.activation,
            1.0,
            &[],
            &device,
            &mut rng,
        )?;
        Ok(Self {
            actor_opt: Adam::new(&actor)?,
            value_opt: Adam::new(&value)?,
            obs_norm: ObsNormalizer::new(obs_dim, config.normalize_observations),
            rng,
            n_updates: 0,
            task: None,
            config,
            device,
            obs_dim,
            act_dim,
            low,
            high,
            actor,
            value,
        })
    }

    /// The settings.
    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Lower action bounds.
    pub fn action_low(&self) -> &[f32] {
        &self.low
    }

    /// Upper action bounds.
    pub fn action_high(&self) -> &[f32] {
        &self.high
    }

    /// Gradient steps taken.
    pub fn n_updates(&self) -> u64 {
        self.n_updates
    }

    /// The task it is trained on, where recorded.
    pub fn task(&self) -> Option<&TaskRecord> {
        self.task.as_ref()
    }

    /// Records the task it is trained on.
    pub fn set_task(&mut self, task: Option<TaskRecord>) {
        self.task = task;
    }

    /// The actor network.
    pub fn actor(&self) -> &Net {
        &self.actor
    }

    /// The value network.
    pub fn value_net(&self) -> &Net {
        &self.value
    }

    /// Every parameter of both networks, as (name, values), actor first:
    /// what a comparison of two runs looks at.
    pub fn parameters(&self) -> Result<Vec<(String, Vec<f32>)>> {
        let mut out = Vec::new();
        for (net, p) in [("actor", &self.actor), ("value", &self.value)] {
            for param in &p.params {
                out.push((format!("{net}.{}", param.name), param.values()?));
            }
        }
        Ok(out)
    }

    fn tensor(&self, data: Vec<f32>, rows: usize, cols: usize) -> Result<Tensor> {
        Ok(Tensor::from_vec(data, (rows, cols), &self.device)?)
    }

    fn check_obs(&self, obs: &[f32], n: usize) -> Result<()> {
        if obs.len() != n * self.obs_dim {
            return Err(AgentError::Shape {
                what: format!("observations for {n} rows"),
                expected: n * self.obs_dim,
                got: obs.len(),
            });
        }
        Ok(())
    }

    /// The actor's raw outputs (rows × 2A) for normalised observations.
    fn actor_out(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.check_obs(obs, n)?;
        let x = self.tensor(obs.to_vec(), n, self.obs_dim)?;
        to_host(&self.actor.forward(&x)?)
    }

    /// `tanh(u)` in [−1, 1] scaled to the action bounds.
    fn to_env_units(&self, squashed: &mut [f32]) {
        let a = self.act_dim;
        for (i, v) in squashed.iter_mut().enumerate() {
            let (lo, hi) = (self.low[i % a], self.high[i % a]);
            *v = lo + 0.5 * (v.clamp(-1.0, 1.0) + 1.0) * (hi - lo);
        }
    }

    /// Samples actions for `n` normalised observations.
    pub fn act(&mut self, obs: &[f32], n: usize) -> Result<Sampled> {
        let out = self.actor_out(obs, n)?;
        let a = self.act_dim;
        let mut s = Sampled {
            actions: vec![0.0; n * a],
            pre_tanh: vec![0.0; n * a],
            log_prob: vec![0.0; n],
        };
        for r in 0..n {
            let (mean, log_std) = out[r * 2 * a..(r + 1) * 2 * a].split_at(a);
            let mut lp = 0.0f64;
            for j in 0..a {
                let ls = log_std[j].clamp(LOG_STD_MIN, LOG_STD_MAX);
                let e: f32 = StandardNormal.sample(&mut self.rng);
                let u = mean[j] + ls.exp() * e;
                s.pre_tanh[r * a + j] = u;
                s.actions[r * a + j] = u.tanh();
                lp += -0.5 * (e as f64).powi(2) - ls as f64 - HALF_LOG_2PI;
            }
            s.log_prob[r] = lp as f32;
        }
        self.to_env_units(&mut s.actions);
        Ok(s)
    }

    /// The deterministic actions `tanh(μ)` in env units for `n` normalised observations.
    pub fn act_deterministic(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let out = self.actor_out(obs, n)?;
        let a = self.act_dim;
        let mut actions: Vec<f32> = (0..n * a)
            .map(|k| out[(k / a) * 2 * a + k % a].tanh())
            .collect();
        self.to_env_units(&mut actions);
        Ok(actions)
    }

    /// Value estimates of `n` normalised observations.
    pub fn values(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.check_obs(obs, n)?;
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = self.tensor(obs.to_vec(), n, self.obs_dim)?;
        to_host(&self.value.forward(&x)?)
    }

    /// The update on one rollout whose advantages and returns are computed
    /// (see the module docs); `actor_frozen` trains only the value network.
    pub fn update(&mut self, rollout: &Rollout, actor_frozen: bool) -> Result<PpoMetrics> {
        let (n, od, a) = (rollout.len(), self.obs_dim, self.act_dim);
        let c = self.config.clone();
        let mut sums = [0f64; 5];
        let mut m = PpoMetrics::default();
        let mut order: Vec<usize> = (0..n).collect();
        'epochs: for _ in 0..c.n_epochs {
            order.shuffle(&mut self.rng);
            for rows in order.chunks(c.batch_size) {
                let b = rows.len();
                let pick = |src: &[f32], w: usize| -> Vec<f32> {
                    rows.iter()
                        .flat_map(|&r| src[r * w..(r + 1) * w].iter().copied())
                        .collect()
                };
                let mut adv = pick(&rollout.advantages, 1);
                if c.normalize_advantage && b > 1 {
                    let (mu, sd) = mean_std(&adv);
                    adv.iter_mut().for_each(|x| *x = (*x - mu) / (sd + 1e-8));
                }
                let u_host = pick(&rollout.pre_tanh, a);
                let log_det: Vec<f32> = u_host
                    .chunks_exact(a)
                    .map(|u| u.iter().map(|&x| log1m_tanh2(x)).sum())
                    .collect();
                let obs = self.tensor(pick(&rollout.obs, od), b, od)?;
                let u = self.tensor(u_host, b, a)?;
                let old_log_prob = self.tensor(pick(&rollout.log_prob, 1), b, 1)?.squeeze(1)?;
                let adv = self.tensor(adv, b, 1)?.squeeze(1)?;
                let returns = self.tensor(pick(&rollout.returns, 1), b, 1)?.squeeze(1)?;
                let old_values = self.tensor(pick(&rollout.values, 1), b, 1)?.squeeze(1)?;
                let log_det = self.tensor(log_det, b, 1)?.squeeze(1)?;

                let out = self.actor.forward(&obs)?;
                let mean = out.narrow(1, 0, a)?;
                let log_std = out
                    .narrow(1, a, a)?
                    .clamp(LOG_STD_MIN as f64, LOG_STD_MAX as f64)?;
                let log_prob = gaussian_log_prob(&mean, &log_std, &u)?;
                let log_ratio = (&log_prob - &old_log_prob)?;
                let ratio = log_ratio.exp()?;
                let values = self.value.forward(&obs)?.squeeze(1)?;

                let pg = policy_loss(&ratio, &adv, c.clip_range as f64)?;
                let vf = value_loss(
                    &values,
                    &returns,
                    &old_values,
                    c.clip_range_vf.map(f64::from),
                )?;
                let ent = entropy_loss(&(&log_prob - &log_det)?)?;
                let loss = if actor_frozen {
                    (&vf * c.vf_coef as f64)?
                } else {
                    ((&pg + (&ent * c.ent_coef as f64)?)? + (&vf * c.vf_coef as f64)?)?
                };

                let approx_kl = ((&ratio - 1.0)? - &log_ratio)?
                    .mean_all()?
                    .to_scalar::<f32>()? as f64;
                let clipped = (&ratio - 1.0)?.abs()?.gt(c.clip_range as f64)?;
                let clip_fraction = clipped
                    .to_dtype(candle_core::DType::F32)?
                    .mean_all()?
                    .to_scalar::<f32>()? as f64;
                if !actor_frozen
                    && let Some(kl) = c.target_kl
                    && approx_kl > 1.5 * kl as f64
                {
                    m.stopped_early = true;
                    break 'epochs;
                }
                let scalars = [&pg, &vf, &ent].map(|t| t.to_scalar::<f32>());
                for (s, v) in sums.iter_mut().zip(scalars) {
                    *s += v? as f64;
                }
                sums[3] += approx_kl;
                sums[4] += clip_fraction;
                m.loss = loss.to_scalar::<f32>()? as f64;
                m.std = log_std.exp()?.mean_all()?.to_scalar::<f32>()? as f64;
                self.step(&loss, actor_frozen, c.max_grad_norm as f64, c.lr as f64)?;
                m.minibatches += 1;
            }
        }
        let k = m.minibatches.max(1) as f64;
        m.policy_loss = sums[0] / k;
        m.value_loss = sums[1] / k;
        m.entropy_loss = sums[2] / k;
        m.approx_kl = sums[3] / k;
        m.clip_fraction = sums[4] / k;
        m.explained_variance = explained_variance(&rollout.values, &rollout.returns);
        Ok(m)
    }

    /// Backward pass, global gradient-norm clip, one Adam step per network.
    fn step(&mut self, loss: &Tensor, actor_frozen: bool, max_norm: f64, lr: f64) -> Result<()> {
        let grads = loss.backward()?;
        let of = |net: &Net| -> Result<Vec<Tensor>> {
            net.params
                .iter()
                .map(|p| match grads.get(p.var.as_tensor()) {
                    Some(g) => Ok(g.clone()),
                    None => Ok(p.var.as_tensor().zeros_like()?),
                })
                .collect()
        };
        let (mut ga, mut gv) = (of(&self.actor)?, of(&self.value)?);
        let mut sq = 0f64;
        for g in ga.iter().chain(&gv) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
        let norm = sq.sqrt();
        if norm > max_norm {
            let s = max_norm / (norm + 1e-6);
            for g in ga.iter_mut().chain(gv.iter_mut()) {
                *g = (&*g * s)?;
            }
        }
        if !actor_frozen {
            self.actor_opt.step(&self.actor, &ga, lr)?;
        }
        self.value_opt.step(&self.value, &gv, lr)?;
        self.n_updates += 1;
        Ok(())
    }

    /// A policy over raw observations (normalised by the agent's
    /// statistics, which it does not update): the mode of the actor when
    /// `deterministic`, else samples.
    pub fn policy(&mut self, deterministic: bool) -> PpoPolicy<'_> {
        PpoPolicy {
            agent: self,
            deterministic,
        }
    }
}

/// An agent acting on raw observations (see [`PpoAgent::policy`]).
pub struct PpoPolicy<'a> {
    agent: &'a mut PpoAgent,
    deterministic: bool,
}

impl robocraft_env::Policy for PpoPolicy<'_> {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        let clip = self.agent.config.clip_obs;
        let z = self.agent.obs_norm.normalize(obs, clip);
        let out = if self.deterministic {
            self.agent.act_deterministic(&z, n)
        } else {
            self.agent.act(&z, n).map(|s| s.actions)
        };
        out.map_err(|e| robocraft_env::EnvError::Policy(e.to_string()))
    }
}
