//! The actor and critic networks on a candle device, built from the
//! agent's [`Mlp`]s for one update, and the squashed Gaussian policy head.
//!
//! Layout and tensor names are the [`Mlp`]'s (`nn/mlp.rs`):
//! `input → [BRN] → (Linear → ReLU → [BRN]) × hidden → Linear`, weights
//! `[in, out]`. A [`Net`] is built either *trainable* (its parameters are
//! candle [`Var`]s, so a loss's backward pass gives their gradients) or
//! *frozen* (plain tensors: gradients flow through it to its input only,
//! which is what the actor loss needs of the critics and what costs half
//! the products).
//!
//! # Sums over rows
//! candle's CPU backend sums over the first dimension with an index
//! division per element, and the backward pass of every broadcast of a
//! per-feature vector over the rows is such a sum: at [512, 512, 256] they
//! took 40 % of an update. A trainable network therefore sums over rows
//! and spreads a vector over rows as products with a vector of ones
//! ([`Rows`]): gemm on the CPU, cuBLAS on a GPU, in both directions of the
//! gradient. A frozen network broadcasts (its per-feature vectors need no
//! gradient, so no backward sum follows).
//!
//! A training-mode pass does not write running statistics: it returns
//! each BRN layer's batch mean and variance ([`BatchStats`]) for the
//! caller to fold into the host network ([`fold_batch_stats`]) with the
//! fused path's formula, or to drop (frozen actor statistics, the
//! finetuning anchor).

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};

use crate::error::Result;
use crate::nn::mlp::{Mlp, Mode};
use crate::nn::squash::{LOG_STD_MAX, LOG_STD_MIN};

/// A network on a device (see the module docs).
pub(crate) struct Net {
    /// One tensor per parameter slot, in [`Mlp::param_slots`] order.
    params: Vec<Tensor>,
    /// The same as [`Var`]s when trainable.
    vars: Vec<Var>,
    /// One tensor per statistics slot, in [`Mlp::stat_slots`] order.
    stats: Vec<Tensor>,
    names: Vec<String>,
    stat_names: Vec<String>,
    hidden: usize,
    batch_norm: bool,
    epsilon: f64,
    /// `(r_max, d_max)` of a training-mode pass (from the host's BRN clock).
    limits: (f32, f32),
}

/// Sums over and spreads along the rows of a batch (see the module docs).
struct Rows {
    /// rows × 1 ones.
    column: Tensor,
    /// 1 × rows ones, over the number of rows (so that a product is a mean).
    mean_row: Tensor,
    /// Whether to use the products (trainable) or broadcasts (frozen).
    products: bool,
}

impl Rows {
    fn new(rows: usize, device: &Device, products: bool) -> Result<Self> {
        Ok(Self {
            column: Tensor::ones((rows, 1), candle_core::DType::F32, device)?,
            mean_row: Tensor::full(1.0 / rows as f32, (1, rows), device)?,
            products,
        })
    }

    /// The mean over rows of `x` (rows × n), as 1 × n.
    fn mean(&self, x: &Tensor) -> Result<Tensor> {
        if self.products {
            Ok(self.mean_row.matmul(x)?)
        } else {
            Ok(x.mean_keepdim(0)?)
        }
    }

    /// `x ⊙ a + c` for per-feature `a`, `c` (1 × n, or absent).
    fn scale_shift(&self, x: &Tensor, a: Option<&Tensor>, c: &Tensor) -> Result<Tensor> {
        if self.products {
            let spread = |v: &Tensor| self.column.matmul(v);
            let y = match a {
                Some(a) => x.mul(&spread(a)?)?,
                None => x.clone(),
            };
            Ok(y.add(&spread(c)?)?)
        } else {
            let y = match a {
                Some(a) => x.broadcast_mul(a)?,
                None => x.clone(),
            };
            Ok(y.broadcast_add(c)?)
        }
    }
}

/// The batch mean and (biased) variance of every BRN layer of a
/// training-mode pass, in layer order (`bn_in`, `bn0`, …).
pub(crate) type BatchStats = Vec<(Tensor, Tensor)>;

impl Net {
    /// `mlp`'s parameters and statistics on `device`; with `trainable`,
    /// its parameters are [`Var`]s.
    pub fn new(mlp: &Mlp, device: &Device, trainable: bool) -> Result<Self> {
        let upload = |data: &[f32], shape: &[usize]| Tensor::from_slice(data, shape, device);
        let mut params = Vec::new();
        let mut vars = Vec::new();
        for s in mlp.param_slots() {
            let t = upload(&mlp.params()[s.range()], &s.shape)?;
            if trainable {
                let v = Var::from_tensor(&t)?;
                params.push(v.as_tensor().clone());
                vars.push(v);
            } else {
                params.push(t);
            }
        }
        let stats = mlp
            .stat_slots()
            .iter()
            .map(|s| upload(&mlp.stats()[s.range()], &s.shape))
            .collect::<candle_core::Result<_>>()?;
        Ok(Self {
            params,
            vars,
            stats,
            names: mlp.param_slots().iter().map(|s| s.name.clone()).collect(),
            stat_names: mlp.stat_slots().iter().map(|s| s.name.clone()).collect(),
            hidden: mlp.spec().hidden.len(),
            batch_norm: mlp.spec().batch_norm,
            epsilon: mlp.brn_config().epsilon as f64,
            limits: mlp.brn_config().limits(mlp.bn_steps()),
        })
    }

    fn param(&self, name: &str) -> &Tensor {
        let i = self.names.iter().position(|n| n == name);
        &self.params[i.expect("every layer's parameters are in the network's slots")]
    }

    fn stat(&self, name: &str) -> &Tensor {
        let i = self.stat_names.iter().position(|n| n == name);
        &self.stats[i.expect("every BRN layer's statistics are in the network's slots")]
    }

    /// A per-feature parameter or statistic as 1 × n.
    fn row(&self, t: &Tensor) -> Result<Tensor> {
        Ok(t.unsqueeze(0)?)
    }

    /// The output for the rows `x`, and in [`Mode::Train`] the batch statistics.
    pub fn forward(&self, x: &Tensor, mode: Mode) -> Result<(Tensor, BatchStats)> {
        let rows = Rows::new(x.dim(0)?, x.device(), !self.vars.is_empty())?;
        let mut batch = Vec::new();
        let mut h = x.clone();
        if self.batch_norm {
            h = self.brn("bn_in", &h, mode, &rows, &mut batch)?;
        }
        for l in 0..self.hidden {
            h = self.linear(&format!("fc{l}"), &h, &rows)?.relu()?;
            if self.batch_norm {
                h = self.brn(&format!("bn{l}"), &h, mode, &rows, &mut batch)?;
            }
        }
        Ok((self.linear("head", &h, &rows)?, batch))
    }

    /// `y = x·W + b`.
    fn linear(&self, name: &str, x: &Tensor, rows: &Rows) -> Result<Tensor> {
        let w = self.param(&format!("{name}.weight"));
        let b = self.row(self.param(&format!("{name}.bias")))?;
        rows.scale_shift(&x.matmul(w)?, None, &b)
    }

    /// Batch renormalisation (see `nn/brn.rs`). Training mode:
    /// `y = (x − μ_B) · γ r / σ_B + (γ d + β)` with `r`, `d` constants of
    /// the gradient; evaluation mode: `y = (x − μ) · γ / σ + β`. Both apply
    /// one per-feature scale and shift, so that the batch-sized work is two
    /// element-wise passes (plus the centring and the variance in training).
    fn brn(
        &self,
        name: &str,
        x: &Tensor,
        mode: Mode,
        rows: &Rows,
        batch: &mut BatchStats,
    ) -> Result<Tensor> {
        let eps = self.epsilon;
        let gamma = self.row(self.param(&format!("{name}.scale")))?;
        let beta = self.row(self.param(&format!("{name}.bias")))?;
        let run_mean = self.row(self.stat(&format!("{name}.mean")))?;
        let run_std = self
            .row(self.stat(&format!("{name}.var")))?
            .affine(1.0, eps)?
            .sqrt()?;
        match mode {
            Mode::Eval => {
                let a = gamma.div(&run_std)?;
                let c = beta.sub(&run_mean.mul(&a)?)?;
                rows.scale_shift(x, Some(&a), &c)
            }
            Mode::Train => {
                let (r_max, d_max) = self.limits;
                let mean = rows.mean(x)?;
                let centred = rows.scale_shift(x, None, &mean.neg()?)?;
                let var = rows.mean(&centred.sqr()?)?;
                let std = var.affine(1.0, eps)?.sqrt()?;
                let r = std
                    .detach()
                    .div(&run_std)?
                    .clamp(1.0 / r_max as f64, r_max as f64)?;
                let d = mean
                    .detach()
                    .sub(&run_mean)?
                    .div(&run_std)?
                    .clamp(-d_max as f64, d_max as f64)?;
                let a = gamma.mul(&r)?.div(&std)?;
                let c = gamma.mul(&d)?.add(&beta)?;
                batch.push((mean.detach().squeeze(0)?, var.detach().squeeze(0)?));
                rows.scale_shift(&centred, Some(&a), &c)
            }
        }
    }

    /// The gradients of a trainable network's parameters in `grads`, flat
    /// in [`Mlp::params`]'s layout, into `out` (zeros where a parameter got
    /// none).
    pub fn flat_grads(&self, grads: &GradStore, out: &mut Vec<f32>) -> Result<()> {
        out.clear();
        for v in &self.vars {
            match grads.get(v.as_tensor()) {
                Some(g) => out.extend(g.flatten_all()?.to_vec1::<f32>()?),
                None => out.extend(std::iter::repeat_n(0.0, v.elem_count())),
            }
        }
        Ok(())
    }
}

/// Moves `mlp`'s running statistics towards a training pass's batch
/// statistics by `1 − momentum`, as the fused pass does (`nn/brn.rs`).
pub(crate) fn fold_batch_stats(mlp: &mut Mlp, batch: &BatchStats) -> Result<()> {
    let m = mlp.brn_config().momentum;
    let names: Vec<String> = mlp.stat_slots().iter().map(|s| s.name.clone()).collect();
    // Statistics slots come in (mean, var) pairs, one pair per BRN layer.
    for (pair, (mean, var)) in names.chunks_exact(2).zip(batch) {
        for (name, value) in pair.iter().zip([mean, var]) {
            let value = value.to_vec1::<f32>()?;
            let running = mlp
                .stat_mut(name)
                .expect("the slot names come from the network");
            for (r, v) in running.iter_mut().zip(&value) {
                *r = m * *r + (1.0 - m) * v;
            }
        }
    }
    Ok(())
}

/// A reparameterised sample `a = tanh(μ + σ ε)` of the squashed Gaussian
/// the actor output `raw` (rows × 2A: means, then log σ clipped to
/// [−20, 2]) describes, with its log-probability per row (rows × 1):
/// `Σ_j −ε²/2 − log σ − ½ log 2π − log(1 − tanh² u)`.
pub(crate) fn sample_squashed(raw: &Tensor, eps: &Tensor) -> Result<(Tensor, Tensor)> {
    let a = eps.dim(1)?;
    let mean = raw.narrow(1, 0, a)?;
    let log_std = raw
        .narrow(1, a, a)?
        .clamp(LOG_STD_MIN as f64, LOG_STD_MAX as f64)?;
    let u = (mean + log_std.exp()?.mul(eps)?)?;
    // log(1 − tanh²u) = 2 (log 2 − u − softplus(−2u)), softplus(x) = max(x, 0) + log(1 + e^−|x|).
    let m2u = u.affine(-2.0, 0.0)?;
    let softplus = (m2u.relu()? + m2u.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?)?;
    let log1m_tanh2 = (u.neg()? - softplus)?.affine(2.0, 2.0 * std::f64::consts::LN_2)?;
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let per_dim = ((eps.sqr()?.affine(-0.5, -half_log_2pi)? - log_std)? - log1m_tanh2)?;
    Ok((u.tanh()?, per_dim.sum_keepdim(1)?))
}

#[cfg(test)]
mod tests {
    //! The network on candle against the fused passes of `nn/mlp.rs`: the
    //! same outputs, input gradients, parameter gradients and running
    //! statistics, with and without batch renormalisation, in both modes.

    use candle_core::{Device, Tensor, Var};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{Net, fold_batch_stats};
    use crate::nn::brn::BrnConfig;
    use crate::nn::mlp::{Mlp, MlpCache, MlpSpec, Mode};

    fn random(n: usize, rng: &mut ChaCha8Rng, scale: f32) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-scale..scale)).collect()
    }

    /// `|got − want| ≤ rel · max|want| + 1e-7` element-wise.
    fn assert_close(what: &str, got: &[f32], want: &[f32], rel: f32) {
        assert_eq!(got.len(), want.len(), "{what}: lengths differ");
        let scale = want.iter().fold(0f32, |m, v| m.max(v.abs()));
        let tol = rel * scale + 1e-7;
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= tol,
                "{what}[{i}]: candle {g}, fused {w} (tolerance {tol:e})"
            );
        }
    }

    #[test]
    fn forward_and_backward_match_the_fused_passes() {
        let _alone = crate::nn::profile::PRODUCTS_IN_TESTS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let (rows, input, output) = (19, 7, 3);
        for batch_norm in [false, true] {
            for warmup_steps in [0, 10] {
                let mut rng = ChaCha8Rng::seed_from_u64(5);
                let brn = BrnConfig {
                    warmup_steps,
                    ..BrnConfig::default()
                };
                let spec = MlpSpec {
                    input,
                    hidden: vec![24, 16],
                    output,
                    batch_norm,
                };
                let mut net = Mlp::new(spec, brn, &mut rng);
                // Running statistics away from (0, 1), so that r and d are not trivial.
                for v in net.stats_mut().iter_mut() {
                    *v = 0.5 + rng.random_range(0.0..1.0f32);
                }
                let x = random(rows * input, &mut rng, 2.0);
                let d_out = random(rows * output, &mut rng, 1.0);
                for mode in [Mode::Train, Mode::Eval] {
                    let mut candle_net = net.clone();
                    let device = Device::Cpu;
                    let on_device = Net::new(&candle_net, &device, true).unwrap();
                    let xt =
                        Var::from_tensor(&Tensor::from_slice(&x, (rows, input), &device).unwrap())
                            .unwrap();
                    let (y, stats) = on_device.forward(xt.as_tensor(), mode).unwrap();
                    let dt = Tensor::from_slice(&d_out, (rows, output), &device).unwrap();
                    let store = (y.clone() * dt)
                        .unwrap()
                        .sum_all()
                        .unwrap()
                        .backward()
                        .unwrap();
                    fold_batch_stats(&mut candle_net, &stats).unwrap();

                    let mut fused = net.clone();
                    let mut cache = MlpCache::default();
                    fused.forward(&x, rows, mode, &mut cache, 1);
                    let mut grads = vec![0f32; fused.num_params()];
                    let mut d_in = vec![0f32; rows * input];
                    let g = (mode == Mode::Train).then_some(&mut grads[..]);
                    fused.backward(&mut cache, &d_out, g, Some(&mut d_in), 1);

                    let tag = format!("batch_norm={batch_norm} warm-up={warmup_steps} {mode:?}");
                    let y = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    assert_close(&format!("{tag} output"), &y, cache.output(), 1e-5);
                    let got_din = store.get(xt.as_tensor()).unwrap();
                    let got_din = got_din.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    assert_close(&format!("{tag} input gradient"), &got_din, &d_in, 1e-4);
                    if mode == Mode::Train {
                        let mut got = Vec::new();
                        on_device.flat_grads(&store, &mut got).unwrap();
                        assert_close(&format!("{tag} parameter gradients"), &got, &grads, 1e-4);
                        assert_close(
                            &format!("{tag} running statistics"),
                            candle_net.stats(),
                            fused.stats(),
                            1e-5,
                        );
                    }
                }
            }
        }
    }
}
