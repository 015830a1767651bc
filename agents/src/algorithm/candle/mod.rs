//! SAC and CrossQ on candle: the agent's update written with candle's
//! tensor operations and automatic differentiation, so that it runs on any
//! device candle has (the CPU; CUDA and Metal with the crate's `cuda` and
//! `metal` features). Chosen by `[agent] backend = "candle"` and `device`;
//! the default, `backend = "fused"`, is the hand-written CPU path of
//! `nn/`, several times faster on a CPU (see `robocraft bench learner`).
//!
//! Both backends work on the one [`AgentState`]: the host copy of the
//! networks (parameters, running statistics, BRN clocks), the Adam
//! moments, α, the counters and the noise generator. So checkpoints,
//! acting, evaluation, averaging and finetuning do not depend on the
//! backend, and a checkpoint written under one resumes exactly under the
//! other. An update here:
//!
//! 1. builds the networks on the device from the state ([`nets::Net`]);
//! 2. samples the next actions from the actor in evaluation mode;
//! 3. computes the critic values ([`crossq::critic_values`] or
//!    [`sac::critic_values`]), the soft target and the critic loss
//!    ([`losses`]), and takes each critic's gradients by backpropagation
//!    of its own term of the loss (the two on two threads, as the fused
//!    path runs its critics; so do CrossQ's two forward passes);
//! 4. steps the critics with the state's Adam (on the host: the same
//!    optimiser as the fused path's, so that both backends' updates agree
//!    and the moments need no copying back), folds the batch statistics
//!    into the running ones, and (SAC) moves the target critics;
//! 5. every `policy_delay` updates, the actor loss (with the finetuning
//!    anchor's penalty when set), the actor's step and α's.
//!
//! The noise comes from the state's generator in the fused path's order,
//! so that both backends give the same update on the same batch (to float
//! rounding: `agents/tests/backends.rs` states the tolerance).
//!
//! The cost of sharing the host state is a copy of the parameters to the
//! device and of the gradients back in every update (about 7 MB each at
//! [512, 512, 256]): a memory copy on the CPU, a PCIe transfer on a GPU.

pub(crate) mod crossq;
pub(crate) mod losses;
pub(crate) mod nets;
pub(crate) mod sac;

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::replay::Batch;
use crate::algorithm::state::{AgentState, CriticTargets, UpdateInputs, UpdateMetrics};
use crate::error::Result;
use crate::nn::mlp::{Mlp, Mode};
use nets::{Net, fold_batch_stats, sample_squashed};

/// The candle backend of an agent: its device and the latest gradients.
pub(crate) struct CandleLearner {
    device: Device,
    actor_grads: Vec<f32>,
    critic_grads: [Vec<f32>; 2],
}

/// Counts a training-mode pass on `mlp`'s BRN clock, as a fused pass does.
fn tick_brn_clock(mlp: &mut Mlp) {
    if mlp.spec().batch_norm {
        mlp.set_bn_steps(mlp.bn_steps() + 1);
    }
}

/// `rows × cols` standard normal draws, in the fused path's order.
fn noise(rng: &mut ChaCha8Rng, (rows, cols): (usize, usize), device: &Device) -> Result<Tensor> {
    let v: Vec<f32> = (0..rows * cols)
        .map(|_| StandardNormal.sample(rng))
        .collect();
    Ok(Tensor::from_vec(v, (rows, cols), device)?)
}

fn scalar(t: &Tensor) -> Result<f32> {
    Ok(t.to_scalar::<f32>()?)
}

impl CandleLearner {
    /// A learner on `device`.
    pub fn new(device: Device) -> Self {
        Self {
            device,
            actor_grads: Vec::new(),
            critic_grads: [Vec::new(), Vec::new()],
        }
    }

    /// The gradients of the latest update (actor, critics), flat in the
    /// networks' layouts.
    pub fn last_gradients(&self) -> (&[f32], [&[f32]; 2]) {
        (
            &self.actor_grads,
            [&self.critic_grads[0], &self.critic_grads[1]],
        )
    }

    /// One SAC or CrossQ update of `state` on `batch` (see the module docs).
    pub fn update(
        &mut self,
        state: &mut AgentState,
        batch: &Batch,
        inputs: UpdateInputs,
    ) -> Result<UpdateMetrics> {
        let dev = self.device.clone();
        let (b, a) = (batch.rows, inputs.act_dim);
        let o = batch.obs.len() / b;
        let config = inputs.config;
        let alpha = state.log_alpha.exp();
        let obs = Tensor::from_slice(&batch.obs, (b, o), &dev)?;
        let next_obs = Tensor::from_slice(&batch.next_obs, (b, o), &dev)?;
        let actions = Tensor::from_slice(&batch.actions, (b, a), &dev)?;
        let rewards = Tensor::from_slice(&batch.rewards, (b, 1), &dev)?;
        let not_terminated =
            Tensor::from_slice(&batch.terminated, (b, 1), &dev)?.affine(-1.0, 1.0)?;

        // a' ~ π(·|s'), the actor in evaluation mode.
        let (raw_next, _) = Net::new(&state.actor, &dev, false)?.forward(&next_obs, Mode::Eval)?;
        let eps = noise(&mut state.noise_rng, (b, a), &dev)?;
        let (next_actions, next_log_prob) = sample_squashed(&raw_next, &eps)?;

        // The critics' step.
        let critics = [
            Net::new(&state.critics[0], &dev, true)?,
            Net::new(&state.critics[1], &dev, true)?,
        ];
        let current = Tensor::cat(&[&obs, &actions], 1)?;
        let next = Tensor::cat(&[&next_obs, &next_actions], 1)?;
        let (q, next_q, batch_stats) = match &state.targets {
            CriticTargets::None => crossq::critic_values(&critics, &current, &next)?,
            CriticTargets::Polyak(t) => {
                let targets = [Net::new(&t[0], &dev, false)?, Net::new(&t[1], &dev, false)?];
                sac::critic_values(&critics, &targets, &current, &next)?
            }
        };
        let gamma = config.gamma as f64;
        let target = losses::soft_target(
            &rewards,
            &not_terminated,
            &next_q,
            &next_log_prob,
            (gamma, alpha as f64),
        )?;
        let critic_loss = losses::critic_loss(&q, &target)?;
        let gradients = |k: usize, out: &mut Vec<f32>| -> Result<()> {
            critics[k].flat_grads(&critic_loss[k].backward()?, out)
        };
        let [g0, g1] = &mut self.critic_grads;
        let (first, second) = rayon::join(|| gradients(0, g0), || gradients(1, g1));
        first?;
        second?;
        let steps = state.critics.iter_mut().zip(&mut state.critic_opts);
        for ((c, opt), (stats, grads)) in steps.zip(batch_stats.iter().zip(&self.critic_grads)) {
            tick_brn_clock(c);
            if !inputs.critic_stats_frozen {
                fold_batch_stats(c, stats)?;
            }
            opt.step_on(c.params_mut(), grads, inputs.threads);
        }
        if let CriticTargets::Polyak(t) = &mut state.targets {
            for (t, c) in t.iter_mut().zip(&state.critics) {
                t.soft_update_from(c, config.tau);
            }
        }
        let mut metrics = UpdateMetrics {
            critic_loss: scalar(&critic_loss[0])? + scalar(&critic_loss[1])?,
            ent_coef: alpha,
            mean_q: (scalar(&q[0].mean_all()?)? + scalar(&q[1].mean_all()?)?) / 2.0,
            ..Default::default()
        };
        if inputs.actor_due {
            let (actor_loss, entropy, alpha_loss) = self.actor_step(state, &obs, alpha, inputs)?;
            metrics.actor_loss = Some(actor_loss);
            metrics.entropy = Some(entropy);
            metrics.ent_coef_loss = alpha_loss;
        }
        state.n_updates += 1;
        Ok(metrics)
    }

    /// The actor's step (with the anchor's penalty) and α's; returns
    /// (actor loss, entropy estimate, α loss).
    fn actor_step(
        &mut self,
        state: &mut AgentState,
        obs: &Tensor,
        alpha: f32,
        inputs: UpdateInputs,
    ) -> Result<(f32, f32, Option<f32>)> {
        let dev = self.device.clone();
        let (b, a) = (obs.dim(0)?, inputs.act_dim);
        // The critics as the critic step left them, in evaluation mode.
        let critics = [
            Net::new(&state.critics[0], &dev, false)?,
            Net::new(&state.critics[1], &dev, false)?,
        ];
        let actor = Net::new(&state.actor, &dev, true)?;
        let (raw, batch_stats) = actor.forward(obs, Mode::Train)?;
        tick_brn_clock(&mut state.actor);
        if !inputs.actor_stats_frozen {
            fold_batch_stats(&mut state.actor, &batch_stats)?;
        }
        let eps = noise(&mut state.noise_rng, (b, a), &dev)?;
        let (pi_actions, log_prob) = sample_squashed(&raw, &eps)?;
        let x = Tensor::cat(&[obs, &pi_actions], 1)?;
        let q = [
            critics[0].forward(&x, Mode::Eval)?.0,
            critics[1].forward(&x, Mode::Eval)?.0,
        ];
        let mut loss = losses::actor_loss(&log_prob, &q, alpha as f64)?;
        if let Some((anchor, weight)) = inputs.anchor {
            // The anchor's training-mode pass on the same batch (its
            // statistics untouched), so that the penalty is 0 before the first step.
            let (anchor_raw, _) = Net::new(anchor, &dev, false)?.forward(obs, Mode::Train)?;
            tick_brn_clock(anchor);
            let penalty = losses::anchor_penalty(&raw, &anchor_raw, a, weight as f64)?;
            loss = (loss + penalty)?;
        }
        let grads = loss.backward()?;
        actor.flat_grads(&grads, &mut self.actor_grads)?;
        state
            .actor_opt
            .step_on(state.actor.params_mut(), &self.actor_grads, inputs.threads);
        let entropy = -scalar(&log_prob.mean_all()?)?;
        let config = inputs.config;
        let alpha_loss = config.learn_ent_coef.then(|| {
            let (loss, grad) = losses::ent_coef_loss(config, alpha, entropy, a);
            state
                .alpha_opt
                .step(std::slice::from_mut(&mut state.log_alpha), &[grad]);
            loss
        });
        Ok((scalar(&loss)?, entropy, alpha_loss))
    }
}
