//! Adam (Kingma & Ba, 2015) over one flat parameter buffer, with its state
//! in the open so that checkpoints can save it.
//!
//! `m ← β1 m + (1 − β1) g`, `v ← β2 v + (1 − β2) g²`,
//! `θ ← θ − lr · m̂ / (√v̂ + ε)` with the bias corrections
//! `m̂ = m / (1 − β1ᵗ)`, `v̂ = v / (1 − β2ᵗ)` — optax's `adam` and PyTorch's
//! `Adam` with no weight decay. (candle-nn's `AdamW` keeps its moments
//! private and decays weights by 0.01 by default; neither suits exact resume.)

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::nn::simd::simd_kernel;

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay (CrossQ uses 0.5).
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Added to `√v̂`.
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

impl AdamConfig {
    /// Checks the values, naming the first bad one (`prefix` is the config path).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let bad = |field: &str, v: f32, allowed: &str| {
            Err(AgentError::setting(format!("{prefix}.{field}"), v, allowed))
        };
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", self.lr, "must be a positive finite number");
        }
        if !(0.0..1.0).contains(&self.beta1) {
            return bad("beta1", self.beta1, "must be in [0, 1)");
        }
        if !(0.0..1.0).contains(&self.beta2) {
            return bad("beta2", self.beta2, "must be in [0, 1)");
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad("eps", self.eps, "must be a positive finite number");
        }
        Ok(())
    }
}

/// The state of Adam for one buffer: the moments and the step count.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub config: AdamConfig,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    /// Zero moments for `n` parameters.
    pub fn new(config: AdamConfig, n: usize) -> Self {
        Self {
            config,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// One step: `params` move against `grads`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        self.step_on(params, grads, 1);
    }

    /// [`Adam::step`] with the buffer cut into one block per thread of the
    /// current rayon pool. The step is element-wise, so the result is the
    /// same on any number of threads.
    pub fn step_on(&mut self, params: &mut [f32], grads: &[f32], threads: usize) {
        use rayon::prelude::*;
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count changed");
        assert_eq!(
            grads.len(),
            self.m.len(),
            "Adam: gradient count differs from the parameters"
        );
        self.t += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.config;
        // Bias corrections in f64 so that they stay exact for long runs.
        let c1 = 1.0 - (beta1 as f64).powf(self.t as f64);
        let c2 = 1.0 - (beta2 as f64).powf(self.t as f64);
        let step = (lr as f64 / c1) as f32;
        let inv_sqrt_c2 = (1.0 / c2.sqrt()) as f32;
        let k = [beta1, beta2, step, inv_sqrt_c2, eps];
        if threads <= 1 {
            adam_kernel(params, grads, &mut self.m, &mut self.v, k);
            return;
        }
        // Blocks of whole cache lines, so that no two threads write one.
        let block = params.len().div_ceil(threads).next_multiple_of(16).max(16);
        params
            .par_chunks_mut(block)
            .zip(grads.par_chunks(block))
            .zip(self.m.par_chunks_mut(block))
            .zip(self.v.par_chunks_mut(block))
            .for_each(|(((p, g), m), v)| adam_kernel(p, g, m, v, k));
    }
}

simd_kernel! {
    /// The element-wise Adam step; `k = [β1, β2, lr / (1 − β1ᵗ), 1 / √(1 − β2ᵗ), ε]`.
    fn adam_kernel(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], k: [f32; 5]) {
        let [b1, b2, step, inv_sqrt_c2, eps] = k;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_c2 + eps);
        }
    }
}
