//! SAC's critic values: the critics on `(s, a)` in training mode, the
//! Polyak-averaged target critics on `(s', a')` (no gradient).

use candle_core::Tensor;

use crate::algorithm::candle::nets::{BatchStats, Net};
use crate::error::Result;
use crate::nn::mlp::Mode;

/// `(Q_k(s, a), Q'_k(s', a'), the critics' batch statistics)`.
pub(crate) fn critic_values(
    critics: &[Net; 2],
    targets: &[Net; 2],
    current: &Tensor,
    next: &Tensor,
) -> Result<([Tensor; 2], [Tensor; 2], [BatchStats; 2])> {
    let (q0, s0) = critics[0].forward(current, Mode::Train)?;
    let (q1, s1) = critics[1].forward(current, Mode::Train)?;
    let next_q0 = targets[0].forward(next, Mode::Eval)?.0.detach();
    let next_q1 = targets[1].forward(next, Mode::Eval)?.0.detach();
    Ok(([q0, q1], [next_q0, next_q1], [s0, s1]))
}
