//! The episodes a training loop's envs are in the middle of: each env's
//! return and length so far, and the episodes finished since the loop's
//! owner last took them. The SAC/CrossQ and PPO loops keep theirs here.

use std::collections::VecDeque;

use robocraft_env::Info;
use serde::{Deserialize, Serialize};

use crate::run::tensorboard::ScalarSink;

/// A finished episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStat {
    /// Env steps (all envs) when it ended.
    pub env_step: u64,
    /// Return.
    pub ret: f64,
    /// Length in steps.
    pub length: usize,
    /// Whether it ended by a checkpoint or a pool change rather than by the env.
    pub cut: bool,
    /// Get-up success, where the env's last info reports it (`success`).
    #[serde(default)]
    pub success: Option<bool>,
    /// Final over standing head height, where reported (`head_ratio`).
    #[serde(default)]
    pub head_ratio: Option<f64>,
    /// Position of the design in the env's pool, where reported (`robot_index`).
    #[serde(default)]
    pub robot_index: Option<usize>,
    /// Whether it started standing rather than fallen (`standing_start`).
    #[serde(default)]
    pub standing_start: bool,
}

impl EpisodeStat {
    /// The record of an episode that ended at `env_step` with return `ret`
    /// after `length` steps; `last` is the info of its last step (none when
    /// it was cut).
    pub(crate) fn from_last_info(
        env_step: u64,
        ret: f64,
        length: usize,
        last: Option<&Info>,
    ) -> Self {
        let get = |key: &str| last.and_then(|info| info.get(key));
        Self {
            env_step,
            ret,
            length,
            cut: last.is_none(),
            success: get("success").map(|v| v > 0.5),
            head_ratio: get("head_ratio"),
            robot_index: get("robot_index").map(|v| v as usize),
            standing_start: get("standing_start").is_some_and(|v| v > 0.5),
        }
    }
}

/// How many finished episodes the progress display averages.
const RECENT: usize = 20;

/// Each env's running return and length, and the finished episodes not yet
/// taken.
#[derive(Debug, Default)]
pub(crate) struct RunningEpisodes {
    returns: Vec<f64>,
    lengths: Vec<usize>,
    finished: Vec<EpisodeStat>,
}

impl RunningEpisodes {
    /// No episode under way on any of `n` envs.
    pub(crate) fn new(n: usize) -> Self {
        Self {
            returns: vec![0.0; n],
            lengths: vec![0; n],
            finished: Vec::new(),
        }
    }

    /// Env `i` took a step that earned `reward`.
    pub(crate) fn step(&mut self, i: usize, reward: f64) {
        self.returns[i] += reward;
        self.lengths[i] += 1;
    }

    /// Ends env `i`'s episode at `env_step`, `last` being the info of its
    /// last step: what every training loop does with an episode that ends.
    /// It is counted in `episodes`, kept among the `recent` ones the
    /// progress display averages and for [`Self::take`], and its return,
    /// length and success go to `logger`.
    pub(crate) fn finish(
        &mut self,
        i: usize,
        last: &Info,
        env_step: u64,
        (episodes, recent): (&mut u64, &mut VecDeque<EpisodeStat>),
        logger: Option<&mut Box<dyn ScalarSink>>,
    ) {
        let stat =
            EpisodeStat::from_last_info(env_step, self.returns[i], self.lengths[i], Some(last));
        self.returns[i] = 0.0;
        self.lengths[i] = 0;
        *episodes += 1;
        if let Some(l) = logger {
            l.scalar("rollout/ep_return", stat.env_step, stat.ret);
            l.scalar("rollout/ep_length", stat.env_step, stat.length as f64);
            if let (Some(success), false) = (stat.success, stat.standing_start) {
                l.scalar(
                    "rollout/success",
                    stat.env_step,
                    f64::from(u8::from(success)),
                );
            }
        }
        recent.push_back(stat);
        while recent.len() > RECENT {
            recent.pop_front();
        }
        self.finished.push(stat);
    }

    /// Forgets the episodes under way (a restart cuts them: they are
    /// neither counted nor kept).
    pub(crate) fn cut_all(&mut self) {
        self.returns.fill(0.0);
        self.lengths.fill(0);
    }

    /// The episodes finished since the last call.
    pub(crate) fn take(&mut self) -> Vec<EpisodeStat> {
        std::mem::take(&mut self.finished)
    }
}
