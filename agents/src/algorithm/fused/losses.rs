//! The losses of SAC and CrossQ, one function each, written out with their
//! gradients on the fused path's flat buffers (a column of values is one
//! `f32` per row). The same losses as candle's `losses.rs`, by name.

use crate::algorithm::replay::Batch;

/// The soft Bellman target, a constant of the gradient, into `out`:
/// `y = r + γ (1 − terminated) (min_k Q'_k(s', a') − α log π(a'|s'))`.
///
/// Only a terminal transition cuts the bootstrap: an episode truncated by
/// its time limit still bootstraps from `s'` (the replay buffer stores
/// `terminated`, not `done`).
pub(crate) fn soft_target(
    out: &mut Vec<f32>,
    batch: &Batch,
    next_q: [&[f32]; 2],
    next_log_prob: &[f32],
    (gamma, alpha): (f32, f32),
) {
    let [q0, q1] = next_q;
    out.resize(batch.rows, 0.0);
    for i in 0..batch.rows {
        let next_v = q0[i].min(q1[i]) - alpha * next_log_prob[i];
        out[i] = batch.rewards[i] + gamma * (1.0 - batch.terminated[i]) * next_v;
    }
}

/// The critic loss `Σ_k ½ E[(Q_k(s, a) − y)²]` over the `b = target.len()`
/// rows, with its gradient with respect to each critic's outputs in `d_q`.
/// A critic pass may have more rows than the loss (CrossQ's joint pass:
/// rows `b..` are `(s', a')`, whose values entered `y` with the gradient
/// stopped): `d_q[k]` covers all `pass_rows`, 0 past `b`.
/// Returns (loss, mean of both critics' Q(s, a)).
pub(crate) fn critic_loss(
    q: [&[f32]; 2],
    target: &[f32],
    d_q: &mut [Vec<f32>; 2],
    pass_rows: usize,
) -> (f32, f32) {
    let b = target.len();
    let mut loss = 0.0f32;
    let mut sum_q = 0.0f32;
    for (q, d) in q.into_iter().zip(d_q) {
        d.clear();
        d.resize(pass_rows, 0.0);
        let mut l = 0.0f32;
        for i in 0..b {
            let e = q[i] - target[i];
            l += e * e;
            d[i] = e / b as f32;
            sum_q += q[i];
        }
        loss += 0.5 * l / b as f32;
    }
    (loss, sum_q / (2 * b) as f32)
}

/// The actor loss `E[α log π(a|s) − min_k Q_k(s, a)]`, `a ~ π(·|s)`
/// reparameterised, with its gradient with respect to the critics'
/// outputs in `d_q` (the min's gradient goes to the smaller critic; the
/// gradient through `log π` is the caller's, by [`crate::nn::squash`]).
/// Returns the loss **summed** over the rows, so that the anchor's penalty
/// joins it before the one division by `b`, and the entropy estimate
/// `−E[log π]`.
pub(crate) fn actor_loss(
    log_prob: &[f32],
    q: [&[f32]; 2],
    alpha: f32,
    d_q: &mut [Vec<f32>; 2],
) -> (f32, f32) {
    let b = log_prob.len();
    let [q0, q1] = q;
    for d in d_q.iter_mut() {
        d.clear();
        d.resize(b, 0.0);
    }
    let mut loss = 0.0f32;
    let mut sum_lp = 0.0f32;
    for i in 0..b {
        let (qmin, k) = if q0[i] <= q1[i] {
            (q0[i], 0)
        } else {
            (q1[i], 1)
        };
        loss += alpha * log_prob[i] - qmin;
        sum_lp += log_prob[i];
        d_q[k][i] = -1.0 / b as f32;
    }
    (loss, -sum_lp / b as f32)
}

/// The finetuning anchor's penalty `w · E[‖μ(s) − μ_anchor(s)‖²]` on the
/// pre-squash means (the first `act_dim` of each row's `2 · act_dim` actor
/// outputs), its gradient added to `d_raw`. Returns the penalty **summed**
/// over the rows (see [`actor_loss`]).
pub(crate) fn anchor_penalty(
    raw: &[f32],
    anchor_raw: &[f32],
    (act_dim, weight): (usize, f32),
    d_raw: &mut [f32],
) -> f32 {
    let b = raw.len() / (2 * act_dim);
    let mut penalty = 0.0f32;
    for i in 0..b {
        for j in i * 2 * act_dim..i * 2 * act_dim + act_dim {
            let d = raw[j] - anchor_raw[j];
            penalty += weight * d * d;
            d_raw[j] += 2.0 * weight * d / b as f32;
        }
    }
    penalty
}
