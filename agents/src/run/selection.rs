//! Choosing a checkpoint on held-out falls (`robocraft select`).
//!
//! CrossQ's checkpoints swing from one to the next (a robot's get-ups can
//! halve in 20k steps), so the shipped policy is picked by evaluation, not
//! by taking the newest. The falls used to pick must not be the falls used
//! to report: the model card's table uses seed 0, the selection sets other
//! seeds (the default is seed 99 with 20 falls per robot and seed 98 with
//! 40).
//!
//! A candidate's evaluations on several [`FallSet`]s are pooled per robot
//! ([`RobotScore::pool`]: episode-weighted mean return, summed get-ups) and
//! set against a random policy's on the same falls. [`rank`] orders the
//! candidates by the issue's targets, in this order:
//! 1. the number of robots whose return is at least `target` (3) times the
//!    random policy's;
//! 2. the total number of get-ups;
//! 3. the worst return / random ratio over the robots.

use std::cmp::Ordering;
use std::str::FromStr;

use robocraft_env::fall_recovery::EvalSummary;

/// One seeded set of falls: `episodes` falls per robot from `seed`
/// (written `SEED:EPISODES`, e.g. `99:20`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FallSet {
    /// Seed of the falls (as `robocraft eval --seed`).
    pub seed: u64,
    /// Falls per robot.
    pub episodes: usize,
}

impl FromStr for FallSet {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: &str| format!("fall set '{s}': {why} (write SEED:EPISODES, e.g. 99:20)");
        let (seed, episodes) = s.split_once(':').ok_or_else(|| bad("no ':'"))?;
        let seed = seed
            .trim()
            .parse()
            .map_err(|_| bad("the seed is not a non-negative integer"))?;
        let episodes: usize = episodes
            .trim()
            .parse()
            .map_err(|_| bad("the episode count is not a positive integer"))?;
        if episodes == 0 {
            return Err(bad("the episode count must be at least 1"));
        }
        Ok(Self { seed, episodes })
    }
}

/// A candidate's pooled result on one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotScore {
    /// The robot's name.
    pub robot: String,
    /// Falls over all sets.
    pub episodes: usize,
    /// Episode-weighted mean return over the sets.
    pub mean_return: f64,
    /// The random policy's, on the same falls.
    pub random_return: f64,
    /// Episodes that ended in a get-up.
    pub get_ups: usize,
}

impl RobotScore {
    /// Pools the `(policy, random)` evaluations of one robot on several fall sets.
    pub fn pool(robot: &str, sets: &[(EvalSummary, EvalSummary)]) -> Self {
        let episodes: usize = sets.iter().map(|(p, _)| p.episodes).sum();
        let weighted = |f: &dyn Fn(&(EvalSummary, EvalSummary)) -> f64| {
            sets.iter().map(|s| s.0.episodes as f64 * f(s)).sum::<f64>() / episodes.max(1) as f64
        };
        Self {
            robot: robot.to_string(),
            episodes,
            mean_return: weighted(&|(p, _)| p.mean_return),
            random_return: weighted(&|(_, r)| r.mean_return),
            get_ups: sets
                .iter()
                .map(|(p, _)| (p.success_rate * p.episodes as f64).round() as usize)
                .sum(),
        }
    }

    /// Return over the random policy's (infinite if the random one's is not positive).
    pub fn ratio(&self) -> f64 {
        if self.random_return > 0.0 {
            self.mean_return / self.random_return
        } else {
            f64::INFINITY
        }
    }
}

/// A candidate checkpoint and its pooled result on each robot.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateScore {
    /// How the candidate is shown (its folder).
    pub name: String,
    /// One score per robot, in the order evaluated.
    pub robots: Vec<RobotScore>,
}

impl CandidateScore {
    /// Robots whose return is at least `target` times the random policy's.
    pub fn robots_at_target(&self, target: f64) -> usize {
        self.robots.iter().filter(|r| r.ratio() >= target).count()
    }

    /// Get-ups over all robots and sets.
    pub fn get_ups(&self) -> usize {
        self.robots.iter().map(|r| r.get_ups).sum()
    }

    /// The lowest return / random ratio over the robots.
    pub fn worst_ratio(&self) -> f64 {
        self.robots
            .iter()
            .map(RobotScore::ratio)
            .fold(f64::INFINITY, f64::min)
    }

    /// Orders by the selection rule: `Less` when `self` is the better one.
    pub fn compare(&self, other: &Self, target: f64) -> Ordering {
        other
            .robots_at_target(target)
            .cmp(&self.robots_at_target(target))
            .then(other.get_ups().cmp(&self.get_ups()))
            .then(other.worst_ratio().total_cmp(&self.worst_ratio()))
    }
}

/// Sorts `candidates` best first by the selection rule (stable: equal
/// candidates keep their order).
pub fn rank(candidates: &mut [CandidateScore], target: f64) {
    candidates.sort_by(|a, b| a.compare(b, target));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(episodes: usize, mean_return: f64, success_rate: f64) -> EvalSummary {
        EvalSummary {
            episodes,
            mean_return,
            success_rate,
            ..Default::default()
        }
    }

    fn candidate(name: &str, robots: &[(f64, f64, usize)]) -> CandidateScore {
        CandidateScore {
            name: name.into(),
            robots: robots
                .iter()
                .enumerate()
                .map(|(i, &(mean_return, random_return, get_ups))| RobotScore {
                    robot: format!("r{i}"),
                    episodes: 20,
                    mean_return,
                    random_return,
                    get_ups,
                })
                .collect(),
        }
    }

    #[test]
    fn fall_sets_parse_and_bad_ones_name_the_problem() {
        assert_eq!(
            "99:20".parse::<FallSet>(),
            Ok(FallSet {
                seed: 99,
                episodes: 20
            })
        );
        for (bad, why) in [
            ("99", "no ':'"),
            ("x:20", "seed"),
            ("-1:20", "seed"),
            ("99:0", "at least 1"),
            ("99:many", "episode count"),
        ] {
            let e = bad.parse::<FallSet>().unwrap_err();
            assert!(e.contains(bad) && e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn pooling_weights_returns_by_episodes_and_sums_get_ups() {
        let (p1, r1) = (summary(20, 10.0, 0.25), summary(20, 2.0, 0.0));
        let (p2, r2) = (summary(40, 40.0, 0.5), summary(40, 5.0, 0.0));
        let s = RobotScore::pool("bez2", &[(p1, r1), (p2, r2)]);
        assert_eq!(s.episodes, 60);
        assert!((s.mean_return - 30.0).abs() < 1e-12, "{}", s.mean_return);
        assert!((s.random_return - 4.0).abs() < 1e-12);
        assert_eq!(s.get_ups, 5 + 20);
        assert!((s.ratio() - 7.5).abs() < 1e-12);
    }

    #[test]
    fn ranking_follows_target_count_then_get_ups_then_worst_ratio() {
        // a: 2 robots at 3x, 1 get-up. b: 1 at 3x, many get-ups.
        // c: as a with more get-ups. d: as c with a better worst ratio.
        let a = candidate("a", &[(30.0, 10.0, 1), (9.0, 3.0, 0), (10.0, 10.0, 0)]);
        let b = candidate("b", &[(30.0, 10.0, 9), (1.0, 3.0, 9), (10.0, 10.0, 9)]);
        let c = candidate("c", &[(30.0, 10.0, 4), (9.0, 3.0, 0), (10.0, 10.0, 0)]);
        let d = candidate("d", &[(30.0, 10.0, 4), (9.0, 3.0, 0), (20.0, 10.0, 0)]);
        let mut all = vec![b.clone(), a.clone(), c.clone(), d.clone()];
        rank(&mut all, 3.0);
        let order: Vec<&str> = all.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(order, ["d", "c", "a", "b"]);
        assert_eq!(d.worst_ratio(), 2.0);
        // The target moves the count: at 1× b's second robot still misses.
        assert_eq!(b.robots_at_target(1.0), 2);
        assert_eq!(a.robots_at_target(1.0), 3);
    }

    #[test]
    fn a_zero_random_return_counts_as_beaten() {
        let s = RobotScore {
            robot: "r".into(),
            episodes: 1,
            mean_return: 1.0,
            random_return: 0.0,
            get_ups: 0,
        };
        assert!(s.ratio().is_infinite());
    }
}
