//! What changed between the initial design ψ0 and a run's ψN, counted once
//! for every place that says it: the CLI's "what changed" line, the report's
//! robot picture (which link groups are painted) and its caption.
//!
//! A parameter *moved* when its change exceeds [`CHANGE_THRESHOLD`] of its
//! design-space range (`high − low` of its bounds): 5 % of the range, which
//! with the default ±20 % size bounds is a 2 % change of a link's size, about
//! 4 pixels on a 0.3 m leg in the report's 360-pixel pictures: the smallest
//! change the eye can find in them. Smaller moves are searcher noise (an
//! evolutionary search perturbs every coordinate a little), and counting them
//! made every group "changed" and the initial and optimised robots look the
//! same. A link group changed when one of its size or mass parameters moved;
//! a joint group when its stiffness or damping did.

use robocraft_env::morphology::DesignSpace;

use crate::result::ParameterValue;

/// The share of a parameter's design-space range its change must exceed
/// for the parameter to count as moved (see the module docs).
pub const CHANGE_THRESHOLD: f64 = 0.05;

/// One parameter that moved beyond the threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterChange {
    /// Parameter name (`knee.scale_z`).
    pub name: String,
    /// Its group (`knee`).
    pub group: String,
    /// Whether it is a link parameter (size or mass) rather than a joint one.
    pub link: bool,
    /// Value of ψ0.
    pub initial: f64,
    /// Value of ψN.
    pub optimised: f64,
    /// `|optimised − initial|` over the parameter's range.
    pub share_of_range: f64,
}

/// The parameters of ψN that moved beyond [`CHANGE_THRESHOLD`], largest share first.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignChanges {
    /// The moved parameters, largest share of range first.
    pub moved: Vec<ParameterChange>,
    /// How many parameters the design space has.
    pub total: usize,
}

/// The suffixes of joint-group parameters (the rest are link parameters).
const JOINT_SUFFIXES: [&str; 2] = ["stiffness", "damping"];

impl DesignChanges {
    /// The changes in `parameters` (a run's `result.json` list). A
    /// parameter's range is the one it records; a run of an earlier version
    /// records none, and then `space`'s bounds for the name are used, or,
    /// without either, the initial value's magnitude (a relative change).
    pub fn of(parameters: &[ParameterValue], space: Option<&DesignSpace>) -> Self {
        let mut moved: Vec<ParameterChange> = parameters
            .iter()
            .filter_map(|p| {
                let (group, suffix) = p.name.rsplit_once('.').unwrap_or((&p.name, ""));
                let range = match (p.low, p.high) {
                    (Some(lo), Some(hi)) if hi > lo => hi - lo,
                    _ => space
                        .and_then(|s| s.index_of(&p.name).map(|i| &s.parameters()[i]))
                        .map(|q| q.high - q.low)
                        .filter(|r| *r > 0.0)
                        .unwrap_or(p.initial.abs().max(1e-9)),
                };
                let share = (p.optimised - p.initial).abs() / range;
                (share.is_finite() && share > CHANGE_THRESHOLD).then(|| ParameterChange {
                    name: p.name.clone(),
                    group: group.to_string(),
                    link: !JOINT_SUFFIXES.contains(&suffix),
                    initial: p.initial,
                    optimised: p.optimised,
                    share_of_range: share,
                })
            })
            .collect();
        moved.sort_by(|a, b| b.share_of_range.total_cmp(&a.share_of_range));
        Self {
            moved,
            total: parameters.len(),
        }
    }

    /// The link groups with a moved size or mass parameter, in the design
    /// space's order when `space` is given (else largest move first).
    pub fn link_groups(&self, space: Option<&DesignSpace>) -> Vec<String> {
        self.groups(true, space.map(|s| s.link_groups().iter().map(|g| &g.name)))
    }

    /// The joint groups with a moved stiffness or damping.
    pub fn joint_groups(&self, space: Option<&DesignSpace>) -> Vec<String> {
        self.groups(
            false,
            space.map(|s| s.joint_groups().iter().map(|g| &g.name)),
        )
    }

    fn groups<'a>(
        &self,
        link: bool,
        order: Option<impl Iterator<Item = &'a String>>,
    ) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for c in self.moved.iter().filter(|c| c.link == link) {
            if !out.contains(&c.group) {
                out.push(c.group.clone());
            }
        }
        if let Some(order) = order {
            let order: Vec<&String> = order.collect();
            out.sort_by_key(|g| order.iter().position(|o| *o == g).unwrap_or(usize::MAX));
        }
        out
    }

    /// "`n` of `total` parameters moved more than 5 % of their range": the
    /// count the CLI and the report's caption both print.
    pub fn count_phrase(&self) -> String {
        format!(
            "{} of {} parameters moved more than {:.0} % of their range",
            self.moved.len(),
            self.total,
            100.0 * CHANGE_THRESHOLD
        )
    }

    /// The `n` largest moves as `name +12%` (relative to the initial value).
    pub fn largest(&self, n: usize) -> Vec<String> {
        self.moved
            .iter()
            .take(n)
            .map(|c| {
                let rel = (c.optimised - c.initial) / c.initial.abs().max(1e-9);
                format!("{} {}%", c.name, super::signed(100.0 * rel, 0))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(name: &str, initial: f64, optimised: f64) -> ParameterValue {
        ParameterValue {
            name: name.into(),
            initial,
            optimised,
            low: Some(0.8),
            high: Some(1.2),
        }
    }

    #[test]
    fn only_moves_beyond_the_threshold_count_and_one_group_is_that_group() {
        // Every parameter nudged by searcher noise (0.4 % of the range),
        // one group's height by 10 % (25 % of the range).
        let mut params: Vec<ParameterValue> = ["torso", "hip", "knee", "ankle"]
            .iter()
            .flat_map(|g| {
                ["scale_x", "scale_y", "scale_z", "mass"]
                    .map(|s| p(&format!("{g}.{s}"), 1.0, 1.0016))
            })
            .collect();
        params.push(p("knee.stiffness", 1.0, 0.999));
        params
            .iter_mut()
            .find(|q| q.name == "knee.scale_z")
            .unwrap()
            .optimised = 1.1;
        let c = DesignChanges::of(&params, None);
        assert_eq!(c.link_groups(None), vec!["knee".to_string()]);
        assert!(c.joint_groups(None).is_empty());
        assert_eq!(c.moved.len(), 1);
        assert_eq!(
            c.count_phrase(),
            "1 of 17 parameters moved more than 5 % of their range"
        );
        assert_eq!(c.largest(3), vec!["knee.scale_z +10%".to_string()]);
    }

    #[test]
    fn the_range_decides_a_joint_change_and_missing_bounds_fall_back_to_relative() {
        // stiffness bounds [0.5, 1.5]: a 0.04 move is 4 % of the range, not moved;
        // 0.06 is 6 %, moved.
        let mut a = p("knee.stiffness", 1.0, 1.04);
        a.low = Some(0.5);
        a.high = Some(1.5);
        let mut b = a.clone();
        b.name = "hip.damping".into();
        b.optimised = 1.06;
        let c = DesignChanges::of(&[a, b], None);
        assert_eq!(c.joint_groups(None), vec!["hip".to_string()]);
        assert!(c.link_groups(None).is_empty());
        // No recorded bounds, no space: relative to the initial value.
        let old = ParameterValue {
            name: "torso.mass".into(),
            initial: 2.0,
            optimised: 2.2,
            low: None,
            high: None,
        };
        let c = DesignChanges::of(&[old], None);
        assert_eq!(c.moved.len(), 1);
        assert!((c.moved[0].share_of_range - 0.1).abs() < 1e-12);
    }
}
