//! The network passes of a fused update, each one [`Phase`] of the
//! profile that `robocraft bench learner` prints and each spread over the
//! update's [`Threads`]: the plumbing around the update's maths, so that
//! the update itself (`fused/mod.rs`) reads as the maths.
//!
//! [`profile::phase`] is one relaxed atomic load while profiling is off,
//! so ordinary training pays nothing measurable for the timing.

use crate::algorithm::fused::buffers::{CriticPass, Workspace};
use crate::algorithm::fused::threads::Threads;
use crate::nn::adam::Adam;
use crate::nn::mlp::{Mlp, MlpCache, Mode};
use crate::nn::profile::{self, Phase};

/// A training-mode pass of `net` over `rows` rows of `input` that leaves
/// its running statistics as they were (`scratch` holds them meanwhile).
/// The backward pass reads the batch statistics from `cache`, not these.
pub(crate) fn forward_train_keeping_stats(
    net: &mut Mlp,
    (input, rows): (&[f32], usize),
    cache: &mut MlpCache,
    scratch: &mut Vec<f32>,
    threads: usize,
) {
    scratch.clear();
    scratch.extend_from_slice(net.stats());
    net.forward(input, rows, Mode::Train, cache, threads);
    net.stats_mut().copy_from_slice(scratch);
}

/// The actor in evaluation mode on the next observations (into
/// `ws.actor_next`), split by rows over the threads, one block per thread
/// (bit-identical to one pass). With `train_beside` (`Some(keep_stats)`),
/// the actor's training-mode pass on the observations runs beside it, one
/// whole pass per thread, into `ws.actor_train`; `keep_stats` leaves the
/// running statistics as they were.
pub(crate) fn actor_next(
    actor: &mut Mlp,
    ws: &mut Workspace,
    (obs, next_obs, rows): (&[f32], &[f32], usize),
    train_beside: Option<bool>,
    threads: Threads,
) {
    match train_beside {
        Some(keep_stats) => profile::phase(Phase::ActorPasses, || {
            actor.forward_eval_beside_train(
                (next_obs, rows, &mut ws.actor_next),
                (obs, rows, &mut ws.actor_train),
                keep_stats,
                &mut ws.stats_scratch,
            )
        }),
        None => profile::phase(Phase::NextActions, || {
            actor.forward_eval_split(next_obs, rows, &mut ws.actor_next, threads.total())
        }),
    }
}

/// The actor in training mode on `rows` rows of `obs` (into `cache`);
/// `keep_stats` leaves its running statistics as they were.
pub(crate) fn actor_train(
    actor: &mut Mlp,
    (obs, rows): (&[f32], usize),
    cache: &mut MlpCache,
    (keep_stats, scratch): (bool, &mut Vec<f32>),
    threads: Threads,
) {
    profile::phase(Phase::ActorForward, || {
        if keep_stats {
            forward_train_keeping_stats(actor, (obs, rows), cache, scratch, threads.total());
        } else {
            actor.forward(obs, rows, Mode::Train, cache, threads.total());
        }
    });
}

/// Both critics in training mode on the `rows` rows of `pass`, one critic
/// per thread.
pub(crate) fn critics_train(
    critics: &mut [Mlp; 2],
    pass: &mut CriticPass,
    rows: usize,
    threads: Threads,
) {
    let inner = threads.per_network();
    let [c0, c1] = critics;
    let CriticPass {
        input,
        caches: [k0, k1],
    } = pass;
    let x = &input[..];
    profile::phase(Phase::CriticForward, || {
        threads.pair([(c0, k0), (c1, k1)], |(c, cache)| {
            c.forward(x, rows, Mode::Train, cache, inner)
        })
    });
}

/// Both target critics in evaluation mode on `target_pass` and both
/// critics in training mode on `pass` (`rows` rows each), one critic and
/// its target per thread.
pub(crate) fn critics_train_and_targets(
    (critics, pass): (&mut [Mlp; 2], &mut CriticPass),
    (targets, target_pass): (&[Mlp; 2], &mut CriticPass),
    rows: usize,
    threads: Threads,
) {
    let inner = threads.per_network();
    let [c0, c1] = critics;
    let [t0, t1] = targets;
    let CriticPass {
        input: x,
        caches: [k0, k1],
    } = pass;
    let CriticPass {
        input: x_next,
        caches: [tk0, tk1],
    } = target_pass;
    let (x, x_next) = (&x[..], &x_next[..]);
    profile::phase(Phase::CriticForward, || {
        threads.pair(
            [(t0, tk0, c0, k0), (t1, tk1, c1, k1)],
            |(t, tcache, c, cache)| {
                t.forward_eval(x_next, rows, tcache, inner);
                c.forward(x, rows, Mode::Train, cache, inner);
            },
        )
    });
}

/// Both critics' backward passes from `d_q` (the gradient with respect to
/// their outputs) through their training-mode pass, and their Adam steps.
pub(crate) fn critics_backward_step(
    (critics, opts): (&mut [Mlp; 2], &mut [Adam; 2]),
    pass: &mut CriticPass,
    (d_q, grads): (&[Vec<f32>; 2], &mut [Vec<f32>; 2]),
    threads: Threads,
) {
    let inner = threads.per_network();
    let [c0, c1] = critics;
    let [o0, o1] = opts;
    let [k0, k1] = &mut pass.caches;
    let [g0, g1] = grads;
    let [d0, d1] = d_q;
    profile::phase(Phase::CriticBackward, || {
        threads.pair(
            [(c0, o0, k0, g0, d0), (c1, o1, k1, g1, d1)],
            |(c, opt, cache, g, d)| {
                g.resize(c.num_params(), 0.0);
                c.backward(cache, d, Some(g), None, inner);
                opt.step(c.params_mut(), g);
            },
        )
    });
}

/// Both critics in evaluation mode on the `rows` rows of `pass`.
pub(crate) fn critics_eval(
    critics: &[Mlp; 2],
    pass: &mut CriticPass,
    rows: usize,
    threads: Threads,
) {
    let inner = threads.per_network();
    let [c0, c1] = critics;
    let CriticPass {
        input,
        caches: [k0, k1],
    } = pass;
    let x = &input[..];
    profile::phase(Phase::CriticEvalForward, || {
        threads.pair([(c0, k0), (c1, k1)], |(c, cache)| {
            c.forward_eval(x, rows, cache, inner)
        })
    });
}

/// Both critics' backward passes from `d_q` through their evaluation-mode
/// pass to its input rows (`width` values each), into `d_x`.
pub(crate) fn critics_backward_to_input(
    critics: &[Mlp; 2],
    pass: &mut CriticPass,
    (d_q, d_x): (&[Vec<f32>; 2], &mut [Vec<f32>; 2]),
    (rows, width): (usize, usize),
    threads: Threads,
) {
    let inner = threads.per_network();
    let [c0, c1] = critics;
    let [k0, k1] = &mut pass.caches;
    let [dx0, dx1] = d_x;
    let [d0, d1] = d_q;
    profile::phase(Phase::CriticEvalBackward, || {
        threads.pair(
            [(c0, k0, dx0, d0), (c1, k1, dx1, d1)],
            |(c, cache, dx, d)| {
                dx.resize(rows * width, 0.0);
                c.backward(cache, d, None, Some(dx), inner);
            },
        )
    });
}

/// The actor's backward pass from `d_raw` (the gradient with respect to its
/// raw outputs) through its training-mode pass in `cache`, and its Adam step.
pub(crate) fn actor_backward_step(
    (actor, opt): (&mut Mlp, &mut Adam),
    cache: &mut MlpCache,
    (d_raw, grads): (&[f32], &mut Vec<f32>),
    threads: usize,
) {
    profile::phase(Phase::ActorBackward, || {
        grads.resize(actor.num_params(), 0.0);
        actor.backward(cache, d_raw, Some(grads), None, threads);
        opt.step_on(actor.params_mut(), grads, threads);
    });
}
