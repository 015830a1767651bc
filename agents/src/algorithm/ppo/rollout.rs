//! The rollout buffer and GAE(λ).
//!
//! Step `t` of env `i` sits at row `t · n_envs + i`. `dones[row]` says the
//! episode ended at that step (terminated or truncated); a truncated
//! step's reward already holds `γ V(final observation)`, so that GAE
//! bootstraps through time limits and not through terminations.

/// One rollout of `n_steps` vector steps on `n_envs` envs.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    /// Vector steps.
    pub n_steps: usize,
    /// Envs.
    pub n_envs: usize,
    /// Normalised observations (rows × obs_dim).
    pub obs: Vec<f32>,
    /// The Gaussian samples `u` behind the actions `tanh(u)` (rows × act_dim).
    pub pre_tanh: Vec<f32>,
    /// Log-probability of `u` under the rollout's policy (the Gaussian
    /// part; the tanh correction cancels in the ratio).
    pub log_prob: Vec<f32>,
    /// Rewards as the learner sees them (scaled, bootstrapped at truncations).
    pub rewards: Vec<f32>,
    /// Whether the episode ended at this step.
    pub dones: Vec<bool>,
    /// Value estimates of `obs`.
    pub values: Vec<f32>,
    /// GAE advantages.
    pub advantages: Vec<f32>,
    /// Value targets (`advantages + values`).
    pub returns: Vec<f32>,
}

impl Rollout {
    /// Transitions held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Fills `advantages` and `returns` by GAE(λ), bootstrapping the last
    /// step from `last_values` (the values of the observations after it).
    pub fn compute_gae(&mut self, last_values: &[f32], gamma: f32, lambda: f32) {
        let (t_max, n) = (self.n_steps, self.n_envs);
        self.advantages = vec![0.0; t_max * n];
        for (i, &last) in last_values.iter().enumerate().take(n) {
            let mut gae = 0.0f32;
            for t in (0..t_max).rev() {
                let row = t * n + i;
                let next_value = if t + 1 == t_max {
                    last
                } else {
                    self.values[row + n]
                };
                let not_done = if self.dones[row] { 0.0 } else { 1.0 };
                let delta = self.rewards[row] + gamma * next_value * not_done - self.values[row];
                gae = delta + gamma * lambda * not_done * gae;
                self.advantages[row] = gae;
            }
        }
        self.returns = self
            .advantages
            .iter()
            .zip(&self.values)
            .map(|(a, v)| a + v)
            .collect();
    }
}

/// `1 − Var(y − ŷ) / Var(y)` (SB3's explained variance; NaN when `y` is constant).
pub fn explained_variance(predicted: &[f32], target: &[f32]) -> f64 {
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64
    };
    let vy = var(&mut target.iter().map(|&y| y as f64));
    let vr = var(&mut target.iter().zip(predicted).map(|(&y, &p)| (y - p) as f64));
    if vy == 0.0 { f64::NAN } else { 1.0 - vr / vy }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_the_recursion_by_hand() {
        // One env, three steps, the episode ends at step 1.
        let mut r = Rollout {
            n_steps: 3,
            n_envs: 1,
            rewards: vec![1.0, 2.0, 3.0],
            dones: vec![false, true, false],
            values: vec![0.5, 0.25, 1.0],
            ..Rollout::default()
        };
        let (g, l) = (0.9f32, 0.8f32);
        r.compute_gae(&[2.0], g, l);
        let d2 = 3.0 + g * 2.0 - 1.0;
        let d1 = 2.0 - 0.25;
        let d0 = 1.0 + g * 0.25 - 0.5;
        let a1 = d1;
        let a0 = d0 + g * l * a1;
        for (got, want) in r.advantages.iter().zip([a0, a1, d2]) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!((r.returns[0] - (a0 + 0.5)).abs() < 1e-6);
    }
}
