//! Box spaces: the bounds of observations and actions, as in Gymnasium's `Box`.

use rand::Rng;

use crate::error::{EnvError, Result};

/// A box in ℝⁿ with per-component bounds (`low[i] <= x[i] <= high[i]`).
/// Unbounded components use `f32::INFINITY` / `f32::NEG_INFINITY`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoxSpace {
    /// Lower bound of each component.
    pub low: Vec<f32>,
    /// Upper bound of each component.
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// A box from its bounds. Panics only on programmer error (lengths differ).
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Self {
        assert_eq!(
            low.len(),
            high.len(),
            "BoxSpace bounds must have one length"
        );
        Self { low, high }
    }

    /// The same bounds `[low, high]` on each of `n` components.
    pub fn uniform(n: usize, low: f32, high: f32) -> Self {
        Self::new(vec![low; n], vec![high; n])
    }

    /// Number of components.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` has the right length and lies inside the bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (lo, hi))| v >= lo && v <= hi)
    }

    /// A uniform sample (components with an infinite bound are drawn from a
    /// standard normal around the finite bound, or around 0).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f32> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&lo, &hi)| {
                if lo.is_finite() && hi.is_finite() {
                    lo + (hi - lo) * rng.random::<f32>()
                } else {
                    let z: f32 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng);
                    if lo.is_finite() {
                        lo + z.abs()
                    } else if hi.is_finite() {
                        hi - z.abs()
                    } else {
                        z
                    }
                }
            })
            .collect()
    }

    /// Checks that `action` fits this space's length and is finite
    /// (values outside the bounds are allowed: envs clip them).
    pub fn validate_action(&self, action: &[f32]) -> Result<()> {
        if action.len() != self.dim() {
            return Err(EnvError::ActionLength {
                expected: self.dim(),
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnvError::NonFiniteAction { index, value });
        }
        Ok(())
    }

    /// Clips `x` into the box, component by component.
    pub fn clip(&self, x: &mut [f32]) {
        for (v, (lo, hi)) in x.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *v = v.clamp(*lo, *hi);
        }
    }
}
