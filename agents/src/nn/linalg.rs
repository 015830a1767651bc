//! Dense linear algebra on row-major `f32` slices: the matrix products of the
//! fused learner, on the `gemm` crate (the kernels candle's CPU backend uses).
//!
//! Calling `gemm` directly, rather than through candle tensors, lets a
//! transposed operand be a stride instead of a copy, lets a product write
//! into a buffer that lives across updates, and lets a gradient accumulate
//! into its destination: the three costs that dominate candle's CPU update
//! at these sizes. `gemm` splits the k dimension into blocks that do not
//! depend on the thread count or on the number of rows, so a row's result is
//! the same whether it is computed alone or in a batch, on one thread or
//! several (tested in `tests/engine.rs`).

use gemm::Parallelism;

pub(crate) use crate::nn::layout::Op;
use crate::nn::profile;
use crate::nn::simd::simd_kernel;

/// `c[m×n] = a[m×k] · b[k×n]` (or `c += ...` with `accumulate`), all row-major.
///
/// With [`Op::T`], `a` is stored as `k×m` (resp. `b` as `n×k`) and used
/// transposed, without a copy. `threads > 1` lets `gemm` split the product
/// over the current rayon pool.
///
/// # Panics
/// If a slice is shorter than its shape requires (a programming error: the
/// callers size every buffer from the network's layout).
#[allow(
    clippy::too_many_arguments,
    reason = "gemm's own argument list (m, n, k, the operands with their layouts, the destination, accumulate, threads)"
)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    a_op: Op,
    b: &[f32],
    b_op: Op,
    c: &mut [f32],
    accumulate: bool,
    threads: usize,
) {
    assert!(
        a.len() >= m * k,
        "matmul: lhs has {} values, needs {}",
        a.len(),
        m * k
    );
    assert!(
        b.len() >= k * n,
        "matmul: rhs has {} values, needs {}",
        b.len(),
        k * n
    );
    assert!(
        c.len() >= m * n,
        "matmul: dst has {} values, needs {}",
        c.len(),
        m * n
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    // (row stride, column stride) of each operand as gemm sees it.
    let (a_rs, a_cs) = match a_op {
        Op::N => (k as isize, 1),
        Op::T => (1, m as isize),
    };
    let (b_rs, b_cs) = match b_op {
        Op::N => (n as isize, 1),
        Op::T => (1, k as isize),
    };
    let parallelism = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    let started = profile::start();
    // SAFETY: the asserts above bound every index gemm reads or writes:
    // a (m×k), b (k×n) and c (m×n) with the strides computed for their layouts.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
    profile::finish(
        started,
        profile::Shape {
            m,
            n,
            k,
            a_op,
            b_op,
            accumulate,
            threads,
        },
    );
}

/// `y[rows×n] = x[rows×k] · w[k×n]` with `w` stored row-major `[in, out]`.
pub fn linear_forward(
    x: &[f32],
    rows: usize,
    w: &[f32],
    k: usize,
    n: usize,
    y: &mut [f32],
    threads: usize,
) {
    matmul(rows, n, k, x, Op::N, w, Op::N, y, false, threads);
}

simd_kernel! {
    /// Sum over rows of a `rows×n` matrix, written into `out[n]`.
    pub fn column_sums(x: &[f32], rows: usize, n: usize, out: &mut [f32]) {
        let out = &mut out[..n];
        out.fill(0.0);
        for row in x[..rows * n].chunks_exact(n) {
            for (o, v) in out.iter_mut().zip(row) {
                *o += v;
            }
        }
    }
}

simd_kernel! {
    /// Adds `b[n]` to every row of `x[rows×n]` and applies ReLU in place.
    pub fn bias_relu(x: &mut [f32], rows: usize, b: &[f32]) {
        let n = b.len();
        for row in x[..rows * n].chunks_exact_mut(n) {
            for (v, bias) in row.iter_mut().zip(b) {
                *v = (*v + bias).max(0.0);
            }
        }
    }
}

simd_kernel! {
    /// [`bias_relu`] that also writes the column sums of the result into
    /// `sums[n]` (the batch mean's numerator, saving a pass).
    pub fn bias_relu_sums(x: &mut [f32], rows: usize, b: &[f32], sums: &mut [f32]) {
        let n = b.len();
        let sums = &mut sums[..n];
        sums.fill(0.0);
        for row in x[..rows * n].chunks_exact_mut(n) {
            for ((v, bias), s) in row.iter_mut().zip(b).zip(sums.iter_mut()) {
                let y = (*v + bias).max(0.0);
                *v = y;
                *s += y;
            }
        }
    }
}

simd_kernel! {
    /// `out = g` where the ReLU output `h > 0`, else 0, with the column sums
    /// of `out` in `sums[n]` (the bias gradient).
    pub fn relu_mask_sums(g: &[f32], h: &[f32], rows: usize, out: &mut [f32], sums: &mut [f32]) {
        let n = sums.len();
        sums.fill(0.0);
        for ((gr, hr), or) in g[..rows * n].chunks_exact(n).zip(h[..rows * n].chunks_exact(n)).zip(out[..rows * n].chunks_exact_mut(n)) {
            for (((gv, hv), ov), s) in gr.iter().zip(hr).zip(or.iter_mut()).zip(sums.iter_mut()) {
                let v = if *hv > 0.0 { *gv } else { 0.0 };
                *ov = v;
                *s += v;
            }
        }
    }
}

simd_kernel! {
    /// Adds `b[n]` to every row of `x[rows×n]`.
    pub fn add_bias(x: &mut [f32], rows: usize, b: &[f32]) {
        let n = b.len();
        for row in x[..rows * n].chunks_exact_mut(n) {
            for (v, bias) in row.iter_mut().zip(b) {
                *v += bias;
            }
        }
    }
}

simd_kernel! {
    /// Zeroes the gradient `g` where the ReLU output `h` was zero.
    pub fn relu_mask(g: &mut [f32], h: &[f32]) {
        for (g, h) in g.iter_mut().zip(h) {
            // A select, not a branch, so that the loop vectorises.
            *g = if *h > 0.0 { *g } else { 0.0 };
        }
    }
}

impl profile::Shape {
    /// One product of this shape with the kernel the learner uses, `a`
    /// (`m·k` values), `b` (`k·n`) into `c` (`m·n`), each laid out as the
    /// shape's ops say: to time the shape alone (`robocraft bench learner`).
    ///
    /// # Panics
    /// When a slice is shorter than its matrix.
    pub fn multiply(&self, a: &[f32], b: &[f32], c: &mut [f32]) {
        matmul(
            self.m,
            self.n,
            self.k,
            a,
            self.a_op,
            b,
            self.b_op,
            c,
            self.accumulate,
            self.threads,
        )
    }
}

/// The number of rayon threads to use: `requested`, or rayon's default
/// (`RAYON_NUM_THREADS`, else the available cores) when it is 0; the
/// vector env counts its worker threads the same way.
pub use robocraft_env::vector::resolve_threads;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::profile::{Phase, Shape, phase, recording};

    #[test]
    fn recording_counts_each_shape_and_step_and_nothing_outside_it() {
        let _alone = crate::nn::profile::PRODUCTS_IN_TESTS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let (a, b) = (vec![1f32; 6 * 4], vec![1f32; 4 * 3]);
        let mut c = vec![0f32; 6 * 3];
        matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
        let ((), rec) = recording(|| {
            phase(Phase::Test, || {
                for _ in 0..3 {
                    matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
                }
            });
            matmul(3, 6, 4, &b, Op::T, &a, Op::T, &mut c, true, 1);
            phase(Phase::Test, || ());
        });
        // Outside a recording a step is not counted.
        phase(Phase::Test, || ());
        let tallies = &rec.products;
        matmul(6, 3, 4, &a, Op::N, &b, Op::N, &mut c, false, 1);
        let plain = Shape {
            m: 6,
            n: 3,
            k: 4,
            a_op: Op::N,
            b_op: Op::N,
            accumulate: false,
            threads: 1,
        };
        assert_eq!(tallies[&plain].calls, 3);
        let transposed = Shape {
            m: 3,
            n: 6,
            a_op: Op::T,
            b_op: Op::T,
            accumulate: true,
            ..plain
        };
        assert_eq!(tallies[&transposed].calls, 1);
        assert_eq!(plain.flop(), 144.0);
        // The products inside a step are credited to it, the one between
        // steps to none; the step outside the recording is not counted.
        let step = rec.phases[&Phase::Test];
        assert_eq!((step.calls, step.flop), (2, 3.0 * 144.0));
        assert!(step.seconds > 0.0);
        // Recordings add up.
        let mut sum = rec.clone();
        sum.add(&rec);
        assert_eq!(sum.products[&plain].calls, 6);
        assert_eq!(sum.phases[&Phase::Test].flop, 6.0 * 144.0);
        assert_eq!(sum.phases[&Phase::Test].seconds, 2.0 * step.seconds);
    }
}
