//! CrossQ's critic values: no target networks; `(s, a)` and `(s', a')` go
//! through each critic in one training-mode pass over the joint batch (2B
//! rows), so that batch renormalisation sees both distributions, and the
//! next-state values are that pass's second half, the gradient stopped.

use crate::algorithm::fused::buffers::{CriticPass, CriticValues};
use crate::algorithm::fused::passes;
use crate::algorithm::fused::threads::Threads;
use crate::algorithm::replay::Batch;
use crate::nn::mlp::Mlp;

/// `Q_k(s, a)` and `Q_k(s', a')` from one training-mode pass of each critic
/// over the joint batch `[(s, a); (s', a')]`, `a'` the `next_actions`.
pub(crate) fn critic_values<'w>(
    critics: &mut [Mlp; 2],
    pass: &'w mut CriticPass,
    (batch, next_actions): (&Batch, &[f32]),
    threads: Threads,
) -> CriticValues<'w> {
    let b = batch.rows;
    let dims = (batch.obs.len() / b, next_actions.len() / b);
    pass.set_input(
        &[
            (&batch.obs, &batch.actions),
            (&batch.next_obs, next_actions),
        ],
        dims,
    );
    passes::critics_train(critics, pass, 2 * b, threads);
    let [q0, q1] = pass.outputs();
    CriticValues {
        q: [&q0[..b], &q1[..b]],
        next_q: [&q0[b..], &q1[b..]],
        pass_rows: 2 * b,
    }
}
