//! Which held-out falls the report's get-up media show: the one where the
//! co-design gained most (πN on ψN against π0 on ψ0, same fall) and a
//! typical one (the median gain), so that the pictures show the difference
//! the tables report instead of a fall chosen by its index (the first fall
//! is often one neither design gets up from).

/// A held-out fall chosen for the media, with both returns on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShowcaseFall {
    /// Its index among the held-out falls (episode `k` of `robocraft eval
    /// --seed <held-out seed>`).
    pub index: usize,
    /// J(π0, ψ0) on it.
    pub initial: f64,
    /// J(πN, ψN) on it.
    pub fin: f64,
}

impl ShowcaseFall {
    /// The paired gain on this fall: final minus initial return.
    pub fn gain(&self) -> f64 {
        self.fin - self.initial
    }

    /// "fall k: return 0.52 (π0 on ψ0) → 3.10 (πN on ψN), gain +2.58".
    pub fn caption(&self) -> String {
        format!(
            "fall {}: return {} (π0 on ψ0) -> {} (πN on ψN), gain {}",
            self.index,
            super::fixed(self.initial, 2),
            super::fixed(self.fin, 2),
            super::signed(self.gain(), 2)
        )
    }
}

/// The falls to show, from the per-fall returns of π0 on ψ0 (`initial`) and
/// πN on ψN (`fin`) over the same held-out falls: the largest paired gain
/// first (the lowest index among ties), then the median gain's fall (the
/// lower median for an even count) when it is another fall. Falls whose
/// returns are not finite are left out; no falls, no choice.
pub fn showcase_falls(initial: &[f64], fin: &[f64]) -> Vec<ShowcaseFall> {
    let mut falls: Vec<ShowcaseFall> = initial
        .iter()
        .zip(fin)
        .enumerate()
        .filter(|(_, (a, b))| a.is_finite() && b.is_finite())
        .map(|(index, (&initial, &fin))| ShowcaseFall {
            index,
            initial,
            fin,
        })
        .collect();
    if falls.is_empty() {
        return Vec::new();
    }
    // By gain, ties by index: a stable order, so the choice is reproducible.
    falls.sort_by(|a, b| a.gain().total_cmp(&b.gain()).then(a.index.cmp(&b.index)));
    let best_gain = falls.last().map(ShowcaseFall::gain).unwrap_or(f64::NAN);
    let largest = *falls
        .iter()
        .find(|f| f.gain() == best_gain)
        .expect("the maximum is in the list");
    let median = falls[(falls.len() - 1) / 2];
    let mut out = vec![largest];
    if median.index != largest.index {
        out.push(median);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_paired_gain_and_the_median_are_chosen() {
        // Gains: 0.0, +2.5, -0.3, +1.0, +0.4 → largest fall 1, median (0.4) fall 4.
        let initial = [0.52, 0.10, 1.30, 0.80, 0.20];
        let fin = [0.52, 2.60, 1.00, 1.80, 0.60];
        let chosen = showcase_falls(&initial, &fin);
        assert_eq!(
            chosen.iter().map(|f| f.index).collect::<Vec<_>>(),
            vec![1, 4]
        );
        assert!((chosen[0].gain() - 2.5).abs() < 1e-12);
        assert_eq!(
            chosen[0].caption(),
            "fall 1: return 0.10 (π0 on ψ0) -> 2.60 (πN on ψN), gain +2.50"
        );
        assert!(chosen[1].caption().contains("0.20") && chosen[1].caption().contains("0.60"));
    }

    #[test]
    fn ties_take_the_first_fall_an_even_count_the_lower_median_and_nan_is_skipped() {
        // Gains: +1, +1, 0, NaN, -1 → largest: fall 0 (first of the tie);
        // the finite gains sorted: -1 (4), 0 (2), +1 (0), +1 (1): lower median fall 2.
        let chosen = showcase_falls(&[0.0, 1.0, 2.0, f64::NAN, 3.0], &[1.0, 2.0, 2.0, 0.0, 2.0]);
        assert_eq!(
            chosen.iter().map(|f| f.index).collect::<Vec<_>>(),
            vec![0, 2]
        );
        // One fall: it is both the largest and the median.
        assert_eq!(showcase_falls(&[1.0], &[2.0]).len(), 1);
        assert!(showcase_falls(&[], &[]).is_empty());
    }
}
