//! SAC and CrossQ on the fused CPU kernels of `nn/` (the default backend):
//! one gradient update, top to bottom in [`update`], step for step and
//! name for name the update of `candle/`.
//!
//! # The model
//! Twin critics `Q_1, Q_2`, a tanh-squashed Gaussian actor `π`
//! ([`crate::nn::squash`], `a = tanh(μ + σ ε)`, reparameterised) and an
//! entropy coefficient `α = exp(log α)`. On a batch `(s, a, r, s', d)`,
//! `d` = terminated (a time-limit truncation bootstraps):
//!
//! ```text
//! a' ~ π(·|s')                                        (actor in evaluation mode)
//! y   = r + γ (1 − d) (min_k Q'_k(s', a') − α log π(a'|s'))   (no gradient)
//! L_Q = Σ_k ½ E[(Q_k(s, a) − y)²]                     → Adam on each critic
//! every policy_delay updates:
//!   L_π = E[α log π(ã|s) − min_k Q_k(s, ã)],  ã ~ π(·|s)   (critics in evaluation mode)
//!         + w E[‖μ(s) − μ_anchor(s)‖²]                (finetuning anchor, when set)
//!                                                     → Adam on the actor
//!   L_α = α (H − H_target),  H = −E[log π(ã|s)]       → Adam on log α (sbx's form)
//! ```
//!
//! * **CrossQ** ([`crossq`]): no target networks; batch renormalisation in
//!   every network; `(s, a)` and `(s', a')` go through each critic in one
//!   training-mode pass over the joint batch (2B rows), so that the
//!   normalisation statistics cover both distributions, and `Q'` is that
//!   pass's second half with the gradient stopped. Adam β1 = 0.5, policy
//!   delay 3.
//! * **SAC** ([`sac`]): `Q'` are target critics, moved towards the critics
//!   by Polyak averaging after every update, `θ' ← (1 − τ) θ' + τ θ`;
//!   policy delay 1.
//!
//! # The code
//! [`losses`] holds the losses with their gradients, [`crossq`] and [`sac`]
//! the critic values, `passes` the networks' forward and backward passes
//! and Adam steps, each timed for `robocraft bench learner` and spread
//! over the update's `threads`; `buffers` holds everything an update
//! writes, kept across updates. The passes are written out on `gemm`
//! ([`crate::nn::mlp`]); the noise comes from the state's generator in the
//! order that candle's backend draws it, so that both give the same update.

pub(crate) mod buffers;
pub(crate) mod crossq;
pub(crate) mod losses;
pub(crate) mod passes;
pub(crate) mod sac;
pub(crate) mod threads;

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::config::AgentConfig;
use crate::algorithm::replay::Batch;
use crate::algorithm::state::{AgentState, CriticTargets, UpdateInputs, UpdateMetrics};
use crate::nn::squash;
use buffers::Workspace;
use threads::Threads;

/// `b` reparameterised samples of the squashed Gaussians whose means and
/// log σ the actor gave (`raw`, b × 2A), with fresh standard normal noise
/// from `rng` kept in `eps` for the backward pass; the actions go to
/// `actions` (b × A), their log-probabilities to `log_prob`.
pub(crate) fn sample_actions(
    rng: &mut ChaCha8Rng,
    raw: &[f32],
    (b, a): (usize, usize),
    eps: &mut Vec<f32>,
    (actions, log_prob): (&mut Vec<f32>, &mut Vec<f32>),
) {
    eps.resize(b * a, 0.0);
    for v in eps.iter_mut() {
        *v = StandardNormal.sample(rng);
    }
    actions.resize(b * a, 0.0);
    log_prob.resize(b, 0.0);
    squash::sample(raw, b, a, eps, actions, log_prob);
}

/// One SAC or CrossQ update of `state` on `batch` (see the module docs),
/// writing into the buffers of `ws`.
pub(crate) fn update(
    state: &mut AgentState,
    ws: &mut Workspace,
    batch: &Batch,
    inputs: UpdateInputs,
) -> UpdateMetrics {
    let (b, a) = (batch.rows, inputs.act_dim);
    let config = inputs.config;
    let alpha = state.log_alpha.exp();
    let threads = Threads::for_update(b, &state.critics[0], inputs.threads);

    // a' ~ π(·|s'), the actor in evaluation mode. The actor step's
    // training-mode pass needs only the actor and the batch: with two
    // threads it runs now, beside this one.
    let actor_pass_beside = inputs.actor_due && threads.parallel();
    let train_beside = actor_pass_beside.then_some(inputs.actor_stats_frozen);
    let rows = (&batch.obs[..], &batch.next_obs[..], b);
    passes::actor_next(&mut state.actor, ws, rows, train_beside, threads);
    let next_raw = ws.actor_next.output();
    let next = (&mut ws.actions, &mut ws.log_prob);
    sample_actions(&mut state.noise_rng, next_raw, (b, a), &mut ws.eps, next);

    // The critics' step; frozen statistics are put back after its
    // training-mode pass (the backward pass reads the batch's own).
    if inputs.critic_stats_frozen {
        for (kept, c) in ws.critic_stats_scratch.iter_mut().zip(&state.critics) {
            kept.clear();
            kept.extend_from_slice(c.stats());
        }
    }
    let values = match &state.targets {
        CriticTargets::None => crossq::critic_values(
            &mut state.critics,
            &mut ws.critics,
            (batch, &ws.actions),
            threads,
        ),
        CriticTargets::Polyak(targets) => sac::critic_values(
            (&mut state.critics, &mut ws.critics),
            (targets, &mut ws.targets),
            (batch, &ws.actions),
            threads,
        ),
    };
    if inputs.critic_stats_frozen {
        for (kept, c) in ws.critic_stats_scratch.iter().zip(&mut state.critics) {
            c.stats_mut().copy_from_slice(kept);
        }
    }
    let gamma = config.gamma;
    losses::soft_target(
        &mut ws.target_q,
        batch,
        values.next_q,
        &ws.log_prob,
        (gamma, alpha),
    );
    let (critic_loss, mean_q) =
        losses::critic_loss(values.q, &ws.target_q, &mut ws.d_q, values.pass_rows);
    passes::critics_backward_step(
        (&mut state.critics, &mut state.critic_opts),
        &mut ws.critics,
        (&ws.d_q, &mut ws.critic_grads),
        threads,
    );
    if let CriticTargets::Polyak(targets) = &mut state.targets {
        for (t, c) in targets.iter_mut().zip(&state.critics) {
            t.soft_update_from(c, config.tau);
        }
    }
    let mut metrics = UpdateMetrics {
        critic_loss,
        ent_coef: alpha,
        mean_q,
        ..Default::default()
    };

    // Every policy_delay updates, the actor's step and α's.
    if inputs.actor_due {
        let (actor_loss, entropy) = actor_step(
            state,
            ws,
            (&batch.obs, b),
            (alpha, inputs),
            (threads, actor_pass_beside),
        );
        metrics.actor_loss = Some(actor_loss);
        metrics.entropy = Some(entropy);
        metrics.ent_coef_loss = ent_coef_step(state, config, (alpha, entropy), a);
    }
    state.n_updates += 1;
    metrics
}

/// The actor's step, with the anchor's penalty; returns (actor loss,
/// entropy estimate). `train_pass_done`: the actor's training-mode pass on
/// `obs` is already in `ws.actor_train` (run beside the next actions).
fn actor_step(
    state: &mut AgentState,
    ws: &mut Workspace,
    (obs, b): (&[f32], usize),
    (alpha, inputs): (f32, UpdateInputs),
    (threads, train_pass_done): (Threads, bool),
) -> (f32, f32) {
    let a = inputs.act_dim;
    let o = obs.len() / b;

    // ã ~ π(·|s), the actor in training mode.
    if !train_pass_done {
        let keep_stats = (inputs.actor_stats_frozen, &mut ws.stats_scratch);
        passes::actor_train(
            &mut state.actor,
            (obs, b),
            &mut ws.actor_train,
            keep_stats,
            threads,
        );
    }
    let raw = ws.actor_train.output();
    let sampled = (&mut ws.actions, &mut ws.log_prob);
    sample_actions(&mut state.noise_rng, raw, (b, a), &mut ws.eps, sampled);

    // The critics as the critic step left them, in evaluation mode.
    ws.critics_eval.set_input(&[(obs, &ws.actions)], (o, a));
    passes::critics_eval(&state.critics, &mut ws.critics_eval, b, threads);
    let q = ws.critics_eval.outputs();
    let (loss_sum, entropy) = losses::actor_loss(&ws.log_prob, q, alpha, &mut ws.d_q);

    // Its gradient with respect to the actor's outputs: through the critics
    // to the actions, then through the squashed Gaussian (α log π's term
    // enters there).
    passes::critics_backward_to_input(
        &state.critics,
        &mut ws.critics_eval,
        (&ws.d_q, &mut ws.d_x),
        (b, o + a),
        threads,
    );
    // dL/dã: the action columns of both critics' input gradients (each
    // row's came through its smaller critic; the other's is 0).
    ws.d_actions.resize(b * a, 0.0);
    for i in 0..b {
        for j in 0..a {
            let at = i * (o + a) + o + j;
            ws.d_actions[i * a + j] = ws.d_x[0][at] + ws.d_x[1][at];
        }
    }
    ws.d_raw.resize(b * 2 * a, 0.0);
    let raw = ws.actor_train.output();
    squash::backward(
        raw,
        &ws.eps,
        b,
        a,
        &ws.d_actions,
        alpha / b as f32,
        &mut ws.d_raw,
    );

    // The anchor's penalty, on its training-mode pass over the same batch
    // (its statistics untouched), so that it is 0 before the first step.
    let penalty_sum = match inputs.anchor {
        Some((anchor, weight)) => {
            let cache = &mut ws.anchor;
            passes::forward_train_keeping_stats(
                anchor,
                (obs, b),
                cache,
                &mut ws.stats_scratch,
                threads.total(),
            );
            let now = ws.actor_train.output();
            losses::anchor_penalty(now, cache.output(), (a, weight), &mut ws.d_raw)
        }
        None => 0.0,
    };

    passes::actor_backward_step(
        (&mut state.actor, &mut state.actor_opt),
        &mut ws.actor_train,
        (&ws.d_raw, &mut ws.actor_grads),
        threads.total(),
    );
    ((loss_sum + penalty_sum) / b as f32, entropy)
}

/// α's step on its loss (when α is learned); returns the loss.
fn ent_coef_step(
    state: &mut AgentState,
    config: &AgentConfig,
    (alpha, entropy): (f32, f32),
    act_dim: usize,
) -> Option<f32> {
    config.learn_ent_coef.then(|| {
        let (loss, grad) = config.ent_coef_loss_and_grad(alpha, entropy, act_dim);
        state
            .alpha_opt
            .step(std::slice::from_mut(&mut state.log_alpha), &[grad]);
        loss
    })
}
