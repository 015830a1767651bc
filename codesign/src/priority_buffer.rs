//! The priority buffer of Algorithm 1: the top-K morphologies of a design.
//!
//! At iteration 0 the buffer is the top-K of the samples. At each later
//! iteration its members are re-evaluated under the current policy, and the
//! new buffer is `Top-K(B_{i−1} ∪ S_i)` over the re-evaluated scores and the
//! new samples' scores. Ties keep the earlier entry (buffer members first,
//! then samples in the order they were proposed), so the result is a pure
//! function of the scores.

use serde::{Deserialize, Serialize};

/// One evaluated morphology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// The point in the unit box.
    pub point: Vec<f64>,
    /// Content hash of its MJCF.
    pub hash: String,
    /// J(π_i, ψ): mean return under the policy that scored it.
    pub score: f64,
}

/// The top-K buffer.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PriorityBuffer {
    /// Capacity K.
    pub capacity: usize,
    /// Members, best first.
    pub members: Vec<Scored>,
}

impl PriorityBuffer {
    /// An empty buffer of capacity `k`.
    pub fn new(k: usize) -> Self {
        Self {
            capacity: k,
            members: Vec::new(),
        }
    }

    /// Replaces the buffer by `Top-K(re-evaluated members ∪ samples)`.
    /// `rescored` must hold the current members with their new scores (empty at iteration 0).
    /// A morphology present twice (same hash) counts once, with its first score.
    pub fn update(&mut self, rescored: Vec<Scored>, samples: &[Scored]) {
        let mut union: Vec<Scored> = Vec::with_capacity(rescored.len() + samples.len());
        for s in rescored.into_iter().chain(samples.iter().cloned()) {
            if !union.iter().any(|u| u.hash == s.hash) {
                union.push(s);
            }
        }
        // Stable sort: ties keep their order (members, then samples).
        union.sort_by(|a, b| b.score.total_cmp(&a.score));
        union.truncate(self.capacity);
        self.members = union;
    }

    /// The best member.
    pub fn best(&self) -> Option<&Scored> {
        self.members.first()
    }

    /// Mean score of the members.
    pub fn mean_score(&self) -> f64 {
        if self.members.is_empty() {
            return f64::NAN;
        }
        self.members.iter().map(|m| m.score).sum::<f64>() / self.members.len() as f64
    }
}
