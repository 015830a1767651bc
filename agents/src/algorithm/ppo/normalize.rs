//! Running normalisation of observations and rewards, as SB3's
//! `VecNormalize`: a running mean and variance updated batch by batch
//! (Chan et al.'s parallel algorithm, in `f64`), observations mapped to
//! `clip((x − mean) / sqrt(var + 1e-8), ±clip_obs)`, and rewards divided by
//! the running standard deviation of the discounted return.

use serde::{Deserialize, Serialize};

const EPS: f64 = 1e-8;

/// A running mean and variance per component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Mean per component.
    pub mean: Vec<f64>,
    /// Variance per component.
    pub var: Vec<f64>,
    /// Samples seen (starting at 1e-4, as SB3).
    pub count: f64,
}

impl RunningMeanStd {
    /// Mean 0, variance 1, for `dim` components.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Folds in a batch of rows (`x.len()` a multiple of the width).
    pub fn update(&mut self, x: &[f32]) {
        let dim = self.mean.len();
        let n = x.len() / dim.max(1);
        if n == 0 {
            return;
        }
        let mut mean = vec![0f64; dim];
        for row in x.chunks_exact(dim) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let mut var = vec![0f64; dim];
        for row in x.chunks_exact(dim) {
            for ((s, &v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v as f64 - m).powi(2);
            }
        }
        var.iter_mut().for_each(|s| *s /= n as f64);
        let (na, nb) = (self.count, n as f64);
        let total = na + nb;
        for j in 0..dim {
            let delta = mean[j] - self.mean[j];
            let m2 = self.var[j] * na + var[j] * nb + delta * delta * na * nb / total;
            self.mean[j] += delta * nb / total;
            self.var[j] = m2 / total;
        }
        self.count = total;
    }
}

/// The observation normaliser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// The running statistics.
    pub stats: RunningMeanStd,
    /// Whether rollouts still update the statistics (false: fixed, as for
    /// an actor started from a SAC/CrossQ checkpoint).
    pub learning: bool,
    /// Whether observations are normalised at all (false: passed through
    /// with only the clip).
    pub enabled: bool,
}

impl ObsNormalizer {
    /// Fresh statistics for `dim` components.
    pub fn new(dim: usize, enabled: bool) -> Self {
        Self {
            stats: RunningMeanStd::new(dim),
            learning: enabled,
            enabled,
        }
    }

    /// Updates the statistics with `raw` (when learning) and returns it normalised.
    pub fn observe(&mut self, raw: &[f32], clip: f32) -> Vec<f32> {
        if self.enabled && self.learning {
            self.stats.update(raw);
        }
        self.normalize(raw, clip)
    }

    /// `raw` normalised with the current statistics, without updating them.
    pub fn normalize(&self, raw: &[f32], clip: f32) -> Vec<f32> {
        let dim = self.stats.mean.len().max(1);
        raw.iter()
            .enumerate()
            .map(|(i, &x)| {
                let z = if self.enabled {
                    let j = i % dim;
                    ((x as f64 - self.stats.mean[j]) / (self.stats.var[j] + EPS).sqrt()) as f32
                } else {
                    x
                };
                z.clamp(-clip, clip)
            })
            .collect()
    }
}

/// The reward scaler: rewards over the running std of the discounted return.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    /// Statistics of the discounted return.
    pub stats: RunningMeanStd,
    /// Each env's discounted return so far.
    pub returns: Vec<f64>,
    /// Whether rewards are scaled.
    pub enabled: bool,
}

impl RewardScaler {
    /// A scaler for `n_envs` envs.
    pub fn new(n_envs: usize, enabled: bool) -> Self {
        Self {
            stats: RunningMeanStd::new(1),
            returns: vec![0.0; n_envs],
            enabled,
        }
    }

    /// Scales one vector step's rewards (clipped to ±10); `dones` ends
    /// each finished env's return.
    pub fn scale(&mut self, rewards: &[f64], dones: &[bool], gamma: f64) -> Vec<f32> {
        if !self.enabled {
            return rewards.iter().map(|&r| r as f32).collect();
        }
        if self.returns.len() != rewards.len() {
            self.returns = vec![0.0; rewards.len()];
        }
        for (g, &r) in self.returns.iter_mut().zip(rewards) {
            *g = *g * gamma + r;
        }
        let batch: Vec<f32> = self.returns.iter().map(|&g| g as f32).collect();
        self.stats.update(&batch);
        let std = (self.stats.var[0] + EPS).sqrt();
        for (g, &d) in self.returns.iter_mut().zip(dones) {
            if d {
                *g = 0.0;
            }
        }
        rewards
            .iter()
            .map(|&r| (r / std).clamp(-10.0, 10.0) as f32)
            .collect()
    }

    /// Forgets the running returns (the envs restarted).
    pub fn restart(&mut self) {
        self.returns.iter_mut().for_each(|g| *g = 0.0);
    }

    /// The factor rewards are divided by.
    pub fn scale_of_rewards(&self) -> f64 {
        if self.enabled {
            (self.stats.var[0] + EPS).sqrt()
        } else {
            1.0
        }
    }
}
