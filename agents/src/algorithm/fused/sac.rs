//! SAC's critic values: the critics on `(s, a)` in training mode, the
//! Polyak-averaged target critics on `(s', a')` (no gradient).

use crate::algorithm::fused::buffers::{CriticPass, CriticValues};
use crate::algorithm::fused::passes;
use crate::algorithm::fused::threads::Threads;
use crate::algorithm::replay::Batch;
use crate::nn::mlp::Mlp;

/// `Q_k(s, a)` from the critics in training mode on `pass`, `Q'_k(s', a')`
/// from the target critics in evaluation mode on `target_pass`, `a'` the
/// `next_actions`.
pub(crate) fn critic_values<'w>(
    (critics, pass): (&mut [Mlp; 2], &'w mut CriticPass),
    (targets, target_pass): (&[Mlp; 2], &'w mut CriticPass),
    (batch, next_actions): (&Batch, &[f32]),
    threads: Threads,
) -> CriticValues<'w> {
    let b = batch.rows;
    let dims = (batch.obs.len() / b, next_actions.len() / b);
    target_pass.set_input(&[(&batch.next_obs, next_actions)], dims);
    pass.set_input(&[(&batch.obs, &batch.actions)], dims);
    passes::critics_train_and_targets((critics, pass), (targets, target_pass), b, threads);
    CriticValues {
        q: pass.outputs(),
        next_q: target_pass.outputs(),
        pass_rows: b,
    }
}
