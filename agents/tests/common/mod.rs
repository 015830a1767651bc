//! Random inputs shared by the agents crate's test files.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use robocraft_agents::Batch;

/// `n` values drawn uniformly from `(-scale, scale)`.
pub fn random(n: usize, rng: &mut ChaCha8Rng, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// A batch of `rows` random transitions with `obs`-wide observations and
/// `act`-wide actions, a fifth of them terminal.
pub fn random_batch(rng: &mut ChaCha8Rng, rows: usize, obs: usize, act: usize) -> Batch {
    Batch {
        rows,
        obs: random(rows * obs, rng, 1.0),
        actions: random(rows * act, rng, 1.0),
        rewards: random(rows, rng, 1.0),
        next_obs: random(rows * obs, rng, 1.0),
        terminated: (0..rows)
            .map(|_| if rng.random_bool(0.2) { 1.0 } else { 0.0 })
            .collect(),
    }
}
