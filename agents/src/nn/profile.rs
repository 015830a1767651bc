//! Per-shape timing of the learner's matrix products, for `robocraft bench
//! learner`: which products an update makes, how long each takes inside the
//! update, and how fast `gemm` runs the same shape alone.
//!
//! [`linalg::matmul`](crate::nn::linalg::matmul) asks [`start`] for a clock
//! reading and hands it back to [`finish`]; both are a relaxed atomic load
//! while profiling is off, so the products of ordinary training pay nothing
//! measurable. While [`recording`] runs, every product in the process is
//! counted, whichever thread makes it (the bench runs alone).

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::nn::linalg::Op;

/// One kind of product: `c[m×n] (+)= op(a)[m×k] · op(b)[k×n]` on `threads`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) struct Shape {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub a_op: Op,
    pub b_op: Op,
    pub accumulate: bool,
    /// The threads the caller let `gemm` use (1 where two products run side
    /// by side, one per core).
    pub threads: usize,
}

impl Shape {
    /// Floating-point operations of one product.
    pub fn flop(&self) -> f64 {
        2.0 * (self.m * self.n * self.k) as f64
    }
}

/// Calls of one shape and the wall time they took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Tally {
    pub calls: u64,
    pub seconds: f64,
}

static ON: AtomicBool = AtomicBool::new(false);
static TALLIES: Mutex<BTreeMap<Shape, Tally>> = Mutex::new(BTreeMap::new());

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
        let mut tallies = TALLIES.lock().unwrap_or_else(|e| e.into_inner());
        let e = tallies.entry(shape).or_default();
        e.calls += 1;
        e.seconds += s;
    }
}

/// Runs `f` with profiling on; its result and the products it made.
pub(crate) fn recording<R>(f: impl FnOnce() -> R) -> (R, BTreeMap<Shape, Tally>) {
    TALLIES.lock().unwrap_or_else(|e| e.into_inner()).clear();
    ON.store(true, Ordering::Relaxed);
    let r = f();
    ON.store(false, Ordering::Relaxed);
    let tallies = std::mem::take(&mut *TALLIES.lock().unwrap_or_else(|e| e.into_inner()));
    (r, tallies)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::linalg::matmul;

    #[test]
    fn recording_counts_each_shape_and_nothing_outside_it() {
        let (a, b) = (vec![1f32; 6 * 4], vec![1f32; 4 * 3]);
        let mut c = vec![0f32; 6 * 3];
        matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
        let ((), tallies) = recording(|| {
            for _ in 0..3 {
                matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
            }
            matmul(3, 6, 4, &b, Op::T, &a, Op::T, &mut c, true, 1);
        });
        matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
        let plain = Shape {
            m: 6,
            n: 3,
            k: 4,
            a_op: Op::N,
            b_op: Op::N,
            accumulate: false,
            threads: 1,
        };
        assert_eq!(tallies[&plain].calls, 3);
        let transposed = Shape {
            m: 3,
            n: 6,
            a_op: Op::T,
            b_op: Op::T,
            accumulate: true,
            ..plain
        };
        assert_eq!(tallies[&transposed].calls, 1);
        assert_eq!(plain.flop(), 144.0);
    }
}
