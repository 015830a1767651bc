//! CrossQ's critic values: no target networks; `(s, a)` and `(s', a')` go
//! through each critic in one training-mode pass over the concatenated
//! batch, so that batch renormalisation sees both distributions, and the
//! next-state values are that pass's second half with the gradient stopped.

use candle_core::Tensor;

use crate::algorithm::candle::nets::{BatchStats, Net};
use crate::error::Result;
use crate::nn::mlp::Mode;

/// `(Q_k(s, a), Q_k(s', a')` detached`, the pass's batch statistics)` of both critics.
pub(crate) fn critic_values(
    critics: &[Net; 2],
    current: &Tensor,
    next: &Tensor,
) -> Result<([Tensor; 2], [Tensor; 2], [BatchStats; 2])> {
    let b = current.dim(0)?;
    let joint = Tensor::cat(&[current, next], 0)?;
    let pass = |c: &Net| -> Result<(Tensor, Tensor, BatchStats)> {
        let (q, stats) = c.forward(&joint, Mode::Train)?;
        Ok((q.narrow(0, 0, b)?, q.narrow(0, b, b)?.detach(), stats))
    };
    // One critic per thread, as the fused path runs them.
    let (first, second) = rayon::join(|| pass(&critics[0]), || pass(&critics[1]));
    let ((q0, n0, s0), (q1, n1, s1)) = (first?, second?);
    Ok(([q0, q1], [n0, n1], [s0, s1]))
}
