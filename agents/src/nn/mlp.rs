//! The multi-layer perceptron of the actor and the critics, with its
//! forward and backward passes written out by hand.
//!
//! Layout: `input → [BRN] → (Linear → ReLU → [BRN]) × hidden → Linear`, the
//! batch-renormalisation layers ([`crate::nn::brn`]) present when the spec asks
//! for them (CrossQ), as in sbx's CrossQ networks. Weights are stored
//! `[in, out]` row-major (flax's convention), so a layer is `y = x·W + b`.
//!
//! All parameters of a network live in one flat `f32` buffer (and its
//! running statistics in a second one), each tensor at a fixed offset
//! listed by [`Mlp::param_slots`] / [`Mlp::stat_slots`]. A gradient buffer
//! has the same layout, so Adam walks one slice instead of one tensor at a
//! time, and checkpoints name every tensor.
//!
//! A forward pass fills an [`MlpCache`] (the activations the backward pass
//! needs, plus scratch), reused from one update to the next so that an
//! update allocates almost nothing.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::brn::{self, BrnAux, BrnConfig, BrnParams};
use crate::nn::linalg::{self, Op, matmul};

/// The shape of a network.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// Input width.
    pub input: usize,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Output width.
    pub output: usize,
    /// Batch renormalisation on the input and after every hidden ReLU.
    pub batch_norm: bool,
}

/// Where one named tensor lives in a flat buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSlot {
    /// Name, e.g. `fc0.weight`, `bn_in.mean`.
    pub name: String,
    /// Shape (`[in, out]` for weights).
    pub shape: Vec<usize>,
    /// First index in the buffer.
    pub offset: usize,
}

impl TensorSlot {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the tensor is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The index range in the buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

fn find_slot(slots: &[TensorSlot], name: &str) -> Option<std::ops::Range<usize>> {
    slots.iter().find(|s| s.name == name).map(TensorSlot::range)
}

/// Offsets of one batch-renormalisation layer.
#[derive(Clone, Copy, Debug)]
struct BnIdx {
    scale: usize,
    bias: usize,
    mean: usize,
    var: usize,
}

/// Offsets of one linear layer (and the BRN after it, for hidden layers).
#[derive(Clone, Copy, Debug)]
struct LayerIdx {
    input: usize,
    output: usize,
    w: usize,
    b: usize,
    bn: Option<BnIdx>,
}

/// Whether a forward pass uses batch statistics (and updates the running ones).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Batch statistics; running statistics updated; gradients available.
    Train,
    /// Running statistics; gradients with respect to the input available.
    Eval,
}

/// One network (see the module docs).
#[derive(Clone, Debug)]
pub struct Mlp {
    spec: MlpSpec,
    brn: BrnConfig,
    params: Vec<f32>,
    stats: Vec<f32>,
    bn_steps: u64,
    param_slots: Vec<TensorSlot>,
    stat_slots: Vec<TensorSlot>,
    bn_in: Option<BnIdx>,
    layers: Vec<LayerIdx>,
}

/// Activations of one layer kept for the backward pass.
#[derive(Clone, Debug, Default)]
struct LayerCache {
    /// ReLU output (rows × out); the head's output for the last layer.
    h: Vec<f32>,
    /// BRN output (the next layer's input) when the layer has BRN.
    y: Vec<f32>,
    aux: BrnAux,
    /// Column sums of `h` (train mode with BRN).
    sums: Vec<f32>,
}

/// The activations of a forward pass and scratch for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct MlpCache {
    mode: Option<Mode>,
    rows: usize,
    input: Vec<f32>,
    in_y: Vec<f32>,
    in_aux: BrnAux,
    layers: Vec<LayerCache>,
    buf_a: Vec<f32>,
    buf_b: Vec<f32>,
}

impl MlpCache {
    /// The network output of the last forward pass (rows × output).
    pub fn output(&self) -> &[f32] {
        self.layers.last().map(|l| &l.h[..]).unwrap_or(&[])
    }

    /// Rows of the last forward pass.
    pub fn rows(&self) -> usize {
        self.rows
    }
}

/// The caches of an evaluation-mode pass split by rows
/// ([`Mlp::forward_eval_split`]), and its output gathered in row order.
#[derive(Clone, Debug, Default)]
pub struct SplitEvalCache {
    parts: Vec<MlpCache>,
    output: Vec<f32>,
}

impl SplitEvalCache {
    /// The network output of the last pass (rows × output).
    pub fn output(&self) -> &[f32] {
        &self.output
    }
}

fn grow(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

impl Mlp {
    /// A network with LeCun-uniform weights (`U(±√(3/fan_in))`, the variance
    /// of flax's default), zero biases, BRN scales 1 and shifts 0, running
    /// means 0 and variances 1, drawn from `rng`.
    pub fn new<R: Rng + ?Sized>(spec: MlpSpec, brn: BrnConfig, rng: &mut R) -> Self {
        let mut param_slots = Vec::new();
        let mut stat_slots = Vec::new();
        let mut p = 0usize;
        let mut s = 0usize;
        let slot =
            |slots: &mut Vec<TensorSlot>, at: &mut usize, name: String, shape: Vec<usize>| {
                let offset = *at;
                *at += shape.iter().product::<usize>();
                slots.push(TensorSlot {
                    name,
                    shape,
                    offset,
                });
                offset
            };
        let bn_layer = |name: &str,
                        n: usize,
                        ps: &mut Vec<TensorSlot>,
                        ss: &mut Vec<TensorSlot>,
                        p: &mut usize,
                        s: &mut usize| BnIdx {
            scale: slot(ps, p, format!("{name}.scale"), vec![n]),
            bias: slot(ps, p, format!("{name}.bias"), vec![n]),
            mean: slot(ss, s, format!("{name}.mean"), vec![n]),
            var: slot(ss, s, format!("{name}.var"), vec![n]),
        };
        let bn_in = spec.batch_norm.then(|| {
            bn_layer(
                "bn_in",
                spec.input,
                &mut param_slots,
                &mut stat_slots,
                &mut p,
                &mut s,
            )
        });
        let mut layers = Vec::new();
        let mut width = spec.input;
        for (l, &h) in spec.hidden.iter().enumerate() {
            let w = slot(
                &mut param_slots,
                &mut p,
                format!("fc{l}.weight"),
                vec![width, h],
            );
            let b = slot(&mut param_slots, &mut p, format!("fc{l}.bias"), vec![h]);
            let bn = spec.batch_norm.then(|| {
                bn_layer(
                    &format!("bn{l}"),
                    h,
                    &mut param_slots,
                    &mut stat_slots,
                    &mut p,
                    &mut s,
                )
            });
            layers.push(LayerIdx {
                input: width,
                output: h,
                w,
                b,
                bn,
            });
            width = h;
        }
        let w = slot(
            &mut param_slots,
            &mut p,
            "head.weight".into(),
            vec![width, spec.output],
        );
        let b = slot(
            &mut param_slots,
            &mut p,
            "head.bias".into(),
            vec![spec.output],
        );
        layers.push(LayerIdx {
            input: width,
            output: spec.output,
            w,
            b,
            bn: None,
        });

        let mut params = vec![0f32; p];
        let mut stats = vec![0f32; s];
        for l in &layers {
            let bound = (3.0 / l.input as f32).sqrt();
            for v in &mut params[l.w..l.w + l.input * l.output] {
                *v = rng.random_range(-bound..bound);
            }
            if let Some(bn) = l.bn {
                params[bn.scale..bn.scale + l.output].fill(1.0);
                stats[bn.var..bn.var + l.output].fill(1.0);
            }
        }
        if let Some(bn) = bn_in {
            params[bn.scale..bn.scale + spec.input].fill(1.0);
            stats[bn.var..bn.var + spec.input].fill(1.0);
        }
        Self {
            spec,
            brn,
            params,
            stats,
            bn_steps: 0,
            param_slots,
            stat_slots,
            bn_in,
            layers,
        }
    }

    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// The batch-renormalisation settings.
    pub fn brn_config(&self) -> &BrnConfig {
        &self.brn
    }

    /// The flat parameter buffer.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The flat parameter buffer, mutable (the optimiser writes it).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The running statistics (BRN means and variances).
    pub fn stats(&self) -> &[f32] {
        &self.stats
    }

    /// The running statistics, mutable (checkpoint loading).
    pub fn stats_mut(&mut self) -> &mut [f32] {
        &mut self.stats
    }

    /// Training-mode forwards so far (the BRN warm-up clock).
    pub fn bn_steps(&self) -> u64 {
        self.bn_steps
    }

    /// Sets the BRN clock (checkpoint loading).
    pub fn set_bn_steps(&mut self, steps: u64) {
        self.bn_steps = steps;
    }

    /// Named parameter tensors in the flat buffer.
    pub fn param_slots(&self) -> &[TensorSlot] {
        &self.param_slots
    }

    /// Named running-statistics tensors.
    pub fn stat_slots(&self) -> &[TensorSlot] {
        &self.stat_slots
    }

    /// The parameter tensor named `name` (e.g. `fc0.weight`, `head.bias`,
    /// `bn_in.scale`), if the network has one.
    pub fn param(&self, name: &str) -> Option<&[f32]> {
        let r = find_slot(&self.param_slots, name)?;
        Some(&self.params[r])
    }

    /// The parameter tensor named `name`, mutable.
    pub fn param_mut(&mut self, name: &str) -> Option<&mut [f32]> {
        let r = find_slot(&self.param_slots, name)?;
        Some(&mut self.params[r])
    }

    /// The running-statistics tensor named `name` (e.g. `bn0.mean`).
    pub fn stat(&self, name: &str) -> Option<&[f32]> {
        let r = find_slot(&self.stat_slots, name)?;
        Some(&self.stats[r])
    }

    /// The running-statistics tensor named `name`, mutable.
    pub fn stat_mut(&mut self, name: &str) -> Option<&mut [f32]> {
        let r = find_slot(&self.stat_slots, name)?;
        Some(&mut self.stats[r])
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// Multiply-adds of one forward row (for FLOP counts).
    pub fn macs_per_row(&self) -> usize {
        self.layers.iter().map(|l| l.input * l.output).sum()
    }

    /// Copies parameters and statistics from a network of the same shape
    /// (target networks).
    pub fn copy_from(&mut self, other: &Mlp) {
        self.params.copy_from_slice(&other.params);
        self.stats.copy_from_slice(&other.stats);
        self.bn_steps = other.bn_steps;
    }

    /// Polyak averaging towards `other`: `θ ← (1 − τ) θ + τ θ_other`.
    pub fn soft_update_from(&mut self, other: &Mlp, tau: f32) {
        for (t, s) in self.params.iter_mut().zip(&other.params) {
            *t += tau * (s - *t);
        }
        self.stats.copy_from_slice(&other.stats);
    }

    /// Forward pass over `rows` rows of `input` (rows × input width). The
    /// output is in `cache.output()`. `Mode::Train` uses batch statistics
    /// and advances the running statistics and the BRN clock.
    pub fn forward(
        &mut self,
        input: &[f32],
        rows: usize,
        mode: Mode,
        cache: &mut MlpCache,
        threads: usize,
    ) {
        let limits = self.brn.limits(self.bn_steps);
        if mode == Mode::Train && self.spec.batch_norm {
            self.bn_steps += 1;
        }
        let (params, stats) = (&self.params[..], &mut self.stats[..]);
        forward_impl(
            &self.spec,
            &self.brn,
            &self.layers,
            self.bn_in,
            params,
            StatsRef::Mut(stats),
            input,
            rows,
            mode,
            limits,
            cache,
            threads,
        );
    }

    /// Evaluation-mode forward that leaves the network untouched (acting).
    pub fn forward_eval(&self, input: &[f32], rows: usize, cache: &mut MlpCache, threads: usize) {
        forward_impl(
            &self.spec,
            &self.brn,
            &self.layers,
            self.bn_in,
            &self.params,
            StatsRef::Shared(&self.stats),
            input,
            rows,
            Mode::Eval,
            (1.0, 0.0),
            cache,
            threads,
        );
    }

    /// [`Mlp::forward_eval`] with the rows split into one block per thread,
    /// each block a whole pass on one thread of the current rayon pool.
    ///
    /// An evaluation-mode pass has no batch statistics, and `gemm` computes
    /// a row the same way in any batch (see the `nn::linalg` module), so the output
    /// is bit-identical to one pass over all rows. Split this way, the
    /// element-wise passes run on every core, and no product waits for the
    /// other thread's half of it.
    pub fn forward_eval_split(
        &self,
        input: &[f32],
        rows: usize,
        cache: &mut SplitEvalCache,
        threads: usize,
    ) {
        use rayon::prelude::*;
        let n_in = self.spec.input;
        assert!(
            input.len() >= rows * n_in,
            "forward: input has {} values, needs {}",
            input.len(),
            rows * n_in
        );
        let parts = threads.clamp(1, rows.max(1));
        cache.parts.resize_with(parts, MlpCache::default);
        let bound = |i: usize| rows * i / parts;
        cache
            .parts
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, part)| {
                let (first, end) = (bound(i), bound(i + 1));
                self.forward_eval(&input[first * n_in..end * n_in], end - first, part, 1);
            });
        cache.output.clear();
        for part in &cache.parts {
            cache.output.extend_from_slice(part.output());
        }
    }

    /// An evaluation-mode pass over `eval` and a training-mode pass over
    /// `train`, side by side, one per thread of the current rayon pool
    /// (each on one thread): bit-identical to [`Mlp::forward_eval_split`]
    /// of `eval` followed by [`Mlp::forward`] of `train` in `Mode::Train`.
    /// The evaluation pass reads the running statistics as they were before
    /// the training pass, which moves a copy of them (in `scratch`) and
    /// writes it back after both finish, unless `keep_stats` (then the
    /// running statistics stay as they were, as with frozen statistics;
    /// the BRN clock advances either way, as [`Mlp::forward`]'s does).
    ///
    /// The agent runs the actor's two passes of a policy-delay update this
    /// way: each is a whole 256-row pass on one core, where one after the
    /// other each would be split over both.
    pub fn forward_eval_beside_train(
        &mut self,
        eval: (&[f32], usize, &mut SplitEvalCache),
        train: (&[f32], usize, &mut MlpCache),
        keep_stats: bool,
        scratch: &mut Vec<f32>,
    ) {
        let limits = self.brn.limits(self.bn_steps);
        if self.spec.batch_norm {
            self.bn_steps += 1;
        }
        scratch.clear();
        scratch.extend_from_slice(&self.stats);
        let (eval_input, eval_rows, eval_cache) = eval;
        let (train_input, train_rows, train_cache) = train;
        let this = &*self;
        rayon::join(
            || this.forward_eval_split(eval_input, eval_rows, eval_cache, 1),
            || {
                forward_impl(
                    &this.spec,
                    &this.brn,
                    &this.layers,
                    this.bn_in,
                    &this.params,
                    StatsRef::Mut(&mut scratch[..]),
                    train_input,
                    train_rows,
                    Mode::Train,
                    limits,
                    train_cache,
                    1,
                )
            },
        );
        if !keep_stats {
            self.stats.copy_from_slice(scratch);
        }
    }

    /// Backward pass of the last forward in `cache`, from `d_out` (rows ×
    /// output). Writes parameter gradients into `grads` (same layout as
    /// [`Mlp::params`]; train mode only) and the input gradient into
    /// `d_input` (rows × input) when given.
    pub fn backward(
        &self,
        cache: &mut MlpCache,
        d_out: &[f32],
        grads: Option<&mut [f32]>,
        d_input: Option<&mut [f32]>,
        threads: usize,
    ) {
        let mode = cache.mode.expect("backward needs a forward pass first");
        // Train-mode passes exist to train (parameter gradients through the
        // batch statistics); eval-mode passes only carry gradients to the input.
        assert_eq!(
            grads.is_some(),
            mode == Mode::Train,
            "parameter gradients go with a training-mode forward, input gradients alone with an eval-mode one"
        );
        let rows = cache.rows;
        let width = self
            .layers
            .iter()
            .map(|l| l.output.max(l.input))
            .max()
            .unwrap_or(0);
        grow(&mut cache.buf_a, rows * width);
        grow(&mut cache.buf_b, rows * width);
        let MlpCache {
            input,
            in_y,
            in_aux,
            layers: lc,
            buf_a,
            buf_b,
            ..
        } = cache;
        let mut grads = grads;
        let nl = self.layers.len();
        // buf_b holds the gradient at the current layer's pre-activation.
        buf_b[..rows * self.spec.output].copy_from_slice(&d_out[..rows * self.spec.output]);
        for li in (0..nl).rev() {
            let l = self.layers[li];
            let is_head = li + 1 == nl;
            // Whether the bias gradient of this layer is already in `grads`
            // (summed by the fused pass below).
            let mut bias_done = false;
            if !is_head {
                // buf_a holds dL/d(layer output after BRN); take it back to
                // the ReLU input (and sum the bias gradient on the way).
                let n = l.output;
                let h = &lc[li].h[..rows * n];
                match (l.bn, mode) {
                    (Some(bn), Mode::Train) => {
                        let g = grads
                            .as_deref_mut()
                            .expect("train-mode backward writes gradients");
                        // Layout: fc.weight, fc.bias, bn.scale, bn.bias.
                        let (lower, upper) = g.split_at_mut(bn.scale);
                        let (gs, gb) = upper.split_at_mut(bn.bias - bn.scale);
                        brn::backward_train(
                            &buf_a[..rows * n],
                            h,
                            rows,
                            &self.params[bn.scale..bn.scale + n],
                            &lc[li].aux,
                            &mut gs[..n],
                            &mut gb[..n],
                            &mut buf_b[..rows * n],
                            Some(&mut lower[l.b..l.b + n]),
                        );
                        bias_done = true;
                    }
                    (Some(bn), Mode::Eval) => {
                        brn::backward_eval(
                            &buf_a[..rows * n],
                            rows,
                            &self.params[bn.scale..bn.scale + n],
                            &self.stats[bn.var..bn.var + n],
                            self.brn.epsilon,
                            &mut buf_b[..rows * n],
                        );
                        linalg::relu_mask(&mut buf_b[..rows * n], h);
                    }
                    (None, _) => match grads.as_deref_mut() {
                        Some(g) => {
                            linalg::relu_mask_sums(
                                &buf_a[..rows * n],
                                h,
                                rows,
                                &mut buf_b[..rows * n],
                                &mut g[l.b..l.b + n],
                            );
                            bias_done = true;
                        }
                        None => {
                            buf_b[..rows * n].copy_from_slice(&buf_a[..rows * n]);
                            linalg::relu_mask(&mut buf_b[..rows * n], h);
                        }
                    },
                }
            }
            // Input of this linear layer.
            let x: &[f32] = if li == 0 {
                if self.bn_in.is_some() { in_y } else { input }
            } else if self.layers[li - 1].bn.is_some() {
                &lc[li - 1].y
            } else {
                &lc[li - 1].h
            };
            let dpre = &buf_b[..rows * l.output];
            let need_dx = li > 0 || d_input.is_some() || (self.bn_in.is_some() && grads.is_some());
            let w = &self.params[l.w..l.w + l.input * l.output];
            // dL/dx = dpre·Wᵀ (the next layer down's output gradient).
            let dx = |out: &mut [f32], threads: usize| {
                matmul(
                    rows,
                    l.input,
                    l.output,
                    dpre,
                    Op::N,
                    w,
                    Op::T,
                    out,
                    false,
                    threads,
                )
            };
            match grads.as_deref_mut() {
                Some(g) => {
                    let (gw, gb) = two_mut(g, l.w, l.b, l.input * l.output);
                    if !bias_done {
                        linalg::column_sums(dpre, rows, l.output, &mut gb[..l.output]);
                    }
                    // dL/dW = xᵀ·dpre.
                    let mut dw = move |threads: usize| {
                        matmul(
                            l.input,
                            l.output,
                            rows,
                            x,
                            Op::T,
                            dpre,
                            Op::N,
                            gw,
                            false,
                            threads,
                        )
                    };
                    if need_dx && threads > 1 {
                        rayon::join(|| dw(1), || dx(&mut buf_a[..], threads - 1));
                    } else {
                        dw(threads);
                        if need_dx {
                            dx(&mut buf_a[..], threads);
                        }
                    }
                }
                None => {
                    if need_dx {
                        dx(&mut buf_a[..], threads);
                    }
                }
            }
        }
        // buf_a now holds dL/d(first linear input).
        let n = self.spec.input;
        match (self.bn_in, mode) {
            (Some(bn), Mode::Train) => {
                let g = grads.expect("train-mode backward writes gradients");
                let (gs, gb) = two_mut(g, bn.scale, bn.bias, n);
                brn::backward_train(
                    &buf_a[..rows * n],
                    &input[..rows * n],
                    rows,
                    &self.params[bn.scale..bn.scale + n],
                    in_aux,
                    gs,
                    gb,
                    &mut buf_b[..rows * n],
                    None,
                );
                if let Some(d) = d_input {
                    d[..rows * n].copy_from_slice(&buf_b[..rows * n]);
                }
            }
            (Some(bn), Mode::Eval) => {
                if let Some(d) = d_input {
                    brn::backward_eval(
                        &buf_a[..rows * n],
                        rows,
                        &self.params[bn.scale..bn.scale + n],
                        &self.stats[bn.var..bn.var + n],
                        self.brn.epsilon,
                        &mut d[..rows * n],
                    );
                }
            }
            (None, _) => {
                if let Some(d) = d_input {
                    d[..rows * n].copy_from_slice(&buf_a[..rows * n]);
                }
            }
        }
    }
}

/// Two disjoint mutable sub-slices of `g` starting at `a` (length `len_a`)
/// and at `b` (to the end), with `a + len_a <= b`.
fn two_mut(g: &mut [f32], a: usize, b: usize, len_a: usize) -> (&mut [f32], &mut [f32]) {
    debug_assert!(a + len_a <= b);
    let (lo, hi) = g.split_at_mut(b);
    (&mut lo[a..a + len_a], hi)
}

enum StatsRef<'a> {
    Mut(&'a mut [f32]),
    Shared(&'a [f32]),
}

impl StatsRef<'_> {
    fn get(&self) -> &[f32] {
        match self {
            StatsRef::Mut(s) => s,
            StatsRef::Shared(s) => s,
        }
    }
}

#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop"
)]
fn forward_impl(
    spec: &MlpSpec,
    brn_cfg: &BrnConfig,
    layers: &[LayerIdx],
    bn_in: Option<BnIdx>,
    params: &[f32],
    mut stats: StatsRef,
    input: &[f32],
    rows: usize,
    mode: Mode,
    limits: (f32, f32),
    cache: &mut MlpCache,
    threads: usize,
) {
    assert!(
        input.len() >= rows * spec.input,
        "forward: input has {} values, needs {}",
        input.len(),
        rows * spec.input
    );
    assert!(mode == Mode::Eval || matches!(stats, StatsRef::Mut(_)));
    cache.mode = Some(mode);
    cache.rows = rows;
    cache.layers.resize_with(layers.len(), LayerCache::default);
    let n_in = spec.input;
    cache.input.clear();
    cache.input.extend_from_slice(&input[..rows * n_in]);
    if let Some(bn) = bn_in {
        let bufs = BrnBufs {
            y: &mut cache.in_y,
            aux: &mut cache.in_aux,
        };
        let ctx = BrnCtx {
            params,
            mode,
            limits,
            cfg: brn_cfg,
        };
        brn_forward(&cache.input, rows, bn, n_in, &ctx, &mut stats, None, bufs);
    }
    let nl = layers.len();
    for (li, l) in layers.iter().enumerate() {
        let (before, rest) = cache.layers.split_at_mut(li);
        let lcache = &mut rest[0];
        let x: &[f32] = if li == 0 {
            if bn_in.is_some() {
                &cache.in_y
            } else {
                &cache.input
            }
        } else if layers[li - 1].bn.is_some() {
            &before[li - 1].y
        } else {
            &before[li - 1].h
        };
        let n = l.output;
        grow(&mut lcache.h, rows * n);
        linalg::linear_forward(
            x,
            rows,
            &params[l.w..l.w + l.input * n],
            l.input,
            n,
            &mut lcache.h,
            threads,
        );
        if li + 1 == nl {
            linalg::add_bias(&mut lcache.h, rows, &params[l.b..l.b + n]);
            continue;
        }
        // With batch statistics to come, the ReLU pass also sums the columns.
        let train_bn = l.bn.is_some() && mode == Mode::Train;
        if train_bn {
            grow(&mut lcache.sums, n);
            linalg::bias_relu_sums(&mut lcache.h, rows, &params[l.b..l.b + n], &mut lcache.sums);
        } else {
            linalg::bias_relu(&mut lcache.h, rows, &params[l.b..l.b + n]);
        }
        if let Some(bn) = l.bn {
            let bufs = BrnBufs {
                y: &mut lcache.y,
                aux: &mut lcache.aux,
            };
            let ctx = BrnCtx {
                params,
                mode,
                limits,
                cfg: brn_cfg,
            };
            let sums = train_bn.then(|| &lcache.sums[..n]);
            brn_forward(&lcache.h, rows, bn, n, &ctx, &mut stats, sums, bufs);
        }
    }
    // Make the output slice exact.
    let out = spec.output;
    if let Some(last) = cache.layers.last_mut() {
        last.h.truncate(rows * out);
    }
}

/// Where a BRN forward pass writes: the output, and what the backward pass
/// needs.
struct BrnBufs<'a> {
    y: &'a mut Vec<f32>,
    aux: &'a mut BrnAux,
}

/// What every BRN forward pass of one network pass shares.
struct BrnCtx<'a> {
    params: &'a [f32],
    mode: Mode,
    limits: (f32, f32),
    cfg: &'a BrnConfig,
}

/// BRN over `x` (rows × n) for the input or a hidden layer: batch statistics
/// (which also move the running ones) in train mode, the running ones in eval
/// mode. `sums` are `x`'s column sums when the ReLU pass computed them.
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands as slices and sizes, as gemm and BLAS take them: a struct would be built and unpacked on every call of the hot loop"
)]
fn brn_forward(
    x: &[f32],
    rows: usize,
    bn: BnIdx,
    n: usize,
    ctx: &BrnCtx,
    stats: &mut StatsRef,
    sums: Option<&[f32]>,
    out: BrnBufs,
) {
    grow(out.y, rows * n);
    let p = BrnParams {
        scale: &ctx.params[bn.scale..bn.scale + n],
        bias: &ctx.params[bn.bias..bn.bias + n],
    };
    match (ctx.mode, stats) {
        (Mode::Train, StatsRef::Mut(s)) => {
            let (mean, var) = mean_var_mut(s, bn, n);
            brn::forward_train(
                x, rows, &p, mean, var, ctx.limits, ctx.cfg, out.y, out.aux, sums,
            );
        }
        (_, s) => {
            let s = s.get();
            brn::forward_eval(
                x,
                rows,
                &p,
                &s[bn.mean..bn.mean + n],
                &s[bn.var..bn.var + n],
                ctx.cfg.epsilon,
                out.y,
            );
        }
    }
}

fn mean_var_mut(s: &mut [f32], bn: BnIdx, n: usize) -> (&mut [f32], &mut [f32]) {
    // Running mean and variance are laid out as [mean(n), var(n)] per layer.
    debug_assert_eq!(bn.var, bn.mean + n);
    let (m, v) = s[bn.mean..bn.var + n].split_at_mut(n);
    (m, v)
}
