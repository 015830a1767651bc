//! The same networks and the same SAC / CrossQ update written with candle's
//! tensor operations and automatic differentiation.
//!
//! This is the reference the hand-written passes of `nn/mlp.rs` and
//! `algorithm/agent.rs` are tested against (same parameters, same batch, same
//! noise: same losses, gradients and statistics), and a device-generic
//! learner: it runs wherever candle does, including CUDA with the crate's
//! `cuda` feature. On the CPU it is several times slower than the fused
//! learner (see `robocraft bench learner`), which is why training uses the
//! latter.
//!
//! [`CandleAgent::from_agent`] copies an [`Agent`]'s complete state
//! (networks, statistics, Adam moments, α, counters and the noise
//! generator), so one update of each from the same state can be compared.
//! The gradients are candle's own; the optimiser step is the workspace's
//! one [`Adam`] on the flat parameters, so the reference checks the
//! gradients, not a second copy of the optimiser.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::agent::{Agent, UpdateMetrics};
use crate::algorithm::config::{AgentConfig, Algorithm};
use crate::algorithm::replay::Batch;
use crate::error::Result;
use crate::nn::adam::Adam;
use crate::nn::brn::BrnConfig;
use crate::nn::mlp::{Mlp, MlpSpec, Mode, TensorSlot};
use crate::nn::squash::{LOG_STD_MAX, LOG_STD_MIN};

/// A network whose parameters are candle [`Var`]s (see `nn/mlp.rs` for the layout).
pub struct CandleMlp {
    spec: MlpSpec,
    brn: BrnConfig,
    slots: Vec<TensorSlot>,
    vars: Vec<Var>,
    index: HashMap<String, usize>,
    stat_slots: Vec<TensorSlot>,
    stats: HashMap<String, Tensor>,
    bn_steps: u64,
}

fn tensor(data: &[f32], shape: &[usize], dev: &Device) -> Result<Tensor> {
    Ok(Tensor::from_slice(data, shape, dev)?)
}

fn flat(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?)
}

impl CandleMlp {
    /// Copies a network (parameters, statistics, BRN clock) onto `dev`.
    pub fn from_mlp(m: &Mlp, dev: &Device) -> Result<Self> {
        let slots = m.param_slots().to_vec();
        let vars = slots
            .iter()
            .map(|s| {
                Ok(Var::from_tensor(&tensor(
                    &m.params()[s.range()],
                    &s.shape,
                    dev,
                )?)?)
            })
            .collect::<Result<Vec<_>>>()?;
        let index = slots
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        let stat_slots = m.stat_slots().to_vec();
        let stats = stat_slots
            .iter()
            .map(|s| {
                Ok((
                    s.name.clone(),
                    tensor(&m.stats()[s.range()], &s.shape, dev)?,
                ))
            })
            .collect::<Result<HashMap<_, _>>>()?;
        Ok(Self {
            spec: m.spec().clone(),
            brn: m.brn_config().clone(),
            slots,
            vars,
            index,
            stat_slots,
            stats,
            bn_steps: m.bn_steps(),
        })
    }

    fn var(&self, name: &str) -> &Tensor {
        self.vars[self.index[name]].as_tensor()
    }

    /// The parameters, in [`Mlp::params`] order.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// Flat parameters in the layout of [`Mlp::params`].
    pub fn flat_params(&self) -> Result<Vec<f32>> {
        let mut out = Vec::new();
        for v in &self.vars {
            out.extend(flat(v.as_tensor())?);
        }
        Ok(out)
    }

    /// Flat gradients (zeros where a parameter got none) in the same layout.
    pub fn flat_grads(&self, grads: &GradStore) -> Result<Vec<f32>> {
        let mut out = Vec::new();
        for (v, s) in self.vars.iter().zip(&self.slots) {
            match grads.get(v.as_tensor()) {
                Some(g) => out.extend(flat(g)?),
                None => out.extend(std::iter::repeat_n(0.0, s.len())),
            }
        }
        Ok(out)
    }

    /// One step of the workspace's [`Adam`] on the gradients in `grads`
    /// (the flat parameters make a round trip through the host, which only
    /// the reference pays).
    pub fn adam_step(&self, adam: &mut Adam, grads: &GradStore) -> Result<()> {
        let mut params = self.flat_params()?;
        adam.step(&mut params, &self.flat_grads(grads)?);
        for (v, s) in self.vars.iter().zip(&self.slots) {
            v.set(&tensor(&params[s.range()], &s.shape, v.device())?)?;
        }
        Ok(())
    }

    /// Flat running statistics in the layout of [`Mlp::stats`].
    pub fn flat_stats(&self) -> Result<Vec<f32>> {
        let mut out = Vec::new();
        for s in &self.stat_slots {
            out.extend(flat(&self.stats[&s.name])?);
        }
        Ok(out)
    }

    fn brn_layer(
        &mut self,
        name: &str,
        x: &Tensor,
        mode: Mode,
        (r_max, d_max): (f32, f32),
    ) -> Result<Tensor> {
        let eps = self.brn.epsilon as f64;
        let scale = self.var(&format!("{name}.scale")).unsqueeze(0)?;
        let bias = self.var(&format!("{name}.bias")).unsqueeze(0)?;
        let (mk, vk) = (format!("{name}.mean"), format!("{name}.var"));
        let rmean = self.stats[&mk].unsqueeze(0)?;
        let rvar = self.stats[&vk].unsqueeze(0)?;
        let run_std = rvar.affine(1.0, eps)?.sqrt()?;
        match mode {
            Mode::Eval => Ok(x
                .broadcast_sub(&rmean)?
                .broadcast_div(&run_std)?
                .broadcast_mul(&scale)?
                .broadcast_add(&bias)?),
            Mode::Train => {
                let mu = x.mean_keepdim(0)?;
                let xc = x.broadcast_sub(&mu)?;
                let var = xc.sqr()?.mean_keepdim(0)?;
                let std = var.affine(1.0, eps)?.sqrt()?;
                let r = std
                    .detach()
                    .div(&run_std)?
                    .clamp(1.0 / r_max as f64, r_max as f64)?;
                let d = mu
                    .detach()
                    .sub(&rmean)?
                    .div(&run_std)?
                    .clamp(-d_max as f64, d_max as f64)?;
                let xhat = xc
                    .broadcast_div(&std)?
                    .broadcast_mul(&r)?
                    .broadcast_add(&d)?;
                let m = self.brn.momentum as f64;
                let new_mean =
                    (rmean.affine(m, 0.0)? + mu.detach().affine(1.0 - m, 0.0)?)?.squeeze(0)?;
                let new_var =
                    (rvar.affine(m, 0.0)? + var.detach().affine(1.0 - m, 0.0)?)?.squeeze(0)?;
                self.stats.insert(mk, new_mean);
                self.stats.insert(vk, new_var);
                Ok(xhat.broadcast_mul(&scale)?.broadcast_add(&bias)?)
            }
        }
    }

    /// Forward pass; `Mode::Train` uses batch statistics and advances the
    /// running statistics and the BRN clock.
    pub fn forward(&mut self, x: &Tensor, mode: Mode) -> Result<Tensor> {
        let limits = self.brn.limits(self.bn_steps);
        if mode == Mode::Train && self.spec.batch_norm {
            self.bn_steps += 1;
        }
        let mut h = x.clone();
        if self.spec.batch_norm {
            h = self.brn_layer("bn_in", &h, mode, limits)?;
        }
        for l in 0..self.spec.hidden.len() {
            h = h
                .matmul(self.var(&format!("fc{l}.weight")))?
                .broadcast_add(&self.var(&format!("fc{l}.bias")).unsqueeze(0)?)?
                .relu()?;
            if self.spec.batch_norm {
                h = self.brn_layer(&format!("bn{l}"), &h, mode, limits)?;
            }
        }
        Ok(h.matmul(self.var("head.weight"))?
            .broadcast_add(&self.var("head.bias").unsqueeze(0)?)?)
    }

    /// Polyak averaging towards `other` (target networks).
    fn soft_update_from(&mut self, other: &CandleMlp, tau: f64) -> Result<()> {
        for (t, s) in self.vars.iter().zip(&other.vars) {
            let new = (t.as_tensor().affine(1.0 - tau, 0.0)? + s.as_tensor().affine(tau, 0.0)?)?;
            t.set(&new)?;
        }
        self.stats = other.stats.clone();
        Ok(())
    }
}

/// The gradients of the latest update, flat in the networks' layouts.
#[derive(Clone, Debug, Default)]
pub struct CandleGrads {
    /// Actor gradients (when the update included an actor step).
    pub actor: Option<Vec<f32>>,
    /// Critic gradients.
    pub critics: [Vec<f32>; 2],
}

/// The SAC / CrossQ update in candle ops (see the module docs).
pub struct CandleAgent {
    config: AgentConfig,
    device: Device,
    act_dim: usize,
    actor: CandleMlp,
    critics: [CandleMlp; 2],
    targets: Option<[CandleMlp; 2]>,
    actor_opt: Adam,
    critic_opts: [Adam; 2],
    alpha_opt: Adam,
    log_alpha: f32,
    n_updates: u64,
    noise_rng: ChaCha8Rng,
    last_grads: CandleGrads,
}

impl CandleAgent {
    /// A copy of `agent`'s whole state on `device`.
    pub fn from_agent(agent: &Agent, device: &Device) -> Result<Self> {
        let s = agent.state();
        let critics = [
            CandleMlp::from_mlp(&agent.critics()[0], device)?,
            CandleMlp::from_mlp(&agent.critics()[1], device)?,
        ];
        let targets = match agent.targets() {
            Some([t0, t1]) => Some([
                CandleMlp::from_mlp(t0, device)?,
                CandleMlp::from_mlp(t1, device)?,
            ]),
            None => None,
        };
        Ok(Self {
            config: agent.config().clone(),
            device: device.clone(),
            act_dim: agent.act_dim(),
            actor: CandleMlp::from_mlp(agent.actor(), device)?,
            actor_opt: s.actor_opt.clone(),
            critic_opts: s.critic_opts.clone(),
            critics,
            targets,
            alpha_opt: s.alpha_opt.clone(),
            log_alpha: s.log_alpha,
            n_updates: s.n_updates,
            noise_rng: s.noise_rng.clone(),
            last_grads: CandleGrads::default(),
        })
    }

    /// The actor.
    pub fn actor(&self) -> &CandleMlp {
        &self.actor
    }

    /// The critics.
    pub fn critics(&self) -> &[CandleMlp; 2] {
        &self.critics
    }

    /// α.
    pub fn ent_coef(&self) -> f32 {
        self.log_alpha.exp()
    }

    /// Gradients of the latest update.
    pub fn last_grads(&self) -> &CandleGrads {
        &self.last_grads
    }

    fn noise(&mut self, n: usize, shape: (usize, usize)) -> Result<Tensor> {
        let v: Vec<f32> = (0..n)
            .map(|_| StandardNormal.sample(&mut self.noise_rng))
            .collect();
        Ok(Tensor::from_vec(v, shape, &self.device)?)
    }

    /// Squashed-Gaussian sample and log-probability from actor output `raw`.
    fn sample(&self, raw: &Tensor, eps: &Tensor) -> Result<(Tensor, Tensor)> {
        let a = self.act_dim;
        let mean = raw.narrow(1, 0, a)?;
        let log_std = raw
            .narrow(1, a, a)?
            .clamp(LOG_STD_MIN as f64, LOG_STD_MAX as f64)?;
        let u = (mean + log_std.exp()?.mul(eps)?)?;
        let actions = u.tanh()?;
        // log(1 − tanh²u) = 2 (log 2 − u − softplus(−2u)); softplus(x) = max(x, 0) + log(1 + e^−|x|).
        let m2u = u.affine(-2.0, 0.0)?;
        let softplus = (m2u.relu()? + m2u.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?)?;
        let log1m = (u.neg()? - softplus)?.affine(2.0, 2.0 * std::f64::consts::LN_2)?;
        let per_dim = ((eps
            .sqr()?
            .affine(-0.5, -0.5 * (2.0 * std::f64::consts::PI).ln())?
            - log_std)?
            - log1m)?;
        Ok((actions, per_dim.sum_keepdim(1)?))
    }

    /// One update on `batch`, in the same order as [`Agent::update`].
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateMetrics> {
        let b = batch.rows;
        let (o, a) = (batch.obs.len() / b, self.act_dim);
        let dev = self.device.clone();
        let obs = Tensor::from_slice(&batch.obs, (b, o), &dev)?;
        let next_obs = Tensor::from_slice(&batch.next_obs, (b, o), &dev)?;
        let act = Tensor::from_slice(&batch.actions, (b, a), &dev)?;
        let rew = Tensor::from_slice(&batch.rewards, (b, 1), &dev)?;
        let not_done = Tensor::from_slice(&batch.terminated, (b, 1), &dev)?.affine(-1.0, 1.0)?;
        let alpha = self.ent_coef() as f64;
        let gamma = self.config.gamma as f64;

        // Next actions from the actor in eval mode.
        let raw_next = self.actor.forward(&next_obs, Mode::Eval)?;
        let eps = self.noise(b * a, (b, a))?;
        let (a_next, lp_next) = self.sample(&raw_next, &eps)?;
        let (a_next, lp_next) = (a_next.detach(), lp_next.detach());
        let cur = Tensor::cat(&[&obs, &act], 1)?;
        let nxt = Tensor::cat(&[&next_obs, &a_next], 1)?;
        let (q_cur, q_next): (Vec<Tensor>, Vec<Tensor>) = match self.config.algorithm {
            Algorithm::CrossQ => {
                let joint = Tensor::cat(&[&cur, &nxt], 0)?;
                let mut cur_q = Vec::new();
                let mut next_q = Vec::new();
                for c in &mut self.critics {
                    let q = c.forward(&joint, Mode::Train)?;
                    cur_q.push(q.narrow(0, 0, b)?);
                    next_q.push(q.narrow(0, b, b)?.detach());
                }
                (cur_q, next_q)
            }
            Algorithm::Sac => {
                let targets = self.targets.as_mut().expect("SAC has target critics");
                let next_q = targets
                    .iter_mut()
                    .map(|t| Ok(t.forward(&nxt, Mode::Eval)?.detach()))
                    .collect::<Result<Vec<_>>>()?;
                let cur_q = self
                    .critics
                    .iter_mut()
                    .map(|c| c.forward(&cur, Mode::Train))
                    .collect::<Result<Vec<_>>>()?;
                (cur_q, next_q)
            }
        };
        let next_v = (q_next[0].minimum(&q_next[1])? - lp_next.affine(alpha, 0.0)?)?;
        let target = (rew + not_done.mul(&next_v)?.affine(gamma, 0.0)?)?.detach();
        let mut loss = Tensor::zeros((), DType::F32, &dev)?;
        for q in &q_cur {
            loss = (loss + q.sub(&target)?.sqr()?.mean_all()?.affine(0.5, 0.0)?)?;
        }
        let mean_q = ((q_cur[0].mean_all()? + q_cur[1].mean_all()?)?.to_scalar::<f32>()?) / 2.0;
        let critic_loss = loss.to_scalar::<f32>()?;
        let grads = loss.backward()?;
        for k in 0..2 {
            self.last_grads.critics[k] = self.critics[k].flat_grads(&grads)?;
            self.critics[k].adam_step(&mut self.critic_opts[k], &grads)?;
        }
        let mut metrics = UpdateMetrics {
            critic_loss,
            ent_coef: alpha as f32,
            mean_q,
            ..Default::default()
        };
        self.last_grads.actor = None;

        if self
            .n_updates
            .is_multiple_of(self.config.policy_delay() as u64)
        {
            let raw = self.actor.forward(&obs, Mode::Train)?;
            let eps = self.noise(b * a, (b, a))?;
            let (a_pi, lp) = self.sample(&raw, &eps)?;
            let x = Tensor::cat(&[&obs, &a_pi], 1)?;
            let q0 = self.critics[0].forward(&x, Mode::Eval)?;
            let q1 = self.critics[1].forward(&x, Mode::Eval)?;
            let actor_loss = (lp.affine(alpha, 0.0)? - q0.minimum(&q1)?)?.mean_all()?;
            let grads = actor_loss.backward()?;
            self.last_grads.actor = Some(self.actor.flat_grads(&grads)?);
            self.actor.adam_step(&mut self.actor_opt, &grads)?;
            let entropy = -lp.mean_all()?.to_scalar::<f32>()?;
            metrics.actor_loss = Some(actor_loss.to_scalar::<f32>()?);
            metrics.entropy = Some(entropy);
            if self.config.learn_ent_coef {
                let (loss, grad) = self.config.ent_coef_loss_and_grad(alpha as f32, entropy, a);
                self.alpha_opt
                    .step(std::slice::from_mut(&mut self.log_alpha), &[grad]);
                metrics.ent_coef_loss = Some(loss);
            }
        }
        if let Some(targets) = self.targets.as_mut() {
            for (t, c) in targets.iter_mut().zip(&self.critics) {
                t.soft_update_from(c, self.config.tau as f64)?;
            }
        }
        self.n_updates += 1;
        Ok(metrics)
    }
}
