//! Which falls each score of a co-design run is measured on.
//!
//! Scores are mean returns over seeded falls, and a search that scores every
//! morphology on the same few falls finds the morphologies that happen to
//! suit those falls (measured before this schedule: in-loop best 32-34 on 4
//! fixed falls against 8.8-9.4 for the same morphologies on 12 others). So:
//!
//! * **search** falls are drawn per iteration from a seeded stream: every
//!   score that one Top-K compares (the iteration's samples and the
//!   re-scored buffer) is on the same falls, and the next iteration draws new
//!   ones, so a morphology that was lucky once loses its luck when it is
//!   re-scored;
//! * **guard** falls (for `accept = "if_better"`) are another per-iteration
//!   stream;
//! * **selection** falls (`select_episodes`) score ψ0 and the final
//!   buffer under πN once more, to pick ψN;
//! * the **held-out** falls of the four final evaluations are a set of their
//!   own, disjoint from every fall the search, the guard, the selection or the finetuning
//!   (the env's training pool, [`FallConfig::seed`]) saw.
//!
//! A set is named by the seed [`evaluate_batched`] takes; [`FallSet::fall_ids`]
//! lists its falls, so the disjointness is checkable from a run's files.
//!
//! [`FallConfig::seed`]: robocraft_env::fall_recovery::FallConfig::seed
//! [`evaluate_batched`]: robocraft_env::fall_recovery::evaluate_batched

use robocraft_env::fall_recovery::FallId;
use robocraft_env::fall_recovery::evaluation_episode;
use serde::{Deserialize, Serialize};

/// A seeded set of evaluation falls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FallSet {
    /// The set's seed (what [`robocraft_env::fall_recovery::evaluate_batched`] takes).
    pub seed: u64,
    /// Number of falls.
    pub episodes: usize,
}

impl FallSet {
    /// The falls of the set, in order.
    pub fn fall_ids(&self) -> Vec<FallId> {
        (0..self.episodes as u64)
            .map(|i| evaluation_episode(self.seed, i).1)
            .collect()
    }
}

/// The streams of a run's fall sets.
#[derive(Clone, Copy, Debug)]
pub enum Stream {
    /// Search evaluations of one iteration.
    Search,
    /// Guard evaluations of one iteration.
    Guard,
    /// The selection of ψN among ψ0 and the final buffer.
    Select,
    /// The held-out falls of the final evaluations.
    HeldOut,
}

/// The seed of `stream`'s set for `iteration` of a run seeded `run_seed`
/// (splitmix64 of both: nearby seeds and iterations give unrelated sets).
pub fn set_seed(run_seed: u64, stream: Stream, iteration: usize) -> u64 {
    let tag = match stream {
        Stream::Search => 0x5EA2_C400_0000_0000u64,
        Stream::Guard => 0x6A2D_0000_0000_0000,
        Stream::HeldOut => 0x0E1D_0000_0000_0000,
        Stream::Select => 0x5E1E_C700_0000_0000,
    };
    splitmix(splitmix(run_seed ^ tag) ^ iteration as u64)
}

fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
