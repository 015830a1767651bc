//! Batch renormalisation (Ioffe, 2017), as CrossQ uses it in the actor and
//! the critics.
//!
//! For a batch `x` (rows × features) with batch mean `μ_B`, biased batch
//! variance `σ²_B`, `σ_B = √(σ²_B + ε)`, and running statistics `μ`, `σ² `
//! (`σ = √(σ² + ε)`), the training-mode output is
//!
//! ```text
//! x̂ = (x − μ_B) / σ_B · r + d,   r = clip(σ_B / σ, 1/r_max, r_max),
//!                                d = clip((μ_B − μ) / σ, −d_max, d_max),
//! y  = γ x̂ + β,
//! ```
//!
//! with `r` and `d` treated as constants by the gradient. With `r = 1, d = 0`
//! this is batch normalisation; the limits start there and are relaxed to
//! `r_max`, `d_max` after a warm-up (see [`BrnConfig::limits`]). Evaluation
//! mode uses the running statistics: `y = γ (x − μ) / σ + β`. Each training
//! forward moves the running statistics towards the batch's by
//! `1 − momentum`.
//!
//! This is the published formula; sbx's JAX version folds `r`, `d` into a
//! mean and variance handed to a plain normaliser, which places `ε` slightly
//! differently (a relative difference of order `ε / σ²_B`).
//!
//! The functions work on one layer's row-major slices; `mlp.rs` calls
//! them. Per-feature values of the forward pass (`μ_B`, `1/σ_B`, `r`, `d`)
//! are kept for the backward pass, which recomputes `(x − μ_B) / σ_B` from
//! the layer input rather than reading it back: the same operations on the
//! same values give the same bits, and a stored copy would cost a write and
//! a read of a batch-sized array per layer.

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::nn::simd::simd_kernel;

/// Settings of every batch-renormalisation layer of a network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BrnConfig {
    /// Running statistics move by `1 − momentum` towards each batch's.
    pub momentum: f32,
    /// Added to the variances before the square root.
    pub epsilon: f32,
    /// Largest correction of the scale once warmed up.
    pub r_max: f32,
    /// Largest correction of the shift once warmed up.
    pub d_max: f32,
    /// Training steps of plain batch normalisation (`r = 1, d = 0`) first.
    pub warmup_steps: u64,
    /// Then the limits grow linearly from (1, 0) to (`r_max`, `d_max`) over
    /// this many steps (0: at once, as sbx does).
    pub ramp_steps: u64,
}

impl Default for BrnConfig {
    /// sbx's CrossQ settings: momentum 0.99, ε = 1e-3, r_max 3, d_max 5,
    /// batch normalisation for the first 100 000 steps.
    fn default() -> Self {
        Self {
            momentum: 0.99,
            epsilon: 1e-3,
            r_max: 3.0,
            d_max: 5.0,
            warmup_steps: 100_000,
            ramp_steps: 0,
        }
    }
}

impl BrnConfig {
    /// `(r_max, d_max)` in force at training step `step` (0-based count of
    /// training-mode forwards of the network).
    pub fn limits(&self, step: u64) -> (f32, f32) {
        if step < self.warmup_steps {
            return (1.0, 0.0);
        }
        let into = step - self.warmup_steps;
        if self.ramp_steps == 0 || into >= self.ramp_steps {
            return (self.r_max, self.d_max);
        }
        let t = into as f32 / self.ramp_steps as f32;
        (1.0 + t * (self.r_max - 1.0), t * self.d_max)
    }

    /// Checks the values, naming the first bad one (`prefix` is the config path).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let bad = |field: &str, v: f32, allowed: &str| {
            Err(AgentError::setting(format!("{prefix}.{field}"), v, allowed))
        };
        if !(0.0..1.0).contains(&self.momentum) {
            return bad("momentum", self.momentum, "must be in [0, 1)");
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad("epsilon", self.epsilon, "must be a positive finite number");
        }
        if !(self.r_max.is_finite() && self.r_max >= 1.0) {
            return bad("r_max", self.r_max, "must be a finite number >= 1");
        }
        if !(self.d_max.is_finite() && self.d_max >= 0.0) {
            return bad("d_max", self.d_max, "must be a finite number >= 0");
        }
        Ok(())
    }
}

/// Per-feature values of a training forward kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct BrnAux {
    /// The batch mean `μ_B`.
    pub mean: Vec<f32>,
    /// `1 / σ_B`.
    pub inv_std: Vec<f32>,
    /// The scale correction `r`.
    pub r: Vec<f32>,
    /// The shift correction `d`.
    pub d: Vec<f32>,
}

impl BrnAux {
    fn resize(&mut self, n: usize) {
        self.mean.resize(n, 0.0);
        self.inv_std.resize(n, 0.0);
        self.r.resize(n, 0.0);
        self.d.resize(n, 0.0);
    }
}

/// A layer's parameters and running statistics, borrowed from a network.
pub struct BrnParams<'a> {
    /// γ (features).
    pub scale: &'a [f32],
    /// β (features).
    pub bias: &'a [f32],
}

simd_kernel! {
    /// Per-feature sums of squared deviations from `mean` (rows × n).
    fn centred_squares(x: &[f32], rows: usize, mean: &[f32], out: &mut [f32]) {
        let n = mean.len();
        let out = &mut out[..n];
        out.fill(0.0);
        for row in x[..rows * n].chunks_exact(n) {
            for ((o, v), m) in out.iter_mut().zip(row).zip(mean) {
                let c = v - m;
                *o += c * c;
            }
        }
    }
}

/// `x̂ = (x − μ_B) · (1/σ_B)`: the one expression every kernel below uses
/// for it, so that the forward and backward passes see the same values.
#[inline(always)]
fn normalised(x: f32, mean: f32, inv_std: f32) -> f32 {
    (x - mean) * inv_std
}

simd_kernel! {
    /// `y = x̂ · a + c` with `x̂ = (x − mean) · inv_std`, row by row.
    fn normalise_rows(x: &[f32], rows: usize, mean: &[f32], inv_std: &[f32], a: &[f32], c: &[f32], y: &mut [f32]) {
        let n = mean.len();
        let (inv_std, a, c) = (&inv_std[..n], &a[..n], &c[..n]);
        for (xr, yr) in x[..rows * n].chunks_exact(n).zip(y[..rows * n].chunks_exact_mut(n)) {
            for ((((xv, yv), m), s), (av, cv)) in xr.iter().zip(yr.iter_mut()).zip(mean).zip(inv_std).zip(a.iter().zip(c)) {
                *yv = normalised(*xv, *m, *s) * av + cv;
            }
        }
    }
}

simd_kernel! {
    /// `y = x · a + c`, row by row.
    fn affine_rows(x: &[f32], rows: usize, a: &[f32], c: &[f32], y: &mut [f32]) {
        let n = a.len();
        let c = &c[..n];
        for (xr, yr) in x[..rows * n].chunks_exact(n).zip(y[..rows * n].chunks_exact_mut(n)) {
            for (((xv, yv), av), cv) in xr.iter().zip(yr.iter_mut()).zip(a).zip(c) {
                *yv = xv * av + cv;
            }
        }
    }
}

simd_kernel! {
    /// Per-feature `Σ dy` and `Σ dy · x̂`, with `x̂` from `x`.
    fn grad_sums(dy: &[f32], x: &[f32], rows: usize, mean: &[f32], inv_std: &[f32], s1: &mut [f32], s2: &mut [f32]) {
        let n = s1.len();
        let (mean, inv_std, s2) = (&mean[..n], &inv_std[..n], &mut s2[..n]);
        s1.fill(0.0);
        s2.fill(0.0);
        for (dr, xr) in dy[..rows * n].chunks_exact(n).zip(x[..rows * n].chunks_exact(n)) {
            for ((((a, b), d), xv), (m, s)) in s1.iter_mut().zip(s2.iter_mut()).zip(dr).zip(xr).zip(mean.iter().zip(inv_std)) {
                *a += d;
                *b += d * normalised(*xv, *m, *s);
            }
        }
    }
}

simd_kernel! {
    /// `dx = k (dy − m1 − x̂ m2)`, row by row, with `x̂` from `x`.
    #[allow(clippy::too_many_arguments, reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop")]
    fn renorm_grad_rows(dy: &[f32], x: &[f32], rows: usize, mean: &[f32], inv_std: &[f32], k: &[f32], m1: &[f32], m2: &[f32], dx: &mut [f32]) {
        let n = k.len();
        let (mean, inv_std, m1, m2) = (&mean[..n], &inv_std[..n], &m1[..n], &m2[..n]);
        for ((dr, xr), gr) in dy[..rows * n].chunks_exact(n).zip(x[..rows * n].chunks_exact(n)).zip(dx[..rows * n].chunks_exact_mut(n)) {
            for ((((d, xv), g), (m, s)), (kv, (a, b))) in dr.iter().zip(xr).zip(gr.iter_mut()).zip(mean.iter().zip(inv_std)).zip(k.iter().zip(m1.iter().zip(m2))) {
                *g = kv * (d - a - normalised(*xv, *m, *s) * b);
            }
        }
    }
}

simd_kernel! {
    /// [`renorm_grad_rows`] for an input `x` that is a ReLU's output,
    /// followed by that ReLU's mask (the gradient is kept where `x > 0`),
    /// with the column sums of the result (the bias gradient of the linear
    /// layer below) in `sums`.
    #[allow(clippy::too_many_arguments, reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop")]
    fn renorm_grad_rows_masked(dy: &[f32], x: &[f32], rows: usize, mean: &[f32], inv_std: &[f32], k: &[f32], m1: &[f32], m2: &[f32], dx: &mut [f32], sums: &mut [f32]) {
        let n = k.len();
        let (mean, inv_std, m1, m2, sums) = (&mean[..n], &inv_std[..n], &m1[..n], &m2[..n], &mut sums[..n]);
        sums.fill(0.0);
        for ((dr, xr), gr) in dy[..rows * n].chunks_exact(n).zip(x[..rows * n].chunks_exact(n)).zip(dx[..rows * n].chunks_exact_mut(n)) {
            for (((((d, xv), g), (m, s)), (kv, (a, b))), sum) in dr.iter().zip(xr).zip(gr.iter_mut()).zip(mean.iter().zip(inv_std)).zip(k.iter().zip(m1.iter().zip(m2))).zip(sums.iter_mut()) {
                let v = kv * (d - a - normalised(*xv, *m, *s) * b);
                let v = if *xv > 0.0 { v } else { 0.0 };
                *g = v;
                *sum += v;
            }
        }
    }
}

/// Training-mode forward: normalises `x` (rows × n) with the batch
/// statistics and the `(r_max, d_max)` limits, writes the output `y`, keeps
/// `μ_B, 1/σ_B, r, d` in `aux`, and updates the running mean and variance. `sums`, when given, are the column sums of `x`
/// (computed by the caller's previous pass).
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop"
)]
pub fn forward_train(
    x: &[f32],
    rows: usize,
    p: &BrnParams,
    running_mean: &mut [f32],
    running_var: &mut [f32],
    limits: (f32, f32),
    cfg: &BrnConfig,
    y: &mut [f32],
    aux: &mut BrnAux,
    sums: Option<&[f32]>,
) {
    let n = p.scale.len();
    aux.resize(n);
    let inv_rows = 1.0 / rows as f32;
    // Two passes (mean, then centred squares) keep the variance accurate in f32.
    let mut mean = vec![0f32; n];
    match sums {
        Some(s) => mean.copy_from_slice(&s[..n]),
        None => crate::nn::linalg::column_sums(x, rows, n, &mut mean),
    }
    mean.iter_mut().for_each(|m| *m *= inv_rows);
    let mut var = vec![0f32; n];
    centred_squares(x, rows, &mean, &mut var);
    var.iter_mut().for_each(|v| *v *= inv_rows);

    let (r_max, d_max) = limits;
    // Per-feature affine map: y = x̂ · a + c with a = γ r, c = γ d + β.
    let mut a = vec![0f32; n];
    let mut c = vec![0f32; n];
    for j in 0..n {
        let std = (var[j] + cfg.epsilon).sqrt();
        let run_std = (running_var[j] + cfg.epsilon).sqrt();
        let r = (std / run_std).clamp(1.0 / r_max, r_max);
        let d = ((mean[j] - running_mean[j]) / run_std).clamp(-d_max, d_max);
        aux.inv_std[j] = 1.0 / std;
        aux.r[j] = r;
        aux.d[j] = d;
        a[j] = p.scale[j] * r;
        c[j] = p.scale[j] * d + p.bias[j];
    }
    normalise_rows(x, rows, &mean, &aux.inv_std, &a, &c, y);
    let m = cfg.momentum;
    for j in 0..n {
        running_mean[j] = m * running_mean[j] + (1.0 - m) * mean[j];
        running_var[j] = m * running_var[j] + (1.0 - m) * var[j];
    }
    aux.mean.copy_from_slice(&mean);
}

/// The per-feature map `y = a x + c` a layer computes at inference:
/// `a = γ / sqrt(σ² + ε)`, `c = β − μ a` (also how an ONNX export writes it
/// and how an import reads `BatchNormalization`).
pub fn inference_affine(
    scale: &[f32],
    bias: &[f32],
    running_mean: &[f32],
    running_var: &[f32],
    eps: f32,
) -> (Vec<f32>, Vec<f32>) {
    let a: Vec<f32> = scale
        .iter()
        .zip(running_var)
        .map(|(g, v)| g / (v + eps).sqrt())
        .collect();
    let c: Vec<f32> = (0..a.len())
        .map(|j| bias[j] - running_mean[j] * a[j])
        .collect();
    (a, c)
}

/// Evaluation-mode forward: `y = γ (x − μ) / σ + β` with the running statistics.
pub fn forward_eval(
    x: &[f32],
    rows: usize,
    p: &BrnParams,
    running_mean: &[f32],
    running_var: &[f32],
    eps: f32,
    y: &mut [f32],
) {
    let (a, c) = inference_affine(p.scale, p.bias, running_mean, running_var, eps);
    affine_rows(x, rows, &a, &c, y);
}

/// Training-mode backward: from `dy` (rows × n) and the forward pass's
/// input `x` computes `dγ`, `dβ` and the gradient with respect to the layer
/// input, `dx`, through the batch statistics (with `r`, `d` held constant).
/// With `relu_bias_grad = Some(db)`, `x` is the output of a ReLU: `dx` is
/// also taken through it, and its column sums (the bias gradient of the
/// linear layer below) go to `db`.
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop"
)]
pub fn backward_train(
    dy: &[f32],
    x: &[f32],
    rows: usize,
    scale: &[f32],
    aux: &BrnAux,
    dscale: &mut [f32],
    dbias: &mut [f32],
    dx: &mut [f32],
    relu_bias_grad: Option<&mut [f32]>,
) {
    let n = scale.len();
    let (mean, inv_std) = (&aux.mean, &aux.inv_std);
    // S1 = Σ dy, S2 = Σ dy·x̂ per feature.
    let mut s1 = vec![0f32; n];
    let mut s2 = vec![0f32; n];
    grad_sums(dy, x, rows, mean, inv_std, &mut s1, &mut s2);
    for j in 0..n {
        dbias[j] = s1[j];
        dscale[j] = aux.r[j] * s2[j] + aux.d[j] * s1[j];
    }
    // dx = (γ r / σ_B) (dy − mean(dy) − x̂ mean(dy x̂)).
    let inv_rows = 1.0 / rows as f32;
    let k: Vec<f32> = (0..n)
        .map(|j| scale[j] * aux.r[j] * aux.inv_std[j])
        .collect();
    let m1: Vec<f32> = s1.iter().map(|s| s * inv_rows).collect();
    let m2: Vec<f32> = s2.iter().map(|s| s * inv_rows).collect();
    match relu_bias_grad {
        Some(db) => renorm_grad_rows_masked(dy, x, rows, mean, inv_std, &k, &m1, &m2, dx, db),
        None => renorm_grad_rows(dy, x, rows, mean, inv_std, &k, &m1, &m2, dx),
    }
}

/// Evaluation-mode backward to the input: `dx = dy · γ / σ`.
pub fn backward_eval(
    dy: &[f32],
    rows: usize,
    scale: &[f32],
    running_var: &[f32],
    eps: f32,
    dx: &mut [f32],
) {
    let n = scale.len();
    let a: Vec<f32> = (0..n)
        .map(|j| scale[j] / (running_var[j] + eps).sqrt())
        .collect();
    let zero = vec![0f32; n];
    affine_rows(dy, rows, &a, &zero, dx);
}
