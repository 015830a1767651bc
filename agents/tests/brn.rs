//! Batch renormalisation against its closed form on a fixed batch, in
//! training mode (warm-up, relaxed limits, clipped corrections) and in
//! evaluation mode, and the running-statistics update.

use robocraft_agents::nn::brn::{self, BrnAux, BrnConfig, BrnParams};

const ROWS: usize = 6;
const N: usize = 3;

/// A fixed batch with features on different scales.
fn batch() -> Vec<f32> {
    let cols: [[f64; ROWS]; N] = [
        [0.5, -1.2, 3.3, 0.0, 2.2, -0.7],
        [10.0, 12.5, 9.0, 11.0, 8.5, 13.0],
        [-0.01, 0.02, 0.0, -0.03, 0.05, 0.01],
    ];
    (0..ROWS)
        .flat_map(|r| (0..N).map(move |j| cols[j][r] as f32))
        .collect()
}

/// The published formula in f64: returns (y, new running mean, new running var).
fn closed_form(
    x: &[f32],
    scale: &[f32],
    bias: &[f32],
    rmean: &[f32],
    rvar: &[f32],
    (r_max, d_max): (f64, f64),
    cfg: &BrnConfig,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let eps = cfg.epsilon as f64;
    let m = cfg.momentum as f64;
    let mut y = vec![0.0; ROWS * N];
    let (mut nm, mut nv) = (vec![0.0; N], vec![0.0; N]);
    for j in 0..N {
        let col: Vec<f64> = (0..ROWS).map(|r| x[r * N + j] as f64).collect();
        let mu = col.iter().sum::<f64>() / ROWS as f64;
        let var = col.iter().map(|v| (v - mu).powi(2)).sum::<f64>() / ROWS as f64;
        let sigma = (var + eps).sqrt();
        let run_sigma = (rvar[j] as f64 + eps).sqrt();
        let r = (sigma / run_sigma).clamp(1.0 / r_max, r_max);
        let d = ((mu - rmean[j] as f64) / run_sigma).clamp(-d_max, d_max);
        for (rr, v) in col.iter().enumerate() {
            y[rr * N + j] = scale[j] as f64 * ((v - mu) / sigma * r + d) + bias[j] as f64;
        }
        nm[j] = m * rmean[j] as f64 + (1.0 - m) * mu;
        nv[j] = m * rvar[j] as f64 + (1.0 - m) * var;
    }
    (y, nm, nv)
}

fn assert_close(what: &str, got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let err = (*g as f64 - w).abs();
        assert!(
            err <= tol * (1.0 + w.abs()),
            "{what}[{i}]: got {g}, closed form {w} (error {err:e})"
        );
    }
}

fn run_train(step: u64, rmean: &[f32], rvar: &[f32]) -> (BrnAux, (f32, f32)) {
    let cfg = BrnConfig {
        warmup_steps: 10,
        ramp_steps: 10,
        ..BrnConfig::default()
    };
    let x = batch();
    let scale = [1.5f32, 0.5, -2.0];
    let bias = [0.1f32, -0.2, 0.3];
    let (mut m, mut v) = (rmean.to_vec(), rvar.to_vec());
    let mut y = vec![0.0; ROWS * N];
    let mut aux = BrnAux::default();
    let limits = cfg.limits(step);
    brn::forward_train(
        &x,
        ROWS,
        &BrnParams {
            scale: &scale,
            bias: &bias,
        },
        &mut m,
        &mut v,
        limits,
        &cfg,
        &mut y,
        &mut aux,
        None,
    );
    let (want_y, want_m, want_v) = closed_form(
        &x,
        &scale,
        &bias,
        rmean,
        rvar,
        (limits.0 as f64, limits.1 as f64),
        &cfg,
    );
    assert_close("train output", &y, &want_y, 1e-5);
    assert_close("running mean", &m, &want_m, 1e-6);
    assert_close("running var", &v, &want_v, 1e-6);
    (aux, limits)
}

#[test]
fn warm_up_is_batch_normalisation() {
    // Running statistics far from the batch's: during warm-up r = 1 and d = 0
    // anyway, so the output is plain batch normalisation.
    let (aux, limits) = run_train(3, &[5.0, -5.0, 1.0], &[0.01, 100.0, 4.0]);
    assert_eq!(limits, (1.0, 0.0));
    assert!(
        aux.r.iter().all(|&r| r == 1.0),
        "r during warm-up: {:?}",
        aux.r
    );
    assert!(
        aux.d.iter().all(|&d| d == 0.0),
        "d during warm-up: {:?}",
        aux.d
    );
}

#[test]
fn relaxed_limits_clip_the_corrections() {
    // Half-way through the ramp: r_max = 2, d_max = 2.5. The first feature's
    // running variance is tiny (r would be large), the second's mean far off
    // (d would be large): both are clipped, and the output still matches
    // the closed form.
    let (aux, limits) = run_train(15, &[5.0, -50.0, 0.0], &[0.01, 1.0, 0.002]);
    assert_eq!(limits, (2.0, 2.5));
    assert_eq!(aux.r[0], 2.0, "r of feature 0 is clipped to r_max");
    assert_eq!(aux.d[1], 2.5, "d of feature 1 is clipped to d_max");
    assert!(
        aux.r[2] < 1.0 && aux.r[2] > 0.5,
        "feature 2's r is inside its limits: {}",
        aux.r[2]
    );
}

#[test]
fn full_limits_after_the_ramp() {
    let (_, limits) = run_train(25, &[0.4, 11.0, 0.0], &[2.0, 3.0, 0.001]);
    assert_eq!(limits, (3.0, 5.0));
}

#[test]
fn eval_mode_uses_running_statistics() {
    let cfg = BrnConfig::default();
    let x = batch();
    let scale = [1.5f32, 0.5, -2.0];
    let bias = [0.1f32, -0.2, 0.3];
    let (m, v) = ([0.3f32, 10.5, 0.0], [2.0f32, 3.0, 0.001]);
    // The layer in eval mode with these parameters and statistics, on `rows` rows of `x`.
    let eval = |x: &[f32], rows: usize| {
        let mut y = vec![0.0; rows * N];
        let params = BrnParams {
            scale: &scale,
            bias: &bias,
        };
        brn::forward_eval(x, rows, &params, &m, &v, cfg.epsilon, &mut y);
        y
    };
    let y = eval(&x, ROWS);
    let eps = cfg.epsilon as f64;
    let want: Vec<f64> = (0..ROWS * N)
        .map(|i| {
            let j = i % N;
            scale[j] as f64 * (x[i] as f64 - m[j] as f64) / (v[j] as f64 + eps).sqrt()
                + bias[j] as f64
        })
        .collect();
    assert_close("eval output", &y, &want, 1e-5);
    // Eval mode is per row: one row alone gives the same values.
    let y0 = eval(&x[..N], 1);
    assert_eq!(&y0[..], &y[..N]);
}

#[test]
fn invalid_settings_are_named() {
    let cfg = BrnConfig {
        r_max: 0.5,
        ..BrnConfig::default()
    };
    let e = cfg.validate("agent.brn").unwrap_err().to_string();
    assert!(e.contains("agent.brn.r_max") && e.contains("0.5"), "{e}");
    let cfg = BrnConfig {
        momentum: 1.0,
        ..BrnConfig::default()
    };
    assert!(
        cfg.validate("agent.brn")
            .unwrap_err()
            .to_string()
            .contains("momentum")
    );
}
