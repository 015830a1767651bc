//! The off-policy training loop: collect transitions from a vector env
//! with one batched policy call per step, store them, and update the agent.
//!
//! Each vector step gives `n_envs` transitions. Until `learning_starts`
//! env steps the actions are uniform in the action box (SB3's warm-up);
//! after that they are samples of the policy and the agent makes
//! `updates_per_step` gradient updates per env step (update-to-data ratio,
//! 1 for CrossQ), each on a minibatch drawn uniformly from the buffer.
//!
//! [`Trainer::run_steps`] can be called again and again (the co-design loop
//! finetunes this way, swapping the env's robot pool with
//! [`Trainer::set_pool`] in between). Checkpoints ([`crate::run::checkpoint`])
//! are episode boundaries: saving one ends the running episodes (as a time
//! limit would: they bootstrap) and restarts every env from a seed drawn
//! from the trainer's generator and stored in the checkpoint. A run resumed
//! from a checkpoint therefore continues exactly as the uninterrupted run
//! does, transition for transition and update for update.

use std::borrow::BorrowMut;
use std::collections::VecDeque;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::algorithm::agent::Agent;
use crate::algorithm::replay::{Batch, ReplayBuffer};
use crate::algorithm::state::UpdateMetrics;
use crate::error::{AgentError, Result};
use crate::run::running_episodes::{EpisodeStat, RunningEpisodes};
use crate::run::tensorboard::ScalarSink;
use crate::run::value_bound::soft_value_range;
use robocraft_env::Env;
use robocraft_env::vector::{VectorEnv, VectorStep};

/// Settings of the training loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainerConfig {
    /// Replay buffer capacity in transitions.
    pub buffer_size: usize,
    /// Env steps collected before learning starts (with uniform random
    /// actions, or the policy's own when `random_warmup` is off).
    pub learning_starts: u64,
    /// Act uniformly at random before `learning_starts` (off for
    /// finetuning: a pretrained policy fills the buffer with its own actions).
    #[serde(default = "default_true")]
    pub random_warmup: bool,
    /// Gradient updates per env step (the update-to-data ratio; the
    /// reference project's 8 updates per step of 16 envs is 0.5).
    pub updates_per_step: f64,
    /// Learn while the envs simulate: each step's updates run while the
    /// vector env steps the actions chosen before them, so they sample a
    /// buffer without that step's transitions (one step of data staleness,
    /// as asynchronous actors have). With a learner of several threads
    /// the envs step on the learner's thread pool, beside the update; with
    /// a one-thread learner on the vector env's workers; both give the same
    /// run. Off by default: results then depend only on the seed, and runs
    /// are bit-identical to earlier versions.
    pub overlap: bool,
    /// Seed of the exploration, minibatch and env-reset generators.
    pub seed: u64,
    /// Loss scalars are averaged and logged every this many env steps
    /// (with the range of values the critics may take, see
    /// [`crate::run::value_bound`]).
    pub log_every: u64,
}

fn default_true() -> bool {
    true
}

impl Default for TrainerConfig {
    /// SB3 / sbx defaults: a buffer of 10⁶, 100 random steps first, one
    /// update per step; losses logged every 200 env steps.
    fn default() -> Self {
        Self {
            buffer_size: 1_000_000,
            learning_starts: 100,
            random_warmup: true,
            updates_per_step: 1.0,
            overlap: false,
            seed: 0,
            log_every: 200,
        }
    }
}

impl TrainerConfig {
    /// Checks the values (`prefix` is their place in the config file).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let name = |f: &str| AgentError::setting_name(prefix, f);
        crate::run::limits::require_in_range(&[(
            &name("buffer_size"),
            self.buffer_size as u64,
            crate::run::limits::MAX_TRANSITIONS,
        )])?;
        if !(self.updates_per_step.is_finite() && self.updates_per_step >= 0.0) {
            return Err(AgentError::setting(
                name("updates_per_step"),
                self.updates_per_step,
                "must be a finite number >= 0",
            ));
        }
        if self.log_every == 0 {
            return Err(AgentError::setting(
                name("log_every"),
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

/// What the progress callback sees after every vector step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Env steps so far (all envs, this trainer's lifetime).
    pub env_steps: u64,
    /// Env steps at which the current `run_steps` call ends.
    pub target: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Return of the latest finished episode.
    pub last_return: Option<f64>,
    /// Mean return of the last (up to) 20 finished episodes.
    pub mean_return: Option<f64>,
    /// Env steps per second in this call.
    pub steps_per_second: f64,
    /// Gradient updates so far.
    pub updates: u64,
}

/// Counters and generators that a checkpoint saves (with the agent and the buffer).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    /// Env steps so far.
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Fractional gradient updates owed.
    pub update_budget: f64,
    /// Exploration and env-seed generator.
    pub rng: ChaCha8Rng,
    /// Minibatch generator.
    pub sample_rng: ChaCha8Rng,
    /// Seed the envs were last reset with (a resumed run resets them with it).
    pub reset_seed: u64,
    /// Recent finished episodes (for the progress display).
    pub recent: VecDeque<EpisodeStat>,
    /// The loss scalars summed since the last log point (saved so that a
    /// resumed run logs the same averages as an uninterrupted one; absent,
    /// empty, in checkpoints from before it was saved).
    #[serde(default)]
    pub log_window: MetricSums,
    /// The least and largest reward stored so far (for the critics' value
    /// range; absent in checkpoints from before it was kept).
    #[serde(default)]
    pub reward_range: Option<(f64, f64)>,
    /// No updates before this env step: a run resumed without its replay
    /// buffer refills it with the policy's own transitions first (see
    /// `Trainer::resume_refilling`); 0 otherwise.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub refill_until: u64,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

/// Accumulated loss scalars between two log points.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricSums {
    n: u64,
    critic: f64,
    q: f64,
    alpha: f64,
    actor: (f64, u64),
    alpha_loss: (f64, u64),
    entropy: (f64, u64),
}

impl MetricSums {
    fn add(&mut self, m: &UpdateMetrics) {
        self.n += 1;
        self.critic += m.critic_loss as f64;
        self.q += m.mean_q as f64;
        self.alpha += m.ent_coef as f64;
        for (acc, v) in [
            (&mut self.actor, m.actor_loss),
            (&mut self.alpha_loss, m.ent_coef_loss),
            (&mut self.entropy, m.entropy),
        ] {
            if let Some(v) = v {
                acc.0 += v as f64;
                acc.1 += 1;
            }
        }
    }

    /// The window's mean Q, α and entropy (where the actor was updated).
    fn means(&self) -> Option<(f64, f64, Option<f64>)> {
        let n = self.n as f64;
        (self.n > 0).then(|| {
            let (s, k) = self.entropy;
            (self.q / n, self.alpha / n, (k > 0).then(|| s / k as f64))
        })
    }

    fn log(&mut self, sink: &mut dyn ScalarSink, step: u64) {
        if self.n == 0 {
            return;
        }
        let n = self.n as f64;
        sink.scalar("train/critic_loss", step, self.critic / n);
        sink.scalar("train/mean_q", step, self.q / n);
        sink.scalar("train/ent_coef", step, self.alpha / n);
        for (tag, (s, k)) in [
            ("train/actor_loss", self.actor),
            ("train/ent_coef_loss", self.alpha_loss),
            ("train/entropy", self.entropy),
        ] {
            if k > 0 {
                sink.scalar(tag, step, s / k as f64);
            }
        }
        *self = Self::default();
    }
}

/// The parts of a [`Trainer`] an update uses, borrowed apart from its envs
/// so that the two can run at once.
struct Learner<'a> {
    agent: &'a mut Agent,
    buffer: &'a ReplayBuffer,
    config: &'a TrainerConfig,
    state: &'a mut TrainerState,
    batch: &'a mut Batch,
    last_metrics: &'a mut Option<UpdateMetrics>,
}

impl Learner<'_> {
    /// See [`Trainer::learn`].
    fn learn(&mut self, n_envs: usize) -> Result<()> {
        let start = self.config.learning_starts.max(self.state.refill_until);
        if self.state.env_steps < start || self.buffer.is_empty() {
            return Ok(());
        }
        self.state.update_budget += n_envs as f64 * self.config.updates_per_step;
        while self.state.update_budget >= 1.0 {
            self.state.update_budget -= 1.0;
            self.buffer.sample(
                self.agent.config().batch_size,
                &mut self.state.sample_rng,
                self.batch,
            );
            let m = self.agent.update(self.batch)?;
            self.state.log_window.add(&m);
            *self.last_metrics = Some(m);
        }
        Ok(())
    }
}

/// The training loop over a vector env (see the module docs).
///
/// It owns the agent (`A = Agent`, as [`Trainer::resume`] gives) or borrows
/// it (`A = &mut Agent`): a caller that keeps its agent between runs, as the
/// co-design loop's finetuning does, lends it for one run and has it back
/// when the trainer is dropped.
pub struct Trainer<E: Env + 'static, A: BorrowMut<Agent> = Agent> {
    agent: A,
    envs: VectorEnv<E>,
    buffer: ReplayBuffer,
    config: TrainerConfig,
    state: TrainerState,
    obs: Vec<f32>,
    running: RunningEpisodes,
    batch: Batch,
    last_metrics: Option<UpdateMetrics>,
    logger: Option<Box<dyn ScalarSink>>,
    /// Where warnings go (standard error when unset).
    warn: Option<WarningHook>,
    /// Whether the critics' mean Q was outside its range at the last log point.
    q_outside: bool,
}

/// A receiver of the trainer's warnings (e.g. one that prints them above a
/// progress bar).
pub type WarningHook = Box<dyn FnMut(&str) + Send>;

impl<E: Env + 'static, A: BorrowMut<Agent>> Trainer<E, A> {
    /// A trainer with an empty buffer; the envs are reset from a seed drawn
    /// from `config.seed`.
    pub fn new(agent: A, envs: VectorEnv<E>, config: TrainerConfig) -> Result<Self> {
        config.validate("trainer")?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let sample_rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5a4d_504c_4553);
        let reset_seed = rng.random();
        let state = TrainerState {
            env_steps: 0,
            episodes: 0,
            update_budget: 0.0,
            rng,
            sample_rng,
            reset_seed,
            recent: VecDeque::new(),
            log_window: MetricSums::default(),
            reward_range: None,
            refill_until: 0,
        };
        let (o, a) = (agent.borrow().obs_dim(), agent.borrow().act_dim());
        crate::run::limits::check_buffer_memory("buffer_size", config.buffer_size as u64, o, a)?;
        let buffer = ReplayBuffer::new(config.buffer_size, o, a)?;
        Self::from_parts(agent, envs, buffer, config, state)
    }

    /// A trainer from saved parts (checkpoint loading); resets the envs with `state.reset_seed`.
    pub fn from_parts(
        agent: A,
        mut envs: VectorEnv<E>,
        buffer: ReplayBuffer,
        config: TrainerConfig,
        state: TrainerState,
    ) -> Result<Self> {
        config.validate("trainer")?;
        let (o, a) = (envs.observation_space().dim(), envs.action_space().dim());
        let built = agent.borrow();
        if o != built.obs_dim() || a != built.act_dim() {
            return Err(AgentError::Other(format!(
                "the envs have {o} observation and {a} action components, the agent was built for {} and {}",
                built.obs_dim(),
                built.act_dim()
            )));
        }
        if buffer.obs_dim() != o || buffer.act_dim() != a {
            return Err(AgentError::Other(format!(
                "the replay buffer holds {}-d observations and {}-d actions, the envs have {o} and {a}",
                buffer.obs_dim(),
                buffer.act_dim()
            )));
        }
        let n = envs.num_envs();
        envs.set_auto_reset(true);
        let (obs, _) = envs.reset(Some(state.reset_seed))?;
        Ok(Self {
            agent,
            envs,
            buffer,
            config,
            state,
            obs,
            running: RunningEpisodes::new(n),
            batch: Batch::default(),
            last_metrics: None,
            logger: None,
            warn: None,
            q_outside: false,
        })
    }

    /// Sends scalars to `sink` (e.g. a TensorBoard [`crate::run::tensorboard::EventWriter`]).
    pub fn set_logger(&mut self, sink: Option<Box<dyn ScalarSink>>) {
        self.logger = sink;
    }

    /// Sends warnings (e.g. critics whose mean Q left the range the rewards
    /// allow) to `hook` instead of standard error.
    pub fn set_warning_hook(&mut self, hook: Option<WarningHook>) {
        self.warn = hook;
    }

    fn warning(&mut self, message: &str) {
        match self.warn.as_mut() {
            Some(hook) => hook(message),
            None => eprintln!("robocraft: warning: {message}"),
        }
    }

    /// Logs the window's loss scalars, the critics' value range beside
    /// their mean Q, and warns when Q enters or leaves that range.
    fn log_window(&mut self) {
        let step = self.state.env_steps;
        let means = self.state.log_window.means();
        let Some(l) = self.logger.as_mut() else {
            return;
        };
        self.state.log_window.log(l.as_mut(), step);
        let (Some((q, alpha, entropy)), Some(rewards)) = (means, self.state.reward_range) else {
            return;
        };
        let gamma = self.agent.borrow().config().gamma as f64;
        let act_dim = self.agent.borrow().act_dim();
        let Some(range) = soft_value_range(rewards, gamma, alpha, act_dim, entropy) else {
            return;
        };
        l.scalar("train/q_bound_low", step, range.low);
        l.scalar("train/q_bound_high", step, range.high);
        let outside = range.excludes(q);
        if outside != self.q_outside {
            self.q_outside = outside;
            let message = if outside {
                // Below the range is what critics fitted under another α or σ
                // look like (a finetuning of a distilled or imported policy);
                // above it, the early overshoot of a run from scratch.
                let why = if q < range.low {
                    "the critics underestimate. Critics fitted under another α or exploration noise than this run's (a checkpoint finetuned with a set log σ and α, a distilled or imported policy) start like this; `robocraft refit-critics` refits them to the policy (on a 500-step finetuning that did not raise the gain: docs/notebook/finetuning.md)"
                } else {
                    "the critics overestimate. Early in a run, while α falls from its initial value, CrossQ overshoots like this for a few thousand steps (sbx's CrossQ too, see docs/learning_parity.md); if it lasts, lower the learning rate or resume from an earlier checkpoint"
                };
                format!(
                    "at env step {step} the critics' mean Q {q:.2} left [{:.2}, {:.2}], the soft values that rewards in [{:.3}, {:.3}], γ {gamma:.4} and α {alpha:.3} allow: {why}",
                    range.low, range.high, rewards.0, rewards.1
                )
            } else {
                format!(
                    "at env step {step} the critics' mean Q {q:.2} is back in [{:.2}, {:.2}]",
                    range.low, range.high
                )
            };
            self.warning(&message);
        }
    }

    /// The agent.
    pub fn agent(&self) -> &Agent {
        self.agent.borrow()
    }

    /// The agent, mutably.
    pub fn agent_mut(&mut self) -> &mut Agent {
        self.agent.borrow_mut()
    }

    /// The vector env.
    pub fn envs(&self) -> &VectorEnv<E> {
        &self.envs
    }

    /// The vector env, mutably (changes to the envs take effect at once;
    /// call [`Trainer::restart_episodes`] to start fresh episodes).
    pub fn envs_mut(&mut self) -> &mut VectorEnv<E> {
        &mut self.envs
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// The agent, mutably, and the replay buffer at once (to time updates
    /// on the run's own data).
    pub fn agent_and_buffer(&mut self) -> (&mut Agent, &ReplayBuffer) {
        (self.agent.borrow_mut(), &self.buffer)
    }

    /// The replay buffer, mutably (e.g. to clear it between finetuning stages).
    pub fn buffer_mut(&mut self) -> &mut ReplayBuffer {
        &mut self.buffer
    }

    /// The loop settings.
    pub fn config(&self) -> &TrainerConfig {
        &self.config
    }

    /// Counters and generators.
    pub fn state(&self) -> &TrainerState {
        &self.state
    }

    /// Env steps so far.
    pub fn env_steps(&self) -> u64 {
        self.state.env_steps
    }

    /// Metrics of the latest update.
    pub fn last_metrics(&self) -> Option<UpdateMetrics> {
        self.last_metrics
    }

    /// Records a scalar through the logger, if one is set.
    pub fn log_scalar(&mut self, tag: &str, step: u64, value: f64) {
        if let Some(l) = self.logger.as_mut() {
            l.scalar(tag, step, value);
        }
    }

    /// Episodes finished since the last call (and forgets them).
    pub fn take_episodes(&mut self) -> Vec<EpisodeStat> {
        self.running.take()
    }

    /// Gives the parts back (agent, envs, buffer).
    pub fn into_parts(self) -> (A, VectorEnv<E>, ReplayBuffer) {
        (self.agent, self.envs, self.buffer)
    }

    /// Ends the running episodes (they are recorded as cut) and restarts
    /// every env from a fresh seed drawn from the trainer's generator.
    pub fn restart_episodes(&mut self) -> Result<()> {
        self.running.cut_all();
        self.state.reset_seed = self.state.rng.random();
        let (obs, _) = self.envs.reset(Some(self.state.reset_seed))?;
        self.obs = obs;
        Ok(())
    }

    /// The updates that `n_envs` env steps earn at `updates_per_step`, once
    /// `learning_starts` env steps are in the buffer.
    fn learn(&mut self, n_envs: usize) -> Result<()> {
        self.learner_and_envs().0.learn(n_envs)
    }

    /// The learner's parts and the envs, borrowed apart.
    fn learner_and_envs(&mut self) -> (Learner<'_>, &mut VectorEnv<E>) {
        let learner = Learner {
            agent: self.agent.borrow_mut(),
            buffer: &self.buffer,
            config: &self.config,
            state: &mut self.state,
            batch: &mut self.batch,
            last_metrics: &mut self.last_metrics,
        };
        (learner, &mut self.envs)
    }

    /// One overlapped vector step: the envs step `actions` while the agent
    /// makes the updates the step earns, on the buffer as it was before it.
    ///
    /// A learner of several threads keeps them all busy, so the envs step
    /// as tasks of the learner's own pool, beside the update
    /// (`rayon::join`, [`VectorEnv::step_in_pool`]): a thread done with its
    /// envs takes up the update's work, instead of the vector env's workers
    /// competing with the update's threads for the cores. A one-thread
    /// learner leaves the other cores to the vector env's workers
    /// (`step_async`) while this thread learns.
    fn overlapped_step(&mut self, actions: &[f32], n_envs: usize) -> Result<VectorStep> {
        let (mut learner, envs) = self.learner_and_envs();
        let pool = learner.agent.pool().clone();
        if pool.current_num_threads() > 1 {
            let (step, learned) = pool
                .install(|| rayon::join(|| envs.step_in_pool(actions), || learner.learn(n_envs)));
            let step = step?;
            learned?;
            Ok(step)
        } else {
            envs.step_async(actions)?;
            let learned = learner.learn(n_envs);
            let step = envs.step_wait()?;
            learned?;
            Ok(step)
        }
    }

    /// Runs `n` more env steps (rounded up to whole vector steps), calling
    /// `progress` after each vector step.
    pub fn run_steps(&mut self, n: u64, progress: &mut dyn FnMut(&Progress)) -> Result<()> {
        let n_envs = self.envs.num_envs();
        let (o, a) = (self.agent().obs_dim(), self.agent().act_dim());
        let target = self.state.env_steps + n;
        let start = Instant::now();
        let start_steps = self.state.env_steps;
        let mut next_log =
            (self.state.env_steps / self.config.log_every + 1) * self.config.log_every;
        while self.state.env_steps < target {
            let actions = if self.config.random_warmup
                && self.state.env_steps < self.config.learning_starts
            {
                (0..n_envs * a)
                    .map(|_| self.state.rng.random_range(-1.0f32..1.0))
                    .collect()
            } else {
                self.agent
                    .borrow()
                    .act_normalized(&self.obs, n_envs, false, &mut self.state.rng)?
            };
            let env_actions = self.agent().scale_actions(&actions);
            let step = if self.config.overlap {
                // Learning starts one step later than without overlap: the
                // step's updates see the buffer as it was before it.
                self.overlapped_step(&env_actions, n_envs)?
            } else {
                self.envs.step(&env_actions)?
            };
            for i in 0..n_envs {
                let next = step.infos[i]
                    .final_observation
                    .as_deref()
                    .unwrap_or(&step.obs[i * o..(i + 1) * o]);
                self.buffer.push(
                    &self.obs[i * o..(i + 1) * o],
                    &actions[i * a..(i + 1) * a],
                    step.rewards[i] as f32,
                    next,
                    step.terminated[i],
                )?;
                let r = step.rewards[i] as f32 as f64;
                let (lo, hi) = self.state.reward_range.unwrap_or((r, r));
                self.state.reward_range = Some((lo.min(r), hi.max(r)));
                self.running.step(i, step.rewards[i]);
            }
            self.state.env_steps += n_envs as u64;
            for i in 0..n_envs {
                if step.terminated[i] || step.truncated[i] {
                    let info = &step.infos[i];
                    let state = &mut self.state;
                    self.running.finish(
                        i,
                        info.final_info.as_deref().unwrap_or(info),
                        state.env_steps,
                        (&mut state.episodes, &mut state.recent),
                        self.logger.as_mut(),
                    );
                }
            }
            self.obs = step.obs;

            if !self.config.overlap {
                self.learn(n_envs)?;
            }

            let elapsed = start.elapsed().as_secs_f64().max(1e-9);
            let sps = (self.state.env_steps - start_steps) as f64 / elapsed;
            if self.state.env_steps >= next_log {
                next_log =
                    (self.state.env_steps / self.config.log_every + 1) * self.config.log_every;
                self.log_window();
                if let Some(l) = self.logger.as_mut() {
                    l.scalar("time/steps_per_second", self.state.env_steps, sps);
                    l.flush();
                }
            }
            let recent = &self.state.recent;
            progress(&Progress {
                env_steps: self.state.env_steps,
                target,
                episodes: self.state.episodes,
                last_return: recent.back().map(|e| e.ret),
                mean_return: (!recent.is_empty())
                    .then(|| recent.iter().map(|e| e.ret).sum::<f64>() / recent.len() as f64),
                steps_per_second: sps,
                updates: self.agent().n_updates(),
            });
        }
        if let Some(l) = self.logger.as_mut() {
            l.flush();
        }
        Ok(())
    }
}

impl<A: BorrowMut<Agent>> Trainer<robocraft_env::fall_recovery::FallRecoveryEnv, A> {
    /// Replaces every env's robot pool (e.g. with the morphologies of the
    /// co-design loop's priority buffer) and restarts the episodes on it.
    pub fn set_pool(
        &mut self,
        pool: Vec<std::sync::Arc<robocraft_env::CompiledRobot>>,
    ) -> Result<()> {
        if pool.is_empty() {
            return Err(AgentError::Other(
                "set_pool needs at least one robot".into(),
            ));
        }
        self.envs
            .for_each_env(move |_, env| env.set_pool(pool.clone()))?;
        self.restart_episodes()
    }
}
