//! The tanh-squashed diagonal Gaussian policy head of SAC.
//!
//! The actor outputs `2·A` values per row: the means `μ` and the log standard
//! deviations `log σ` (clipped to [−20, 2], as SB3 and sbx do). An action is
//! `a = tanh(u)` with `u = μ + σ ε`, `ε ~ N(0, 1)` (reparameterised, so the
//! gradient flows through `μ` and `σ`), and
//!
//! ```text
//! log π(a|s) = Σ_j [ −ε_j²/2 − log σ_j − ½ log 2π − log(1 − tanh²(u_j)) ],
//! log(1 − tanh²(u)) = 2 (log 2 − u − softplus(−2u))   (stable for large |u|).
//! ```
//!
//! The deterministic action is `tanh(μ)`. Actions live in [−1, 1]; the
//! agent scales them to the env's bounds.

/// Lower clip of the log standard deviation.
pub const LOG_STD_MIN: f32 = -20.0;
/// Upper clip of the log standard deviation.
pub const LOG_STD_MAX: f32 = 2.0;

const HALF_LOG_2PI: f32 = 0.918_938_5;
const LN_2: f32 = std::f32::consts::LN_2;

#[inline]
fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `log(1 − tanh²(u))`, stable.
#[inline]
pub fn log1m_tanh2(u: f32) -> f32 {
    2.0 * (LN_2 - u - softplus(-2.0 * u))
}

/// Samples actions for `rows` rows of actor output `raw` (rows × 2A) with
/// the standard normal draws `eps` (rows × A). Writes the actions (rows × A)
/// and their log-probabilities (rows).
pub fn sample(
    raw: &[f32],
    rows: usize,
    act_dim: usize,
    eps: &[f32],
    actions: &mut [f32],
    log_prob: &mut [f32],
) {
    for r in 0..rows {
        let out = &raw[r * 2 * act_dim..(r + 1) * 2 * act_dim];
        let (mean, log_std) = out.split_at(act_dim);
        let mut lp = 0.0f32;
        for j in 0..act_dim {
            let ls = log_std[j].clamp(LOG_STD_MIN, LOG_STD_MAX);
            let e = eps[r * act_dim + j];
            let u = mean[j] + ls.exp() * e;
            actions[r * act_dim + j] = u.tanh();
            lp += -0.5 * e * e - ls - HALF_LOG_2PI - log1m_tanh2(u);
        }
        log_prob[r] = lp;
    }
}

/// The deterministic actions `tanh(μ)`.
pub fn deterministic(raw: &[f32], rows: usize, act_dim: usize, actions: &mut [f32]) {
    for r in 0..rows {
        let mean = &raw[r * 2 * act_dim..r * 2 * act_dim + act_dim];
        for j in 0..act_dim {
            actions[r * act_dim + j] = mean[j].tanh();
        }
    }
}

/// Backward through [`sample`]: from the gradient with respect to the
/// actions (`d_actions`, rows × A) and to each row's log-probability (the
/// same `d_log_prob` for every row, as in a mean), writes the gradient with
/// respect to the actor output (rows × 2A).
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop"
)]
pub fn backward(
    raw: &[f32],
    eps: &[f32],
    rows: usize,
    act_dim: usize,
    d_actions: &[f32],
    d_log_prob: f32,
    d_raw: &mut [f32],
) {
    for r in 0..rows {
        let out = &raw[r * 2 * act_dim..(r + 1) * 2 * act_dim];
        let (mean, log_std) = out.split_at(act_dim);
        let d = &mut d_raw[r * 2 * act_dim..(r + 1) * 2 * act_dim];
        for j in 0..act_dim {
            let ls_raw = log_std[j];
            let ls = ls_raw.clamp(LOG_STD_MIN, LOG_STD_MAX);
            let std = ls.exp();
            let e = eps[r * act_dim + j];
            let u = mean[j] + std * e;
            let a = u.tanh();
            // d/du of −log(1 − tanh²u) is 2 tanh u.
            let du = d_actions[r * act_dim + j] * (1.0 - a * a) + d_log_prob * 2.0 * a;
            d[j] = du;
            // log σ enters through u (σ ε) and through −log σ; the clip stops the gradient.
            d[act_dim + j] = if (LOG_STD_MIN..=LOG_STD_MAX).contains(&ls_raw) {
                du * std * e - d_log_prob
            } else {
                0.0
            };
        }
    }
}
