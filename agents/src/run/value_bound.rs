//! The range that the critics' soft action values can take, from the
//! rewards seen, γ and α: the trainer logs it beside the critics' mean Q
//! and warns when Q leaves it.
//!
//! SAC and CrossQ learn the *soft* value
//! `Q(s, a) = r + γ E[Q(s', a') − α log π(a'|s')]`: every step after the
//! first adds `γ α H` to the discounted rewards, `H` the policy's entropy.
//! For a tanh-squashed policy on `A` action components, `H ≤ A ln 2` (the
//! uniform distribution on `[−1, 1]^A` has the largest entropy), so with
//! rewards in `[r_min, r_max]` and episodes that may end at any step:
//!
//! ```text
//! Q ≤ max(r_max, r_max / (1 − γ)) + max(0, γ α A ln 2 / (1 − γ))
//! Q ≥ min(r_min, r_min / (1 − γ)) + min(0, γ α H̄ / (1 − γ))
//! ```
//!
//! The lower bound uses the batch's entropy estimate `H̄`, so it is an
//! estimate where the policy's entropy varies between states. With α near
//! 1 (its starting value) and a near-uniform policy, the entropy part
//! dominates: on the fall-recovery task (rewards ≤ 2.25, γ = 0.99, A = 5),
//! the ceiling is 225 + 343 α, and a mean Q of 340 early in a run is the
//! entropy bonus, not a runaway critic.

/// The soft-value range of [`soft_value_range`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueRange {
    /// The least soft value the rewards and the policy's entropy allow.
    pub low: f64,
    /// The largest soft value the rewards and the largest entropy allow.
    pub high: f64,
}

impl ValueRange {
    /// Whether `q` says the critics diverge: above the ceiling by more than
    /// 5 % of the range's width (the critics' mean is a minibatch
    /// estimate), or below the floor by more than the whole width (the
    /// floor is an estimate, and untrained critics start near 0, below
    /// the floor of positive rewards).
    pub fn excludes(&self, q: f64) -> bool {
        let width = (self.high - self.low).abs();
        q > self.high + 0.05 * width || q < self.low - width
    }
}

/// The range of the soft action value for rewards in `rewards` (min,
/// max), discount `gamma`, entropy coefficient `alpha`, `act_dim` squashed
/// action components and the policy's estimated entropy `entropy` (see the
/// module docs); `None` when it is unbounded (γ ≥ 1) or undefined.
pub fn soft_value_range(
    rewards: (f64, f64),
    gamma: f64,
    alpha: f64,
    act_dim: usize,
    entropy: Option<f64>,
) -> Option<ValueRange> {
    let (r_min, r_max) = rewards;
    if !((0.0..1.0).contains(&gamma) && r_min <= r_max && alpha.is_finite()) {
        return None;
    }
    let horizon = 1.0 / (1.0 - gamma);
    let bonus = |h: f64| gamma * alpha * h * horizon;
    let high = r_max.max(r_max * horizon) + bonus(act_dim as f64 * std::f64::consts::LN_2).max(0.0);
    let low = r_min.min(r_min * horizon) + entropy.map_or(0.0, |h| bonus(h).min(0.0));
    Some(ValueRange { low, high })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fall_recovery_ceiling_includes_the_entropy_bonus() {
        let r = soft_value_range((0.0, 2.25), 0.99, 1.0, 5, Some(1.0)).unwrap();
        assert!((r.high - (225.0 + 0.99 * 5.0 * std::f64::consts::LN_2 * 100.0)).abs() < 1e-9);
        assert_eq!(r.low, 0.0);
        assert!(!r.excludes(340.0));
        assert!(r.excludes(600.0));
        assert!(!r.excludes(-500.0));
        assert!(r.excludes(-600.0));
        // Without entropy (α → 0) the ceiling is the return bound.
        let r = soft_value_range((0.0, 2.25), 0.99, 0.0, 5, None).unwrap();
        assert!((r.high - 225.0).abs() < 1e-9);
        assert!(r.excludes(340.0));
    }

    #[test]
    fn negative_rewards_and_entropies_lower_the_floor() {
        let r = soft_value_range((-1.0, -0.5), 0.9, 0.1, 1, Some(-2.0)).unwrap();
        // Rewards of −1 forever: −10; the policy's entropy −2 each step after the first.
        assert!((r.low - (-10.0 + 0.9 * 0.1 * -2.0 * 10.0)).abs() < 1e-9);
        // Episodes may end after one step of −0.5, and entropy adds at most 0.1·0.9·ln 2·10.
        assert!((r.high - (-0.5 + 0.9 * 0.1 * std::f64::consts::LN_2 * 10.0)).abs() < 1e-9);
        assert!(soft_value_range((0.0, 1.0), 1.0, 0.1, 1, None).is_none());
        assert!(soft_value_range((1.0, 0.0), 0.9, 0.1, 1, None).is_none());
    }
}
