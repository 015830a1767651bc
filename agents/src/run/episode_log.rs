//! A training run's `episodes.csv`, one row per finished training episode,
//! and per-design summaries of the episodes between two checkpoints (the
//! `rollout/<robot>/…` TensorBoard scalars of a multi-design run).
//!
//! Columns: `env_step,return,length,robot,start,success,head_ratio`, where
//! `robot` is the design's name, `start` is `fall` or `standing`, `success`
//! is 1 or 0 and `head_ratio` is the final over the standing head height.
//! The last three are empty where the env does not report them. A file
//! written before the last four columns existed keeps its rows, padded
//! with empty fields.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{AgentError, Result};
use crate::run::running_episodes::EpisodeStat;

/// The first line of `episodes.csv`.
pub const HEADER: &str = "env_step,return,length,robot,start,success,head_ratio";

/// How many fields a row of [`HEADER`] has.
const FIELDS: usize = 7;

/// An open `episodes.csv`, appended to as episodes finish.
pub struct EpisodeLog {
    path: PathBuf,
    file: File,
    names: Vec<String>,
}

impl EpisodeLog {
    /// Opens the log of a run that stands at `env_steps`, keeping the rows
    /// up to that step: a killed session's later episodes are replayed when
    /// the run resumes, not repeated. `names` are the run's robots in pool
    /// order (a name repeated where the run weights a design).
    pub fn open(path: &Path, env_steps: u64, names: &[String]) -> Result<Self> {
        let kept: String = std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .skip(1)
            .filter(|l| {
                l.split(',')
                    .next()
                    .and_then(|s| s.parse::<u64>().ok())
                    .is_some_and(|s| s <= env_steps)
            })
            .map(|l| {
                let pad = FIELDS.saturating_sub(l.split(',').count());
                format!("{l}{}\n", ",".repeat(pad))
            })
            .collect();
        robocraft_fsutil::write_atomic(path, format!("{HEADER}\n{kept}").as_bytes())?;
        let file = robocraft_fsutil::open_for_writing(path, true)?;
        Ok(Self {
            path: path.to_owned(),
            file,
            names: names.to_vec(),
        })
    }

    /// Appends one row per episode.
    pub fn append(&mut self, episodes: &[EpisodeStat]) -> Result<()> {
        for e in episodes {
            let robot = robot_name(e, &self.names).unwrap_or("");
            let start = if e.standing_start { "standing" } else { "fall" };
            let success = e.success.map_or(String::new(), |s| u8::from(s).to_string());
            let ratio = e.head_ratio.map_or(String::new(), |r| r.to_string());
            writeln!(
                self.file,
                "{},{},{},{robot},{start},{success},{ratio}",
                e.env_step, e.ret, e.length
            )
            .map_err(|err| AgentError::io(&self.path, err))?;
        }
        Ok(())
    }

    /// Appends a stretch of training's finished episodes ([`Self::append`])
    /// and hands `scalar` each design's fall-start mean return and get-up
    /// rate at env step `at`, as `rollout/<robot>/ep_return` and
    /// `rollout/<robot>/success` (see [`by_design`]).
    pub fn record(
        &mut self,
        episodes: &[EpisodeStat],
        at: u64,
        mut scalar: impl FnMut(&str, u64, f64),
    ) -> Result<()> {
        self.append(episodes)?;
        for d in by_design(episodes, &self.names) {
            scalar(&format!("rollout/{}/ep_return", d.robot), at, d.mean_return);
            if let Some(rate) = d.success_rate {
                scalar(&format!("rollout/{}/success", d.robot), at, rate);
            }
        }
        Ok(())
    }
}

/// The design an episode ran on, where the env reported its pool position.
fn robot_name<'a>(e: &EpisodeStat, names: &'a [String]) -> Option<&'a str> {
    e.robot_index.and_then(|k| names.get(k)).map(String::as_str)
}

/// What one design's fall-start episodes did over a stretch of training.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignRollouts {
    /// The design's name.
    pub robot: String,
    /// Finished episodes that started from a fall.
    pub episodes: usize,
    /// Their mean return.
    pub mean_return: f64,
    /// Their share of get-ups, where the env reports success.
    pub success_rate: Option<f64>,
}

/// Groups the fall-start episodes by design (in the order of first
/// appearance in `names`; standing starts, cut episodes and episodes
/// without a design are left out).
pub fn by_design(episodes: &[EpisodeStat], names: &[String]) -> Vec<DesignRollouts> {
    let mut out: Vec<DesignRollouts> = Vec::new();
    let mut successes: Vec<(usize, usize)> = Vec::new();
    for e in episodes.iter().filter(|e| !e.cut && !e.standing_start) {
        let Some(robot) = robot_name(e, names) else {
            continue;
        };
        let k = match out.iter().position(|d| d.robot == robot) {
            Some(k) => k,
            None => {
                out.push(DesignRollouts {
                    robot: robot.to_owned(),
                    episodes: 0,
                    mean_return: 0.0,
                    success_rate: None,
                });
                successes.push((0, 0));
                out.len() - 1
            }
        };
        out[k].episodes += 1;
        out[k].mean_return += e.ret;
        if let Some(s) = e.success {
            successes[k].0 += usize::from(s);
            successes[k].1 += 1;
        }
    }
    for (d, (up, reported)) in out.iter_mut().zip(successes) {
        d.mean_return /= d.episodes as f64;
        d.success_rate = (reported > 0).then(|| up as f64 / reported as f64);
    }
    let order = |r: &str| names.iter().position(|n| n == r);
    out.sort_by_key(|d| order(&d.robot));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stat(env_step: u64, ret: f64, robot: usize, success: bool) -> EpisodeStat {
        EpisodeStat {
            env_step,
            ret,
            length: 10,
            cut: false,
            success: Some(success),
            head_ratio: Some(0.5),
            robot_index: Some(robot),
            standing_start: false,
        }
    }

    #[test]
    fn designs_are_grouped_by_name_without_standing_or_cut_episodes() {
        // bez1 weighted twice (pool positions 0 and 2).
        let names: Vec<String> = ["bez1", "nugus", "bez1"].map(String::from).to_vec();
        let mut standing = stat(5, 100.0, 1, true);
        standing.standing_start = true;
        let mut cut = stat(6, 100.0, 1, true);
        cut.cut = true;
        let episodes = [
            stat(1, 10.0, 2, true),
            stat(2, 20.0, 1, false),
            stat(3, 30.0, 0, false),
            stat(4, 40.0, 0, false),
            standing,
            cut,
        ];
        let d = by_design(&episodes, &names);
        assert_eq!(d.len(), 2);
        assert_eq!((d[0].robot.as_str(), d[0].episodes), ("bez1", 3));
        assert!((d[0].mean_return - 80.0 / 3.0).abs() < 1e-12);
        assert_eq!(d[0].success_rate, Some(1.0 / 3.0));
        assert_eq!((d[1].robot.as_str(), d[1].episodes), ("nugus", 1));
        assert_eq!(d[1].success_rate, Some(0.0));
    }

    #[test]
    fn reopening_keeps_earlier_rows_pads_old_ones_and_drops_later_ones() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        std::fs::write(&path, "env_step,return,length\n10,1.5,20\n30,2.5,20\n").unwrap();
        let names = vec!["bez1".to_string()];
        let mut log = EpisodeLog::open(&path, 20, &names).unwrap();
        log.append(&[stat(40, 3.0, 0, true)]).unwrap();
        let mut unknown = stat(50, 4.0, 7, false);
        unknown.success = None;
        unknown.head_ratio = None;
        log.append(&[unknown]).unwrap();
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            format!("{HEADER}\n10,1.5,20,,,,\n40,3,10,bez1,fall,1,0.5\n50,4,10,,fall,,\n")
        );
    }
}
