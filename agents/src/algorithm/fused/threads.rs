//! How the fused update spreads over the learner's threads.
//!
//! The two critics are independent networks applied to the same input:
//! they run as one batched computation, one critic per rayon thread (each
//! critic's products on its half of the threads: one, on two cores), which
//! on two cores beats splitting each product across the cores. Small networks
//! finish a pass faster than threads can hand work over, so below about a
//! million multiply-adds per critic pass the whole update runs on one
//! thread. The results are the same either way: threads change who computes
//! a number, never the order of its sums.

use crate::nn::mlp::Mlp;

/// Multiply-adds of one critic pass below which an update runs on one thread.
const PARALLEL_WORK: usize = 1 << 20;

/// The threads one update runs on.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Threads {
    total: usize,
}

impl Threads {
    /// The threads of an update on `rows` rows through critics like
    /// `critic`, given `threads` learner threads: all of them, or one for
    /// small networks.
    pub fn for_update(rows: usize, critic: &Mlp, threads: usize) -> Self {
        let work = rows * critic.macs_per_row();
        let total = if work < PARALLEL_WORK { 1 } else { threads };
        Self { total }
    }

    /// Every thread of the update (a single network's pass or Adam step).
    pub fn total(self) -> usize {
        self.total
    }

    /// Whether the update runs on more than one thread.
    pub fn parallel(self) -> bool {
        self.total > 1
    }

    /// The threads of each network when two run side by side.
    pub fn per_network(self) -> usize {
        if self.total > 1 {
            (self.total / 2).max(1)
        } else {
            1
        }
    }

    /// Runs `f` on both halves of a pair (the two critics), side by side
    /// when the update has more than one thread.
    pub fn pair<T: Send, R: Send>(self, pair: [T; 2], f: impl Fn(T) -> R + Sync) -> [R; 2] {
        let [a, b] = pair;
        if self.total > 1 {
            let (ra, rb) = rayon::join(|| f(a), || f(b));
            [ra, rb]
        } else {
            [f(a), f(b)]
        }
    }
}
