//! The PPO networks and their optimiser on candle: a plain MLP
//! (`Linear → activation` per hidden layer, then a linear head) whose
//! weights are candle [`Var`]s laid out `[in, out]` as the fused networks'
//! (`y = x·W + b`, tensors named `fc<l>.weight`, `fc<l>.bias`,
//! `head.weight`, `head.bias`), orthogonal initialisation as SB3's, and
//! Adam with its moments kept as tensors so that a checkpoint holds them.

use candle_core::{DType, Device, Tensor, Var};
use rand::Rng;
use rand_distr::StandardNormal;

use crate::algorithm::ppo::config::Activation;
use crate::error::Result;

/// One named parameter tensor of a network.
pub struct Param {
    /// Name, e.g. `fc0.weight`.
    pub name: String,
    /// Shape (`[in, out]` for weights).
    pub shape: Vec<usize>,
    /// The trainable tensor.
    pub var: Var,
}

impl Param {
    /// The values, row-major.
    pub fn values(&self) -> Result<Vec<f32>> {
        Ok(self.var.as_tensor().flatten_all()?.to_vec1::<f32>()?)
    }

    /// Replaces the values (`values.len()` must be the shape's size).
    pub fn set_values(&self, values: Vec<f32>) -> Result<()> {
        let t = Tensor::from_vec(values, self.shape.as_slice(), self.var.device())?;
        Ok(self.var.set(&t)?)
    }
}

/// An MLP on candle (see the module docs).
pub struct Net {
    /// Weights and biases of each layer, hidden layers then the head.
    pub params: Vec<Param>,
    activation: Activation,
}

/// `gain`-scaled orthogonal `[rows, cols]` matrix (orthonormal rows or
/// columns, whichever are fewer), as `torch.nn.init.orthogonal_`.
fn orthogonal<R: Rng + ?Sized>(rows: usize, cols: usize, gain: f64, rng: &mut R) -> Vec<f32> {
    let (n, k) = (rows.max(cols), rows.min(cols));
    // k Gaussian columns of length n, orthonormalised (modified Gram-Schmidt).
    let mut q: Vec<Vec<f64>> = (0..k)
        .map(|_| {
            (0..n)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect()
        })
        .collect();
    for j in 0..k {
        for i in 0..j {
            let d: f64 = q[i].iter().zip(&q[j]).map(|(a, b)| a * b).sum();
            let (done, rest) = q.split_at_mut(j);
            for (x, y) in rest[0].iter_mut().zip(&done[i]) {
                *x -= d * y;
            }
        }
        let norm = q[j].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        q[j].iter_mut().for_each(|x| *x /= norm);
    }
    let mut out = vec![0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let v = if rows >= cols { q[c][r] } else { q[r][c] };
            out[r * cols + c] = (gain * v) as f32;
        }
    }
    out
}

impl Net {
    /// A network `input → hidden… → output`, orthogonally initialised
    /// (gain √2 for the hidden layers, `head_gain` for the head, zero
    /// biases but `head_bias`).
    #[allow(
        clippy::too_many_arguments,
        reason = "the layer sizes, initial scales and RNG of one network, each named as in the paper"
    )]
    pub fn new<R: Rng + ?Sized>(
        input: usize,
        hidden: &[usize],
        output: usize,
        activation: Activation,
        head_gain: f64,
        head_bias: &[f32],
        device: &Device,
        rng: &mut R,
    ) -> Result<Self> {
        let mut params = Vec::new();
        let mut width = input;
        let widths = hidden.iter().copied().chain(std::iter::once(output));
        for (l, out) in widths.enumerate() {
            let head = l == hidden.len();
            let name = if head {
                "head".to_string()
            } else {
                format!("fc{l}")
            };
            let gain = if head { head_gain } else { 2f64.sqrt() };
            let w = orthogonal(width, out, gain, rng);
            let b = if head && head_bias.len() == out {
                head_bias.to_vec()
            } else {
                vec![0f32; out]
            };
            for (suffix, shape, values) in [("weight", vec![width, out], w), ("bias", vec![out], b)]
            {
                let t = Tensor::from_vec(values, shape.as_slice(), device)?;
                params.push(Param {
                    name: format!("{name}.{suffix}"),
                    shape,
                    var: Var::from_tensor(&t)?,
                });
            }
            width = out;
        }
        Ok(Self { params, activation })
    }

    /// The output for a batch `x` (rows × input).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let layers = self.params.len() / 2;
        let mut h = x.clone();
        for l in 0..layers {
            let (w, b) = (&self.params[2 * l].var, &self.params[2 * l + 1].var);
            h = h.matmul(w.as_tensor())?.broadcast_add(b.as_tensor())?;
            if l + 1 < layers {
                h = match self.activation {
                    Activation::Tanh => h.tanh()?,
                    Activation::Relu => h.relu()?,
                };
            }
        }
        Ok(h)
    }

    /// The parameter named `name`.
    pub fn param(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }
}

/// Adam (Kingma & Ba) over one network's parameters, moments as tensors.
pub struct Adam {
    /// First moments, one per parameter.
    pub m: Vec<Tensor>,
    /// Second moments.
    pub v: Vec<Tensor>,
    /// Steps taken.
    pub t: u64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Zero moments for `net` (β = (0.9, 0.999), ε = 1e-5 as SB3's PPO).
    pub fn new(net: &Net) -> Result<Self> {
        let zeros = |p: &Param| p.var.as_tensor().zeros_like();
        Ok(Self {
            m: net
                .params
                .iter()
                .map(zeros)
                .collect::<candle_core::Result<_>>()?,
            v: net
                .params
                .iter()
                .map(zeros)
                .collect::<candle_core::Result<_>>()?,
            t: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        })
    }

    /// One step on `net` with the gradients `grads` (one per parameter,
    /// already clipped) and learning rate `lr`.
    pub fn step(&mut self, net: &Net, grads: &[Tensor], lr: f64) -> Result<()> {
        self.t += 1;
        let c1 = 1.0 - self.beta1.powi(self.t as i32);
        let c2 = 1.0 - self.beta2.powi(self.t as i32);
        for (k, (p, g)) in net.params.iter().zip(grads).enumerate() {
            // candle leaves a variable's gradient attached to the graph that
            // computed it (`x.t() · δ` keeps the activations `x`): moments
            // built from it would chain every step's forward pass to the
            // next and keep them all (13 MB a minibatch at [256, 256]).
            let g = &g.detach();
            let m = ((&self.m[k] * self.beta1)? + (g * (1.0 - self.beta1))?)?;
            let v = ((&self.v[k] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?;
            let denom = ((&v * (1.0 / c2))?.sqrt()? + self.eps)?;
            let delta = ((&m * (lr / c1))? / denom)?;
            p.var.set(&(p.var.as_tensor() - delta)?)?;
            self.m[k] = m;
            self.v[k] = v;
        }
        Ok(())
    }
}

/// Host values of tensors (row-major, f32).
pub fn to_host(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn adam_moments_hold_no_graph_of_the_gradients_they_were_built_from() {
        let dev = Device::Cpu;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let net = Net::new(3, &[4], 2, Activation::Tanh, 1.0, &[], &dev, &mut rng).unwrap();
        let mut adam = Adam::new(&net).unwrap();
        let x = Tensor::from_vec(vec![0.5f32; 6], (2, 3), &dev).unwrap();
        for _ in 0..2 {
            let grads = net
                .forward(&x)
                .unwrap()
                .sqr()
                .unwrap()
                .mean_all()
                .unwrap()
                .backward()
                .unwrap();
            let g: Vec<Tensor> = net
                .params
                .iter()
                .map(|p| grads.get(p.var.as_tensor()).unwrap().clone())
                .collect();
            // What makes this test able to fail: candle's gradients of
            // variables keep their graph.
            assert!(g.iter().any(|t| t.track_op()));
            adam.step(&net, &g, 1e-3).unwrap();
        }
        for t in adam.m.iter().chain(&adam.v) {
            assert!(!t.track_op(), "an Adam moment keeps a graph alive");
        }
    }
}
