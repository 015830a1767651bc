//! Timing of the learner for `robocraft bench learner`: which matrix
//! products an update makes, how long each takes inside the update, and how
//! fast `gemm` runs the same shape alone; and how long each step of the
//! update ([`Phase`]) takes, with the products' work done inside it.
//!
//! The library's matrix multiply asks `start` for a clock reading and hands
//! it back to `finish`, and the agent runs each step of an update through
//! `phase`; all three are a relaxed atomic load while
//! profiling is off, so ordinary training pays nothing measurable. While
//! [`recording`] runs, every product in the process is counted, whichever
//! thread makes it, and credited to the step that is running (the bench
//! runs alone, and the steps of an update follow one another).
//!
//! Public for the benchmark in the `robocraft` CLI: [`recording`] and what
//! it counts, and [`Shape::multiply`] (in `linalg.rs`, beside the kernel)
//! to time a shape alone.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::time::Instant;

use crate::nn::layout::Op;

/// One kind of product: `c[m×n] (+)= op(a)[m×k] · op(b)[k×n]` on `threads`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Shape {
    /// Rows of `c` and of `op(a)`.
    pub m: usize,
    /// Columns of `c` and of `op(b)`.
    pub n: usize,
    /// The inner dimension.
    pub k: usize,
    /// Whether `a` is used as stored (`N`) or transposed (`T`).
    pub a_op: Op,
    /// The same for `b`.
    pub b_op: Op,
    /// Whether the product is added to `c` (`+=`) rather than written.
    pub accumulate: bool,
    /// The threads the caller let `gemm` use (1 where two products run side
    /// by side, one per core).
    pub threads: usize,
}

impl Shape {
    /// `c[n×n] = a[n×n] · b[n×n]` on `threads` (the benchmark's probe).
    pub fn square(n: usize, threads: usize) -> Shape {
        Shape {
            m: n,
            n,
            k: n,
            a_op: Op::N,
            b_op: Op::N,
            accumulate: false,
            threads,
        }
    }

    /// Floating-point operations of one product.
    pub fn flop(&self) -> f64 {
        2.0 * (self.m * self.n * self.k) as f64
    }
}

/// Calls of one shape and the wall time they took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tally {
    /// Products made.
    pub calls: u64,
    /// Their wall time in all (s).
    pub seconds: f64,
}

/// The steps of a gradient update, in the order they run. What an update
/// does between them (targets, losses, sampling the batch's noise) is the
/// rest of its time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Phase {
    /// The actor's evaluation-mode pass on the next observations.
    NextActions,
    /// That pass beside the actor's training-mode pass on the observations,
    /// one per thread (policy-delay updates on two or more threads).
    ActorPasses,
    /// Both critics' training-mode forward passes (and SAC's target critics).
    CriticForward,
    /// Both critics' backward passes and Adam steps.
    CriticBackward,
    /// The actor's training-mode pass on the observations where it did not
    /// run beside the next actions (policy-delay updates only).
    ActorForward,
    /// Both critics in evaluation mode on those actions.
    CriticEvalForward,
    /// Both critics' backward passes to the actions.
    CriticEvalBackward,
    /// The actor's backward pass and Adam step.
    ActorBackward,
    /// A step of this module's tests, which no update runs.
    #[cfg(test)]
    Test,
}

impl Phase {
    /// What the step is, for a table.
    pub fn label(self) -> &'static str {
        match self {
            Phase::NextActions => "next actions (actor, eval)",
            Phase::ActorPasses => "next actions beside actor train",
            Phase::CriticForward => "critics forward (train)",
            Phase::CriticBackward => "critics backward + Adam",
            Phase::ActorForward => "actor forward (train)",
            Phase::CriticEvalForward => "critics forward (eval)",
            Phase::CriticEvalBackward => "critics backward to actions",
            Phase::ActorBackward => "actor backward + Adam",
            #[cfg(test)]
            Phase::Test => "test",
        }
    }

    /// The step whose discriminant is `i`.
    fn from_index(i: u8) -> Option<Phase> {
        [
            Phase::NextActions,
            Phase::ActorPasses,
            Phase::CriticForward,
            Phase::CriticBackward,
            Phase::ActorForward,
            Phase::CriticEvalForward,
            Phase::CriticEvalBackward,
            Phase::ActorBackward,
            #[cfg(test)]
            Phase::Test,
        ]
        .into_iter()
        .find(|&p| p as u8 == i)
    }
}

/// Runs of one step, their wall time, and the work of the products made
/// while it ran.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTally {
    /// Runs of the step.
    pub calls: u64,
    /// Their wall time in all (s).
    pub seconds: f64,
    /// The floating-point work of the products made while they ran.
    pub flop: f64,
}

/// What [`recording`] counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Every product, by shape.
    pub products: BTreeMap<Shape, Tally>,
    /// Every step of the updates, in [`Phase`] order.
    pub phases: BTreeMap<Phase, PhaseTally>,
}

impl Recording {
    /// Adds `other`'s counts and times to these.
    pub fn add(&mut self, other: &Recording) {
        for (shape, t) in &other.products {
            let e = self.products.entry(*shape).or_default();
            e.calls += t.calls;
            e.seconds += t.seconds;
        }
        for (phase, t) in &other.phases {
            let e = self.phases.entry(*phase).or_default();
            e.calls += t.calls;
            e.seconds += t.seconds;
            e.flop += t.flop;
        }
    }
}

static ON: AtomicBool = AtomicBool::new(false);
/// The running step's discriminant plus one; 0 between steps.
static CURRENT: AtomicU8 = AtomicU8::new(0);
static TALLIES: Mutex<Recording> = Mutex::new(Recording {
    products: BTreeMap::new(),
    phases: BTreeMap::new(),
});

/// Taken by the crate's tests that run products: a recording counts the
/// products of every thread of the process, so a test running products
/// beside the recording test would add to its counts.
#[cfg(test)]
pub(crate) static PRODUCTS_IN_TESTS: Mutex<()> = Mutex::new(());

fn tallies() -> std::sync::MutexGuard<'static, Recording> {
    TALLIES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Runs `f` as step `p` of an update, timing it while profiling is on.
#[inline]
pub(crate) fn phase<R>(p: Phase, f: impl FnOnce() -> R) -> R {
    if !ON.load(Ordering::Relaxed) {
        return f();
    }
    CURRENT.store(p as u8 + 1, Ordering::Relaxed);
    let t = Instant::now();
    let r = f();
    let s = t.elapsed().as_secs_f64();
    CURRENT.store(0, Ordering::Relaxed);
    let mut tallies = tallies();
    let e = tallies.phases.entry(p).or_default();
    e.calls += 1;
    e.seconds += s;
    r
}

/// A clock reading when profiling is on.
#[inline]
pub(crate) fn start() -> Option<Instant> {
    ON.load(Ordering::Relaxed).then(Instant::now)
}

/// Counts a product begun at `started` (nothing when profiling was off).
#[inline]
pub(crate) fn finish(started: Option<Instant>, shape: Shape) {
    if let Some(t) = started {
        let s = t.elapsed().as_secs_f64();
        let mut tallies = tallies();
        let e = tallies.products.entry(shape).or_default();
        e.calls += 1;
        e.seconds += s;
        let current = CURRENT.load(Ordering::Relaxed);
        if let Some(p) = current.checked_sub(1).and_then(Phase::from_index) {
            tallies.phases.entry(p).or_default().flop += shape.flop();
        }
    }
}

/// Runs `f` with profiling on; its result, the products it made and the
/// steps it ran.
pub fn recording<R>(f: impl FnOnce() -> R) -> (R, Recording) {
    *tallies() = Recording::default();
    ON.store(true, Ordering::Relaxed);
    let r = f();
    ON.store(false, Ordering::Relaxed);
    (r, std::mem::take(&mut *tallies()))
}
