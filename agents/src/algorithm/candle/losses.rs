//! The losses of SAC and CrossQ, one function each, on candle tensors
//! (column tensors are rows × 1).

use candle_core::Tensor;

use crate::algorithm::config::AgentConfig;
use crate::error::Result;

/// The soft Bellman target, a constant of the gradient:
/// `y = r + γ (1 − terminated) (min_k Q'_k(s', a') − α log π(a'|s'))`.
pub(crate) fn soft_target(
    rewards: &Tensor,
    not_terminated: &Tensor,
    next_q: &[Tensor; 2],
    next_log_prob: &Tensor,
    (gamma, alpha): (f64, f64),
) -> Result<Tensor> {
    let next_v = (next_q[0].minimum(&next_q[1])? - next_log_prob.affine(alpha, 0.0)?)?;
    let y = (rewards + not_terminated.mul(&next_v)?.affine(gamma, 0.0)?)?;
    Ok(y.detach())
}

/// The critic loss `Σ_k ½ E[(Q_k(s, a) − y)²]`, one term per critic: each
/// term depends on its own critic's parameters alone (`y` is a constant),
/// so the two critics' backward passes are independent.
pub(crate) fn critic_loss(q: &[Tensor; 2], target: &Tensor) -> Result<[Tensor; 2]> {
    let half_mse =
        |q: &Tensor| -> Result<Tensor> { Ok(q.sub(target)?.sqr()?.mean_all()?.affine(0.5, 0.0)?) };
    Ok([half_mse(&q[0])?, half_mse(&q[1])?])
}

/// The actor loss `E[α log π(a|s) − min_k Q_k(s, a)]`, `a ~ π(·|s)`
/// reparameterised.
pub(crate) fn actor_loss(log_prob: &Tensor, q: &[Tensor; 2], alpha: f64) -> Result<Tensor> {
    Ok((log_prob.affine(alpha, 0.0)? - q[0].minimum(&q[1])?)?.mean_all()?)
}

/// The finetuning anchor's penalty `w · E[‖μ(s) − μ_anchor(s)‖²]` on the
/// pre-squash means (the first `act_dim` columns of the actor outputs).
pub(crate) fn anchor_penalty(
    raw: &Tensor,
    anchor_raw: &Tensor,
    act_dim: usize,
    weight: f64,
) -> Result<Tensor> {
    let gap = (raw.narrow(1, 0, act_dim)? - anchor_raw.narrow(1, 0, act_dim)?.detach())?;
    Ok(gap.sqr()?.sum(1)?.mean_all()?.affine(weight, 0.0)?)
}

/// The entropy coefficient's loss and its gradient on `log α`, in the
/// configured form (`α (H − H_target)` or `log α (H − H_target)`, see
/// [`crate::algorithm::EntCoefLoss`]). `log α` is one number: it stays on
/// the host, stepped by the same Adam as in the fused path.
pub(crate) fn ent_coef_loss(
    config: &AgentConfig,
    alpha: f32,
    entropy: f32,
    act_dim: usize,
) -> (f32, f32) {
    config.ent_coef_loss_and_grad(alpha, entropy, act_dim)
}
