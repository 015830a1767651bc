//! The fused update's buffers, kept across updates so that an update
//! allocates nothing once the first has sized them.

use crate::nn::mlp::{MlpCache, SplitEvalCache};

/// One pass of both critics (or both target critics) over one input.
#[derive(Default)]
pub(crate) struct CriticPass {
    /// The pass's rows `[obs | actions]`.
    pub input: Vec<f32>,
    /// Each critic's activations, for its backward pass.
    pub caches: [MlpCache; 2],
}

impl CriticPass {
    /// Writes the input rows: each `(obs, actions)` block's rows
    /// `[obs | actions]`, one block after the other.
    pub fn set_input(&mut self, blocks: &[(&[f32], &[f32])], (o, a): (usize, usize)) {
        let w = o + a;
        let rows: usize = blocks.iter().map(|(obs, _)| obs.len() / o).sum();
        self.input.resize(rows * w, 0.0);
        let mut at = 0;
        for (obs, actions) in blocks {
            for r in 0..obs.len() / o {
                let dst = &mut self.input[(at + r) * w..(at + r + 1) * w];
                dst[..o].copy_from_slice(&obs[r * o..(r + 1) * o]);
                dst[o..].copy_from_slice(&actions[r * a..(r + 1) * a]);
            }
            at += obs.len() / o;
        }
    }

    /// Both critics' outputs of the pass, one value per row.
    pub fn outputs(&self) -> [&[f32]; 2] {
        [self.caches[0].output(), self.caches[1].output()]
    }
}

/// Both critics' values of one critic step: `q` on the `(s, a)` rows, `next_q`
/// on `(s', a')`, and the rows of the pass that gave `q` (its gradient's length).
pub(crate) struct CriticValues<'w> {
    pub q: [&'w [f32]; 2],
    pub next_q: [&'w [f32]; 2],
    pub pass_rows: usize,
}

/// Every buffer of an update, by the step that fills it.
#[derive(Default)]
pub(crate) struct Workspace {
    /// The actor's evaluation-mode pass on the next observations.
    pub actor_next: SplitEvalCache,
    /// The actor's training-mode pass on the observations (the actor step's;
    /// imitation's too).
    pub actor_train: MlpCache,
    /// The finetuning anchor's training-mode pass on the observations.
    pub anchor: MlpCache,
    /// Running statistics set aside while a training-mode pass must leave
    /// them as they were (the actor's when frozen, the anchor's always).
    pub stats_scratch: Vec<f32>,
    /// The critics' running statistics set aside while frozen.
    pub critic_stats_scratch: [Vec<f32>; 2],
    /// The standard normal draws of the latest sampled actions (kept for
    /// the backward pass through the squashed Gaussian).
    pub eps: Vec<f32>,
    /// The latest sampled actions (a' for the critic step, a for the actor
    /// step) and their log-probabilities.
    pub actions: Vec<f32>,
    pub log_prob: Vec<f32>,
    /// The critics in training mode on the critic step's rows.
    pub critics: CriticPass,
    /// SAC's target critics on `(s', a')`.
    pub targets: CriticPass,
    /// The critics in evaluation mode on the actor step's `(s, a)`.
    pub critics_eval: CriticPass,
    /// The soft Bellman targets.
    pub target_q: Vec<f32>,
    /// The loss's gradient with respect to each critic's outputs.
    pub d_q: [Vec<f32>; 2],
    /// Each critic's gradient with respect to its input rows (actor step).
    pub d_x: [Vec<f32>; 2],
    /// The actor loss's gradient with respect to the sampled actions.
    pub d_actions: Vec<f32>,
    /// The loss's gradient with respect to the actor's raw outputs (μ, log σ).
    pub d_raw: Vec<f32>,
    /// The latest gradients of the actor's and the critics' parameters.
    pub actor_grads: Vec<f32>,
    pub critic_grads: [Vec<f32>; 2],
}
