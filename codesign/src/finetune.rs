//! The per-iteration control-policy update of Algorithm 1 (π_i → π_{i+1}):
//! its settings (the `[finetune]` section of a co-design config), the pool of
//! designs it trains on, and the acceptance rule that guards π_i's skill.
//!
//! A finetuning that starts with fresh optimisers and an empty replay buffer
//! can wreck a good pretrained policy in a few hundred updates (measured in
//! `docs/notebook/finetuning.md`). Four settings protect it: a critic warm-up with
//! the actor frozen, so the actor's first gradients come from a critic fitted
//! to the new designs; a share of episodes on the base design, so the policy
//! does not forget it; and `accept = "if_better"`, which keeps π_i unless
//! π_{i+1} scores higher on the buffer's morphologies and ψ0 over guard
//! falls that neither the search nor the finetuning saw. An optional
//! `anchor` penalises the actor's distance from π_i's means, so that a
//! finetuning of a policy that already gets up from nearly every fall
//! moves it only where the critics' gradient is strong (measured in
//! `docs/notebook/finetuning.md` § An anchor to π_i).
//!
//! Two more settings let an unanchored finetuning at a training run's
//! learning rate move π_i without wrecking it (measured in
//! `docs/learning_per_cpu_hour.md` § Round 8): `actor_lr_ramp` raises the
//! actor's learning rate from near zero over its first updates, as Adam
//! starts cold from a checkpoint without optimiser moments; and
//! `keep_best_every` scores the finetuning's checkpoints on falls of
//! their own and gives back the best, π_i included, so a finetuning
//! that collapses late returns what it had before.

use std::sync::Arc;

use robocraft_agents::FinetuneSettings;
use robocraft_agents::run::tensorboard::ScalarSink;
use robocraft_env::CompiledRobot;
use serde::{Deserialize, Serialize};

use crate::falls::FallSet;

/// The learning-rate ramp's steps (`actor_lr_ramp`): the rate is
/// `actor_lr · k / PIECES` over the k-th piece of the ramp.
pub const ACTOR_LR_RAMP_PIECES: u64 = 16;

/// When a finetuned policy π_{i+1} replaces π_i.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Accept {
    /// Always (the paper's Algorithm 1).
    Always,
    /// Only when it scores better than π_i on the buffer's morphologies and
    /// ψ0 over the iteration's guard falls, by `guard_z` standard errors.
    IfBetter,
}

impl Accept {
    /// The name in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            Accept::Always => "always",
            Accept::IfBetter => "if_better",
        }
    }
}

/// Every setting of the per-iteration finetuning (`[finetune]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinetuneConfig {
    /// Finetune the policy each iteration (false: the RQ3 ablation, `--no-finetune`).
    pub enabled: bool,
    /// Environment steps of finetuning per iteration (the paper's 1e5).
    pub steps: u64,
    /// Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Adam learning rate of the twin critics (and of the entropy coefficient).
    pub critic_lr: f64,
    /// Of `steps`, the first ones in which only the critics learn, the actor frozen.
    pub critic_warmup: u64,
    /// Env steps collected with the policy's own actions before any update.
    pub learning_starts: u64,
    /// Replay buffer capacity in transitions (a fresh buffer per iteration).
    pub replay_size: usize,
    /// Gradient updates per env step (the update-to-data ratio).
    pub updates_per_step: f64,
    /// Keep the actor's batch-renormalisation running statistics as π_i has
    /// them (see `Agent::set_actor_stats_frozen`): a multi-design policy's
    /// statistics are those of all its designs, and one design's
    /// transitions replace them within a few hundred updates.
    pub freeze_actor_stats: bool,
    /// Keep the critics' batch-renormalisation running statistics as π_i
    /// has them (`Agent::set_critic_stats_frozen`), as `freeze_actor_stats`
    /// does the actor's: the actor's step evaluates the critics with them.
    /// `false` (the default): they move to the fresh replay's.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub freeze_critic_stats: bool,
    /// Share of finetuning episodes on the initial design ψ0 instead of the
    /// buffer's morphologies, in [0, 1).
    pub base_share: f64,
    /// Share of the learner's training episodes on the seven robots the
    /// shipped π0 was pretrained on, each as bundled
    /// ([`robocraft_env::robots::PAPER_ROBOTS`]), in [0, 1): the fresh
    /// replay then holds the states π0 learnt on beside the pool's, as its
    /// pretraining buffer did. The judge and the guard still score the
    /// pool's designs only. 0 (the default): none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rehearsal_share: f64,
    /// When π_{i+1} replaces π_i.
    pub accept: Accept,
    /// Guard falls per buffer morphology for `accept = "if_better"`.
    pub guard_episodes: usize,
    /// How sure the guard must be: π' is kept when its mean paired gain
    /// over π_i (same morphologies, same falls) is at least `guard_z`
    /// standard errors; 0 keeps it whenever it does not score lower.
    #[serde(default)]
    pub guard_z: f64,
    /// The exploration noise each finetuning starts from: when set, the
    /// actor's log σ is made this constant for every observation
    /// (`Agent::set_log_std`), its means untouched. A distilled
    /// student's σ was never trained (`assets/policy_distilled`: log σ
    /// spread over ±4, around 0): its stochastic episodes return a third of
    /// what its deterministic ones do, so the critics would learn the values
    /// of a policy the loop never evaluates. `None` keeps the checkpoint's σ.
    #[serde(default)]
    pub explore_log_std: Option<f64>,
    /// The entropy coefficient α each finetuning starts from (it is then
    /// tuned as in training); `None` keeps the checkpoint's. The shipped
    /// policy's α is its untrained initial value, 1, where the reward is
    /// of order 0.3 a step.
    #[serde(default)]
    pub ent_coef: Option<f64>,
    /// Weight β of a penalty that keeps π' near π_i: each actor update also
    /// minimises β · the batch mean of ‖μ'(s) − μ_i(s)‖² over the
    /// pre-squash means (`Agent::set_anchor`). `None` or 0: no penalty
    /// (the paper preset); 3 in `quick` and `medium`.
    #[serde(default)]
    pub anchor: Option<f64>,
    /// Env steps after the critic warm-up over which the actor's learning
    /// rate rises linearly to `actor_lr`, in [`ACTOR_LR_RAMP_PIECES`] equal
    /// steps (0: `actor_lr` from the first actor update). A checkpoint
    /// without optimiser moments (the shipped policy has none) starts Adam
    /// cold: its first updates move every weight by about the full learning
    /// rate in the sign of one minibatch's gradient.
    #[serde(default)]
    pub actor_lr_ramp: u64,
    /// Keep the best of the finetuning's checkpoints, not the last: every
    /// this many env steps after the critic warm-up, and at the end, the
    /// actor is scored on `keep_best_falls` falls of each design it trains
    /// on (falls of its own), and the finetuning gives back the
    /// best-scoring one, the policy it started from included (0: off,
    /// the last is kept). A long unanchored finetuning can gain on one seed
    /// and collapse on the next (`docs/learning_per_cpu_hour.md` § Round 7).
    #[serde(default)]
    pub keep_best_every: u64,
    /// Falls per design each checkpoint is scored on (`keep_best_every`).
    #[serde(default)]
    pub keep_best_falls: usize,
    /// The finetuning trainer logs its losses and returns to the run's
    /// TensorBoard every this many env steps (`None`: the trainer's
    /// default, `TrainerConfig::log_every`, 200).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_every: Option<u64>,
    /// How the policy is finetuned: the checkpoint's own learner (SAC or
    /// CrossQ, with the settings above) or augmented random search on the
    /// actor's mean head (`codesign/src/ars.rs`, with `[finetune.ars]`). Either
    /// spends `steps` env steps, and `keep_best_every` and the guard
    /// apply to both.
    #[serde(default, skip_serializing_if = "FinetuneAlgorithm::is_learner")]
    pub algorithm: FinetuneAlgorithm,
    /// The search's settings for `algorithm = "ars"` (left out: the defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ars: Option<ArsConfig>,
}

/// What an `algorithm = "ars"` finetuning spends ([`FinetuneConfig::ars_plan`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArsPlan {
    /// Iterations.
    pub iterations: u64,
    /// Env steps of each (2 N · falls episodes at full length).
    pub per_iteration: u64,
    /// The iterations after which the head is judged, counted from 1.
    pub judged: Vec<u64>,
}

impl ArsPlan {
    /// Env steps of the whole search.
    pub fn steps(&self) -> u64 {
        self.iterations * self.per_iteration
    }
}

/// How a finetuning changes the policy (`[finetune] algorithm`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FinetuneAlgorithm {
    /// The checkpoint's own off-policy learner (SAC or CrossQ) on a fresh
    /// replay buffer: the paper's finetuning.
    #[default]
    Learner,
    /// Augmented random search (Mania et al. 2018) on the actor's mean
    /// head, scored by the deterministic return co-design measures.
    Ars,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl FinetuneAlgorithm {
    fn is_learner(&self) -> bool {
        *self == FinetuneAlgorithm::Learner
    }
}

/// The settings of an `algorithm = "ars"` finetuning (`[finetune.ars]`),
/// named as in Mania et al.'s Algorithm 2: N directions, the top b of
/// them, noise ν and step α; each direction is scored on `falls` falls.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArsConfig {
    /// N: directions drawn per iteration (each scored at +ν and −ν).
    pub directions: usize,
    /// b: of them, the ones whose better side scored highest make the
    /// step (0: all N).
    pub top: usize,
    /// Falls each policy of an iteration is scored on, the same falls for
    /// all of them (fresh falls each iteration, drawn over the pool).
    pub falls: usize,
    /// ν: the perturbation's scale, in units of the actor's pre-squash
    /// mean (a weight's share is scaled by 1/√fan-in).
    pub noise: f64,
    /// α: the step, in the same units, per standard deviation of the
    /// returns the step uses.
    pub step: f64,
}

impl Default for ArsConfig {
    fn default() -> Self {
        Self {
            directions: 8,
            top: 0,
            falls: 16,
            noise: 0.03,
            step: 0.02,
        }
    }
}

impl ArsConfig {
    /// The directions that make each step (b).
    pub fn top_directions(&self) -> usize {
        if self.top == 0 {
            self.directions
        } else {
            self.top.min(self.directions)
        }
    }

    /// Env steps one iteration spends with episodes of `episode_steps`.
    pub fn steps_per_iteration(&self, episode_steps: u64) -> u64 {
        2 * self.directions as u64 * self.falls as u64 * episode_steps
    }

    fn check(&self) -> Result<(), (String, String, String)> {
        let bad = |name: &str, value: &dyn std::fmt::Display, allowed: &str| {
            Err((
                format!("finetune.ars.{name}"),
                value.to_string(),
                allowed.to_string(),
            ))
        };
        if !(1..=1024).contains(&self.directions) {
            return bad("directions", &self.directions, "must be in 1..=1024");
        }
        if self.top > self.directions {
            return bad(
                "top",
                &self.top,
                &format!(
                    "must be in 0..=finetune.ars.directions = {} (0: all of them)",
                    self.directions
                ),
            );
        }
        if !(1..=10_000).contains(&self.falls) {
            return bad("falls", &self.falls, "must be in 1..=10000");
        }
        for (name, v) in [("noise", self.noise), ("step", self.step)] {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return bad(name, &v, "must be in (0, 10]");
            }
        }
        Ok(())
    }
}

impl FinetuneConfig {
    /// The paper's settings: 1e5 steps at its learning rate of 1e-3, always accepted.
    pub fn paper() -> Self {
        Self {
            enabled: true,
            steps: 100_000,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            critic_warmup: 0,
            learning_starts: 2048,
            replay_size: 100_000,
            updates_per_step: 1.0,
            freeze_actor_stats: false,
            freeze_critic_stats: false,
            base_share: 0.0,
            rehearsal_share: 0.0,
            accept: Accept::Always,
            guard_episodes: 10,
            guard_z: 0.0,
            explore_log_std: None,
            ent_coef: None,
            anchor: None,
            actor_lr_ramp: 0,
            keep_best_every: 0,
            keep_best_falls: 0,
            log_every: None,
            algorithm: FinetuneAlgorithm::Learner,
            ars: None,
        }
    }

    /// How the agent learns during the finetuning, as the agent takes it;
    /// `critic_warmup`: whether it starts with the actor frozen.
    pub fn agent_settings(&self, critic_warmup: bool) -> FinetuneSettings {
        FinetuneSettings {
            actor_lr: self.actor_lr as f32,
            critic_lr: self.critic_lr as f32,
            log_std: self.explore_log_std.map(|v| v as f32),
            ent_coef: self.ent_coef.map(|v| v as f32),
            freeze_actor_stats: self.freeze_actor_stats,
            freeze_critic_stats: self.freeze_critic_stats,
            anchor: self.anchor.map(|w| w as f32),
            actor_frozen: critic_warmup,
        }
    }

    /// The pieces of the actor's learning-rate ramp (`actor_lr_ramp`), as
    /// `(end, lr)`: train at `lr` until the finetuning's env step `end`,
    /// counted from its start (the critic warm-up included). Empty
    /// without a ramp; the last piece ends the ramp at `actor_lr`.
    pub fn actor_lr_ramp_pieces(&self) -> Vec<(u64, f64)> {
        if self.actor_lr_ramp == 0 {
            return Vec::new();
        }
        let start = self.critic_warmup.min(self.steps);
        (1..=ACTOR_LR_RAMP_PIECES)
            .map(|k| {
                let end = start + self.actor_lr_ramp * k / ACTOR_LR_RAMP_PIECES;
                (end, self.actor_lr * k as f64 / ACTOR_LR_RAMP_PIECES as f64)
            })
            .collect()
    }

    /// The env steps, counted from the finetuning's start, at which its
    /// checkpoints are scored (`keep_best_every`): every `keep_best_every`
    /// after the critic warm-up, and the end. Empty when off.
    pub fn keep_best_checkpoints(&self) -> Vec<u64> {
        if self.keep_best_every == 0 {
            return Vec::new();
        }
        let start = self.critic_warmup.min(self.steps);
        let mut at: Vec<u64> = (1..)
            .map(|k| start + k * self.keep_best_every)
            .take_while(|&t| t < self.steps)
            .collect();
        at.push(self.steps);
        at
    }

    /// The `[finetune.ars]` settings, the defaults where the table is left out.
    pub fn ars_settings(&self) -> ArsConfig {
        self.ars.clone().unwrap_or_default()
    }

    /// An `algorithm = "ars"` finetuning's plan for episodes of
    /// `episode_steps` control steps: its iterations (those that fit in
    /// `steps`, at least one), the env steps of each, and the iterations
    /// after which the head is judged (`keep_best_every`: the first
    /// iteration end at or past each multiple of it, and the last; none
    /// when off), counted from 1.
    pub fn ars_plan(&self, episode_steps: u64) -> ArsPlan {
        let per_iteration = self
            .ars_settings()
            .steps_per_iteration(episode_steps)
            .max(1);
        let iterations = (self.steps / per_iteration).max(1);
        let mut judged = Vec::new();
        let mut passed = 0;
        for t in 1..=iterations {
            // keep_best_every = 0: judged never.
            let Some(at) = (t * per_iteration).checked_div(self.keep_best_every) else {
                break;
            };
            if at > passed || t == iterations {
                judged.push(t);
                passed = at;
            }
        }
        ArsPlan {
            iterations,
            per_iteration,
            judged,
        }
    }

    /// Checks every value; `Err((name, value, allowed))` names the first bad one.
    pub fn check(&self) -> Result<(), (String, String, String)> {
        let bad = |name: &str, value: &dyn std::fmt::Display, allowed: &str| {
            Err((
                format!("finetune.{name}"),
                value.to_string(),
                allowed.to_string(),
            ))
        };
        if !self.enabled {
            return Ok(());
        }
        if self.steps == 0 {
            return bad(
                "steps",
                &0,
                "must be at least 1 when finetuning is on (set finetune.enabled = false, or pass --no-finetune, for the RQ3 ablation)",
            );
        }
        for (name, v) in [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return bad(name, &v, "must be a number in [0, 1]");
            }
        }
        if self.critic_warmup > self.steps {
            return bad(
                "critic_warmup",
                &self.critic_warmup,
                &format!("must not exceed finetune.steps = {}", self.steps),
            );
        }
        if self.learning_starts == 0 || self.learning_starts > self.steps {
            return bad(
                "learning_starts",
                &self.learning_starts,
                &format!("must be in [1, finetune.steps = {}]", self.steps),
            );
        }
        let most = robocraft_agents::run::limits::MAX_TRANSITIONS;
        if self.replay_size == 0 || self.replay_size as u64 > most {
            return bad(
                "replay_size",
                &self.replay_size,
                &format!("must be in 1..={most}"),
            );
        }
        if !(self.updates_per_step.is_finite() && self.updates_per_step > 0.0)
            || self.updates_per_step > 64.0
        {
            return bad(
                "updates_per_step",
                &self.updates_per_step,
                "must be in (0, 64]",
            );
        }
        if !(self.base_share.is_finite() && (0.0..1.0).contains(&self.base_share)) {
            return bad(
                "base_share",
                &self.base_share,
                "must be in [0, 1) (1 would never train on the buffer's morphologies)",
            );
        }
        if !(self.rehearsal_share.is_finite() && (0.0..1.0).contains(&self.rehearsal_share)) {
            return bad(
                "rehearsal_share",
                &self.rehearsal_share,
                "must be in [0, 1) (1 would never train on the pool's designs)",
            );
        }
        if self.rehearsal_share > 0.0 && self.algorithm == FinetuneAlgorithm::Ars {
            return bad(
                "rehearsal_share",
                &self.rehearsal_share,
                "applies to algorithm = \"learner\" only (the search scores the pool's designs); leave it out or 0",
            );
        }
        if !(self.guard_z.is_finite() && (0.0..=10.0).contains(&self.guard_z)) {
            return bad(
                "guard_z",
                &self.guard_z,
                "must be in [0, 10] standard errors",
            );
        }
        if let Some(v) = self.explore_log_std
            && !(v.is_finite() && (-10.0..=2.0).contains(&v))
        {
            return bad(
                "explore_log_std",
                &v,
                "must be a log standard deviation in [-10, 2] (or left out to keep the policy's own)",
            );
        }
        if let Some(v) = self.ent_coef
            && !(v.is_finite() && v > 0.0 && v <= 10.0)
        {
            return bad(
                "ent_coef",
                &v,
                "must be in (0, 10] (or left out to keep the policy's own)",
            );
        }
        if let Some(v) = self.anchor
            && !(v.is_finite() && (0.0..=1e6).contains(&v))
        {
            return bad(
                "anchor",
                &v,
                "must be a weight in [0, 1e6] (0 or left out: no penalty)",
            );
        }
        if self.actor_lr_ramp > self.steps - self.critic_warmup {
            return bad(
                "actor_lr_ramp",
                &self.actor_lr_ramp,
                &format!(
                    "must not exceed finetune.steps - finetune.critic_warmup = {}",
                    self.steps - self.critic_warmup
                ),
            );
        }
        if self.keep_best_every > self.steps {
            return bad(
                "keep_best_every",
                &self.keep_best_every,
                &format!(
                    "must not exceed finetune.steps = {} (0: keep the last checkpoint)",
                    self.steps
                ),
            );
        }
        if self.keep_best_every > 0 && !(1..=10_000).contains(&self.keep_best_falls) {
            return bad(
                "keep_best_falls",
                &self.keep_best_falls,
                "must be in 1..=10000 falls per design when finetune.keep_best_every is set",
            );
        }
        if self.log_every == Some(0) {
            return bad(
                "log_every",
                &0,
                "must be at least 1 env step (or left out for the trainer's 200)",
            );
        }
        if let Some(ars) = &self.ars {
            ars.check()?;
        }
        if self.accept == Accept::IfBetter && self.guard_episodes == 0 {
            return bad(
                "guard_episodes",
                &0,
                "must be at least 1 with accept = \"if_better\"",
            );
        }
        Ok(())
    }
}

/// The finetuning pool: the buffer's morphologies and, for `base_share` of
/// the episodes, the initial design. The env draws its robot uniformly from
/// the pool, so the share is met by repeating entries: `b` copies of the base
/// and `m` of each of the `k` members with `b / (b + m k)` nearest the share
/// (at most 64 entries).
pub fn finetune_pool(
    members: Vec<Arc<CompiledRobot>>,
    base: Arc<CompiledRobot>,
    base_share: f64,
) -> Vec<Arc<CompiledRobot>> {
    mixed_pool(members, &[base], base_share)
}

/// `pool` with `rehearsal` mixed in for `share` of the episodes: `m`
/// copies of each of the `k` entries of `pool` and `b` of each of the `r`
/// of `rehearsal`, with `b r / (b r + m k)` nearest the share (at most 64
/// entries; `pool` itself when the share is 0 or either list is empty).
pub(crate) fn mixed_pool(
    pool: Vec<Arc<CompiledRobot>>,
    rehearsal: &[Arc<CompiledRobot>],
    share: f64,
) -> Vec<Arc<CompiledRobot>> {
    let (k, r) = (pool.len(), rehearsal.len());
    if share <= 0.0 || k == 0 || r == 0 {
        return pool;
    }
    let (b, m) = share_counts(k, r, share);
    let mut mixed = Vec::with_capacity(b * r + m * k);
    for _ in 0..m {
        mixed.extend(pool.iter().cloned());
    }
    for _ in 0..b {
        mixed.extend(rehearsal.iter().cloned());
    }
    mixed
}

/// `(b, m)` with `b r / (b r + m k)` nearest `share` and `b r + m k ≤ 64`
/// (ties: fewest entries; `r` and `k` at least 1).
fn share_counts(k: usize, r: usize, share: f64) -> (usize, usize) {
    let (k, r) = (k.max(1), r.max(1));
    let mut best = (0, 1, f64::INFINITY);
    for m in 1..=(64 / k).max(1) {
        for b in 0..=64usize.saturating_sub(m * k) / r {
            let err = ((b * r) as f64 / (b * r + m * k) as f64 - share).abs();
            if err < best.2 - 1e-12 {
                best = (b, m, err);
            }
        }
    }
    (best.0, best.1)
}

/// The run's TensorBoard as one finetuning's trainer sees it: its tags
/// under `finetune/` (`finetune/train/critic_loss`, ...) and its env steps
/// on the run's continuous finetuning axis, iteration `i` starting at
/// `i × (steps + 2 × envs)` (the trainer rounds each of its two phases up to
/// whole vector steps, so no iteration's steps reach the next one's).
pub struct FinetuneLog<S: ScalarSink> {
    inner: S,
    offset: u64,
}

impl<S: ScalarSink> FinetuneLog<S> {
    /// The log of iteration `iteration`'s finetuning of `steps` env steps on `envs` envs.
    pub fn new(inner: S, iteration: usize, steps: u64, envs: usize) -> Self {
        Self {
            inner,
            offset: Self::stride(steps, envs) * iteration as u64,
        }
    }

    /// Env steps between two iterations' starts on the finetuning axis.
    pub fn stride(steps: u64, envs: usize) -> u64 {
        steps + 2 * envs as u64
    }
}

impl<S: ScalarSink> ScalarSink for FinetuneLog<S> {
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        self.inner
            .scalar(&format!("finetune/{tag}"), self.offset + step, value);
    }

    fn flush(&mut self) {
        self.inner.flush();
    }
}

/// What one iteration's finetuning did and which policy the loop kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinetuneRecord {
    /// Env steps trained.
    pub steps: u64,
    /// Mean return of the episodes finished while finetuning (`None`: none finished).
    pub train_return: Option<f64>,
    /// The acceptance rule in force.
    pub accept: Accept,
    /// π_i's mean score over the buffer's morphologies and ψ0 on the guard falls.
    pub guard_before: Option<f64>,
    /// π_{i+1}'s score on the same morphologies and falls.
    pub guard_after: Option<f64>,
    /// The gain the guard asked for: `guard_z` standard errors of the mean
    /// paired difference.
    #[serde(default)]
    pub guard_margin: Option<f64>,
    /// The guard falls (per morphology).
    pub guard_falls: Option<FallSet>,
    /// With `keep_best_every`: the env step of the checkpoint the
    /// finetuning gave back (0: the policy it started from).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept_checkpoint: Option<u64>,
    /// Whether π_{i+1} replaced π_i.
    pub accepted: bool,
}

#[cfg(test)]
mod tests {
    use super::share_counts;
    use std::sync::Arc;

    #[test]
    fn the_actor_lr_ramp_rises_to_the_rate_and_ends_where_set() {
        let mut c = super::FinetuneConfig {
            steps: 4000,
            critic_warmup: 1000,
            actor_lr: 3e-4,
            actor_lr_ramp: 0,
            ..super::FinetuneConfig::paper()
        };
        assert!(c.actor_lr_ramp_pieces().is_empty());
        for ramp in [1, 15, 16, 2000, 3000] {
            c.actor_lr_ramp = ramp;
            assert!(c.check().is_ok(), "ramp {ramp}");
            let pieces = c.actor_lr_ramp_pieces();
            assert_eq!(pieces.len() as u64, super::ACTOR_LR_RAMP_PIECES);
            for w in pieces.windows(2) {
                assert!(w[0].0 <= w[1].0 && w[0].1 < w[1].1, "ramp {ramp}: {w:?}");
            }
            assert!(pieces[0].0 >= 1000 && pieces[0].1 > 0.0);
            assert_eq!(*pieces.last().unwrap(), (1000 + ramp, 3e-4));
        }
        c.actor_lr_ramp = 3001;
        assert_eq!(c.check().unwrap_err().0, "finetune.actor_lr_ramp");
    }

    #[test]
    fn an_ars_plan_is_whole_iterations_judged_past_each_multiple_and_at_the_end() {
        let ars = super::ArsConfig {
            directions: 2,
            falls: 3,
            ..super::ArsConfig::default()
        };
        // 2 · 2 · 3 episodes of 10 steps: 120 env steps an iteration.
        let mut c = super::FinetuneConfig {
            algorithm: super::FinetuneAlgorithm::Ars,
            ars: Some(ars),
            steps: 1000,
            keep_best_every: 250,
            ..super::FinetuneConfig::paper()
        };
        let plan = c.ars_plan(10);
        assert_eq!((plan.iterations, plan.per_iteration), (8, 120));
        assert_eq!(plan.steps(), 960);
        // Ends at 120, 240, 360, ...: 360 is the first past 250, 600 past
        // 500, 840 past 750, and 960 the last.
        assert_eq!(plan.judged, vec![3, 5, 7, 8]);
        c.steps = 50;
        assert_eq!(c.ars_plan(10).iterations, 1, "at least one iteration");
        c.keep_best_every = 0;
        assert!(c.ars_plan(10).judged.is_empty());
        assert_eq!(super::ArsConfig::default().top_directions(), 8);
    }

    #[test]
    fn the_checkpoints_kept_from_are_every_so_many_steps_and_the_end() {
        let mut c = super::FinetuneConfig {
            steps: 4000,
            critic_warmup: 1000,
            ..super::FinetuneConfig::paper()
        };
        assert!(c.keep_best_checkpoints().is_empty());
        c.keep_best_every = 1000;
        assert_eq!(c.check().unwrap_err().0, "finetune.keep_best_falls");
        c.keep_best_falls = 10;
        assert!(c.check().is_ok());
        assert_eq!(c.keep_best_checkpoints(), vec![2000, 3000, 4000]);
        c.keep_best_every = 1200;
        assert_eq!(c.keep_best_checkpoints(), vec![2200, 3400, 4000]);
        c.keep_best_every = 4000;
        assert_eq!(c.keep_best_checkpoints(), vec![4000]);
        c.keep_best_every = 4001;
        assert_eq!(c.check().unwrap_err().0, "finetune.keep_best_every");
    }

    #[test]
    fn share_counts_meet_the_share() {
        // r = 1: the ψ0 share; r = 7: the seven pretraining robots.
        for r in [1, 7] {
            for k in 1..=6 {
                for share in [0.1, 0.25, 1.0 / 3.0, 0.5, 0.9] {
                    let (b, m) = share_counts(k, r, share);
                    assert!(b * r + m * k <= 64 && m >= 1);
                    let got = (b * r) as f64 / (b * r + m * k) as f64;
                    let tolerance = if r == 1 { 0.03 } else { 0.06 };
                    assert!(
                        (got - share).abs() < tolerance,
                        "k {k} r {r} share {share}: {got}"
                    );
                }
            }
        }
        assert_eq!(share_counts(2, 1, 0.0).0, 0);
        assert_eq!(share_counts(1, 7, 0.5), (1, 7));
    }

    #[test]
    fn a_mixed_pool_holds_the_share_and_every_robot() {
        use robocraft_env::robots::{PAPER_ROBOTS, compile, compile_pool};
        let design = compile("bez1").unwrap();
        let rehearsal = compile_pool(&PAPER_ROBOTS).unwrap();
        let mixed = super::mixed_pool(vec![design.clone()], &rehearsal, 0.5);
        // One of each of the seven, seven of the design (itself bez1's stock design).
        assert_eq!(mixed.len(), 14);
        for robot in &rehearsal {
            assert!(mixed.iter().any(|m| m.hash == robot.hash));
        }
        let of_design = mixed.iter().filter(|m| Arc::ptr_eq(m, &design)).count();
        assert_eq!(of_design, 7);
        assert_eq!(
            super::mixed_pool(vec![design.clone()], &rehearsal, 0.0).len(),
            1
        );
        assert_eq!(super::mixed_pool(vec![design], &[], 0.5).len(), 1);
    }

    #[test]
    fn rehearsal_share_is_checked() {
        let mut c = super::FinetuneConfig::paper();
        c.rehearsal_share = 1.0;
        assert_eq!(c.check().unwrap_err().0, "finetune.rehearsal_share");
        c.rehearsal_share = f64::NAN;
        assert_eq!(c.check().unwrap_err().0, "finetune.rehearsal_share");
        c.rehearsal_share = 0.5;
        assert!(c.check().is_ok());
        c.algorithm = super::FinetuneAlgorithm::Ars;
        assert_eq!(c.check().unwrap_err().0, "finetune.rehearsal_share");
    }
}
