//! Standard optimisation test functions mapped onto the unit box.
//!
//! Each function is defined on its usual domain and composed with the affine
//! map from `[0, 1]^d` onto that domain, so searchers see it on the unit
//! box. Values are to be **minimised** (as in the literature); searchers
//! maximise, so feed them [`TestFunction::score`], the negated value.
//!
//! | function             | domain                  | minimum        | minimisers (domain) |
//! |----------------------|-------------------------|----------------|---------------------|
//! | shifted sphere       | `[−5, 5]^d`             | 0              | `o` (below)         |
//! | Rosenbrock           | `[−2.048, 2.048]^d`     | 0              | `(1, …, 1)`         |
//! | Branin               | `[−5, 10] × [0, 15]`    | 0.397887…      | `(−π, 12.275)`, `(π, 2.275)`, `(9.42478, 2.475)` |
//! | Hartmann-6           | `[0, 1]^6`              | −3.32237       | `(0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573)` |
//!
//! The sphere is shifted so that its minimiser is not the centre of the box
//! (where CMA-ES starts): coordinate `i` of the minimiser, in box units, is
//! `0.2 + 0.6 · frac(0.5 + 0.618034 i)`.

use std::f64::consts::PI;

/// A test function on the unit box with a known minimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestFunction {
    /// Shifted sphere `Σ (z_i − o_i)²` on `[−5, 5]^d`.
    Sphere {
        /// Dimension.
        dim: usize,
    },
    /// Rosenbrock `Σ 100 (z_{i+1} − z_i²)² + (1 − z_i)²` on `[−2.048, 2.048]^d`.
    Rosenbrock {
        /// Dimension (at least 2).
        dim: usize,
    },
    /// Branin-Hoo on `[−5, 10] × [0, 15]`.
    Branin,
    /// Hartmann 6-D on `[0, 1]^6`.
    Hartmann6,
}

/// Branin's minimum value, `5/(4π)`.
pub const BRANIN_MIN: f64 = 0.397_887_357_729_738;

/// Hartmann-6's minimum value.
pub const HARTMANN6_MIN: f64 = -3.322_368_011_415_515;

const HARTMANN6_ARGMIN: [f64; 6] = [
    0.201_689_5,
    0.150_010_7,
    0.476_873_9,
    0.275_332_4,
    0.311_651_6,
    0.657_300_1,
];

impl TestFunction {
    /// Dimension of the box the function is defined on.
    pub fn dim(&self) -> usize {
        match *self {
            TestFunction::Sphere { dim } | TestFunction::Rosenbrock { dim } => dim,
            TestFunction::Branin => 2,
            TestFunction::Hartmann6 => 6,
        }
    }

    /// Short name.
    pub fn name(&self) -> &'static str {
        match self {
            TestFunction::Sphere { .. } => "sphere",
            TestFunction::Rosenbrock { .. } => "rosenbrock",
            TestFunction::Branin => "branin",
            TestFunction::Hartmann6 => "hartmann6",
        }
    }

    /// The minimum value.
    pub fn min_value(&self) -> f64 {
        match self {
            TestFunction::Sphere { .. } | TestFunction::Rosenbrock { .. } => 0.0,
            TestFunction::Branin => BRANIN_MIN,
            TestFunction::Hartmann6 => HARTMANN6_MIN,
        }
    }

    /// The known minimisers, in unit-box coordinates.
    pub fn minimisers(&self) -> Vec<Vec<f64>> {
        match *self {
            TestFunction::Sphere { dim } => vec![(0..dim).map(sphere_centre).collect()],
            TestFunction::Rosenbrock { dim } => vec![vec![(1.0 + 2.048) / 4.096; dim]],
            TestFunction::Branin => [(-PI, 12.275), (PI, 2.275), (9.424_78, 2.475)]
                .iter()
                .map(|&(a, b)| vec![(a + 5.0) / 15.0, b / 15.0])
                .collect(),
            TestFunction::Hartmann6 => vec![HARTMANN6_ARGMIN.to_vec()],
        }
    }

    /// The value at `x ∈ [0, 1]^d` (to be minimised).
    ///
    /// # Panics
    /// If `x` does not have [`dim`](Self::dim) coordinates.
    pub fn value(&self, x: &[f64]) -> f64 {
        assert_eq!(
            x.len(),
            self.dim(),
            "{} takes {} coordinates",
            self.name(),
            self.dim()
        );
        match self {
            TestFunction::Sphere { .. } => x
                .iter()
                .enumerate()
                .map(|(i, &u)| (10.0 * (u - sphere_centre(i))).powi(2))
                .sum(),
            TestFunction::Rosenbrock { .. } => {
                let z: Vec<f64> = x.iter().map(|&u| -2.048 + 4.096 * u).collect();
                z.windows(2)
                    .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
                    .sum()
            }
            TestFunction::Branin => {
                let (x1, x2) = (-5.0 + 15.0 * x[0], 15.0 * x[1]);
                let b = 5.1 / (4.0 * PI * PI);
                let c = 5.0 / PI;
                let t = 1.0 / (8.0 * PI);
                (x2 - b * x1 * x1 + c * x1 - 6.0).powi(2) + 10.0 * (1.0 - t) * x1.cos() + 10.0
            }
            TestFunction::Hartmann6 => hartmann6(x),
        }
    }

    /// The score a maximising searcher sees: `−value(x)`.
    pub fn score(&self, x: &[f64]) -> f64 {
        -self.value(x)
    }
}

/// Coordinate `i` of the shifted sphere's minimiser, in box units.
fn sphere_centre(i: usize) -> f64 {
    let golden = 0.618_034;
    0.2 + 0.6 * (0.5 + golden * i as f64).fract()
}

fn hartmann6(x: &[f64]) -> f64 {
    const ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const P: [[f64; 6]; 4] = [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ];
    -(0..4)
        .map(|i| {
            let inner: f64 = (0..6).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            ALPHA[i] * (-inner).exp()
        })
        .sum::<f64>()
}
