//! Paired comparisons on the same falls: is B better than A, given each
//! one's return on every fall of one fall set?
//!
//! Two designs (or two policies) scored on the same falls share each fall's
//! difficulty: a fall on the back is hard for both. The per-fall differences
//! therefore vary much less than the returns. A paired test on n falls can
//! see a gain that two separate n-fall means would hide in their noise.
//! Two rules ask it the same question, each in its own place:
//!
//! * the finetuning guard (`accept = "if_better"`): is π' better than π_i
//!   on the buffer's morphologies and ψ0 (`finetune.guard_z`)?
//! * the final selection (`select_episodes`): is a buffer member better
//!   than ψ0 under πN (`select_z`)?
//!
//! Both ask the mean difference to clear `z` standard errors of itself.

use robocraft_agents::run::mean;

/// The paired gain of `after` over `before`: the mean of the per-fall
/// differences and the margin it must clear.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairedGain {
    /// Mean over falls of `after − before`.
    pub mean: f64,
    /// `z` standard errors of that mean (sample standard deviation of the
    /// differences over √n; 0 with one fall).
    pub margin: f64,
}

impl PairedGain {
    /// The gain over the falls both were scored on (the shorter list's).
    pub fn of(before: &[f64], after: &[f64], z: f64) -> Self {
        let d: Vec<f64> = before.iter().zip(after).map(|(b, a)| a - b).collect();
        let n = d.len();
        if n == 0 {
            return Self {
                mean: 0.0,
                margin: 0.0,
            };
        }
        let mean = mean(&d);
        let var = if n > 1 {
            d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Self {
            mean,
            margin: z * (var / n as f64).sqrt(),
        }
    }

    /// The lower end of the gain's band: what it is worth with its noise
    /// discounted.
    pub fn lower_bound(&self) -> f64 {
        self.mean - self.margin
    }
}

/// The guard's rule: `(keep π', margin)` for the paired returns of π_i
/// (`before`) and π' (`after`) on the same morphologies and falls. An
/// empty comparison keeps π_i.
pub(crate) fn guard_decision(before: &[f64], after: &[f64], z: f64) -> (bool, f64) {
    if before.is_empty() || after.is_empty() {
        return (false, 0.0);
    }
    let g = PairedGain::of(before, after, z);
    (g.mean >= g.margin, g.margin)
}

/// The selection's rule: the index of the chosen candidate, given each
/// candidate's returns on the same falls, the reference (ψ0) first. A
/// candidate replaces the reference only when its paired gain's lower bound
/// is above zero, and among those the highest lower bound wins (the earlier
/// on a tie). With `z = 0` this is the best mean, the reference winning ties.
/// Also returns each candidate's gain over the reference.
pub(crate) fn select(returns: &[Vec<f64>], z: f64) -> (usize, Vec<PairedGain>) {
    let Some(reference) = returns.first() else {
        return (0, Vec::new());
    };
    let gains: Vec<PairedGain> = returns[1..]
        .iter()
        .map(|r| PairedGain::of(reference, r, z))
        .collect();
    let mut chosen = (0, 0.0);
    for (k, g) in gains.iter().enumerate() {
        if g.lower_bound() > chosen.1 {
            chosen = (k + 1, g.lower_bound());
        }
    }
    (chosen.0, gains)
}

#[cfg(test)]
mod tests {
    use super::{PairedGain, guard_decision, select};

    #[test]
    fn the_guard_asks_for_z_standard_errors() {
        // Equal policies pass at z = 0 only.
        assert!(guard_decision(&[1.0, 2.0], &[1.0, 2.0], 0.0).0);
        // A gain of 1 ± 0 passes any z; a noisy gain of mean 1 with
        // differences ±4 (se 2.3 over 3 pairs) passes z = 0 but not z = 1.
        assert!(guard_decision(&[0.0; 4], &[1.0; 4], 3.0).0);
        let (before, after) = ([0.0, 0.0, 0.0], [5.0, -3.0, 1.0]);
        assert!(guard_decision(&before, &after, 0.0).0);
        let (keep, margin) = guard_decision(&before, &after, 1.0);
        assert!(!keep && (margin - 4.0 / 3f64.sqrt()).abs() < 1e-12);
        // A loss never passes, nor does an empty comparison.
        assert!(!guard_decision(&[3.0, 4.0], &[1.0, 2.0], 0.0).0);
        assert!(!guard_decision(&[], &[], 0.0).0);
    }

    #[test]
    fn pairing_removes_the_falls_shared_difficulty() {
        // Returns spread 0-100 over the falls, B a steady 2 above A: the
        // paired gain is 2 with no noise, where the means' difference alone
        // would sit inside a standard error of about 15 each.
        let a: Vec<f64> = (0..10).map(|i| 10.0 * i as f64).collect();
        let b: Vec<f64> = a.iter().map(|x| x + 2.0).collect();
        let g = PairedGain::of(&a, &b, 1.5);
        assert!((g.mean - 2.0).abs() < 1e-12 && g.margin.abs() < 1e-12);
    }

    #[test]
    fn the_selection_keeps_the_reference_unless_a_gain_clears_its_margin() {
        let psi0 = vec![10.0, 50.0, 90.0, 30.0];
        // A lucky candidate: a higher mean (+2.5) from one fall (+16), losing on the others.
        let lucky = vec![8.0, 48.0, 88.0, 46.0];
        // A steady candidate: +1 on every fall.
        let steady: Vec<f64> = psi0.iter().map(|x| x + 1.0).collect();
        // At z = 0 the best mean wins, as the selection did before margins.
        assert_eq!(
            select(&[psi0.clone(), lucky.clone(), steady.clone()], 0.0).0,
            1
        );
        // At z = 1.5 the lucky lead is noise (se 4.5), the steady one is not.
        let (k, gains) = select(&[psi0.clone(), lucky.clone(), steady.clone()], 1.5);
        assert_eq!(k, 2);
        assert!((gains[0].mean - 2.5).abs() < 1e-12 && gains[0].lower_bound() < 0.0);
        // Without the steady one, ψ0 stays.
        assert_eq!(select(&[psi0.clone(), lucky], 1.5).0, 0);
        // ψ0 against itself (the buffer may hold it) is a tie, which ψ0 wins.
        assert_eq!(select(&[psi0.clone(), psi0], 0.0).0, 0);
        assert_eq!(select(&[], 1.0).0, 0);
    }
}
