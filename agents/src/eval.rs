//! Evaluating policies: episode returns on any [`Env`], and the paper's
//! J(π, ψ) on the fall-recovery task over a seeded set of falls.

use robocraft_env::Env;

use crate::error::Result;
use crate::policy::Policy;

/// Returns of `episodes` episodes of `policy` (deterministic actions when
/// `deterministic`), episode `i` reset with seed `seed + i`.
pub fn episode_returns<E: Env, P: Policy + ?Sized>(
    env: &mut E,
    policy: &P,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(episodes);
    for i in 0..episodes as u64 {
        let (mut obs, _) = env.reset(Some(seed.wrapping_add(i)), None)?;
        let mut ret = 0.0;
        loop {
            let action = policy.act(&obs, 1, deterministic)?;
            let step = env.step(&action)?;
            ret += step.reward;
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        out.push(ret);
    }
    Ok(out)
}

/// Returns of `episodes` episodes of uniformly random actions (the baseline
/// a learner must beat), episode `i` reset with seed `seed + i`.
pub fn random_returns<E: Env>(env: &mut E, episodes: usize, seed: u64) -> Result<Vec<f64>> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6e64);
    let space = env.action_space().clone();
    let mut out = Vec::with_capacity(episodes);
    for i in 0..episodes as u64 {
        env.reset(Some(seed.wrapping_add(i)), None)?;
        let mut ret = 0.0;
        loop {
            let step = env.step(&space.sample(&mut rng))?;
            ret += step.reward;
            if step.done() {
                break;
            }
        }
        out.push(ret);
    }
    Ok(out)
}

/// Mean of a slice (0 for an empty one).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() { 0.0 } else { x.iter().sum::<f64>() / x.len() as f64 }
}
