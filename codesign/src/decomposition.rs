//! RQ2: splitting the co-design gain ΔJ into the contributions of control
//! policy optimisation and morphology optimisation (the paper's Eqs. 2-1 and
//! 2-2 with d = N_i).
//!
//! With the four evaluations J(π0, ψ0), J(π0, ψN), J(πN, ψ0), J(πN, ψN):
//!
//! ```text
//! ΔJ       = J(πN, ψN) − J(π0, ψ0)
//! control  = ½ [ (J(πN, ψN) − J(π0, ψN)) + (J(πN, ψ0) − J(π0, ψ0)) ]   (Eq. 2-1)
//! morph    = ½ [ (J(πN, ψN) − J(πN, ψ0)) + (J(π0, ψN) − J(π0, ψ0)) ]   (Eq. 2-2)
//! ```
//!
//! and control + morph = ΔJ exactly (the cross terms cancel).

use serde::{Deserialize, Serialize};

/// The four evaluations over the same seeded falls.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FourEvaluations {
    /// J(π0, ψ0): pretrained policy, initial design.
    pub pi0_psi0: f64,
    /// J(π0, ψN): pretrained policy, optimised morphology.
    pub pi0_psin: f64,
    /// J(πN, ψ0): finetuned policy, initial design.
    pub pin_psi0: f64,
    /// J(πN, ψN): finetuned policy, optimised morphology.
    pub pin_psin: f64,
}

/// The decomposition of ΔJ.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Decomposition {
    /// ΔJ = J(πN, ψN) − J(π0, ψ0).
    pub delta: f64,
    /// Contribution of control policy optimisation (Eq. 2-1).
    pub control: f64,
    /// Contribution of morphology optimisation (Eq. 2-2).
    pub morphology: f64,
}

impl FourEvaluations {
    /// Eqs. 2-1 and 2-2 with d = N_i.
    pub fn decompose(&self) -> Decomposition {
        let e = self;
        Decomposition {
            delta: e.pin_psin - e.pi0_psi0,
            control: 0.5 * ((e.pin_psin - e.pi0_psin) + (e.pin_psi0 - e.pi0_psi0)),
            morphology: 0.5 * ((e.pin_psin - e.pin_psi0) + (e.pi0_psin - e.pi0_psi0)),
        }
    }
}

/// RQ3: (pretrained − base) / (finetuned − base); `None` when finetuning gave no gain.
pub fn rq3_ratio(base: f64, pretrained_only: f64, finetuned: f64) -> Option<f64> {
    let gain = finetuned - base;
    (gain.abs() > 1e-12).then(|| (pretrained_only - base) / gain)
}
