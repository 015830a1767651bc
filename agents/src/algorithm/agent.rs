//! The SAC / CrossQ agent: actor, twin critics, optimisers, entropy
//! coefficient; acting, imitation, finetuning settings, and one gradient
//! update on either backend.
//!
//! # The update
//! [`Agent::update`] checks the batch and hands it to the backend
//! ([`Backend`]) with what the update needs ([`UpdateInputs`]): the
//! `fused` one (the default, hand-written CPU passes,
//! [`crate::algorithm::fused`], where the losses are written out with their
//! equations) or `candle` (candle's tensor ops with autograd on candle's
//! `device`, [`crate::algorithm::candle`]). Both update the one
//! [`AgentState`]: everything else (acting, imitation, checkpoints) is
//! shared.

use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::algorithm::candle::CandleLearner;
use crate::algorithm::config::{AgentConfig, Algorithm, Backend};
use crate::algorithm::fused::{self, buffers::Workspace, passes};
use crate::algorithm::replay::Batch;
use crate::algorithm::state::{AgentState, CriticTargets, UpdateInputs, UpdateMetrics};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::nn::adam::Adam;
use crate::nn::linalg::resolve_threads;
use crate::nn::mlp::{Mlp, MlpCache, MlpSpec, Mode};
use crate::nn::squash;

mod finetuning;
pub use finetuning::{FinetuneSettings, Finetuning};

/// The policy a finetuning must stay near: its actor as it was when
/// [`Agent::set_anchor`] was called, and the weight of the penalty.
struct Anchor {
    actor: Mlp,
    weight: f32,
}

/// What computes the updates (see [`Backend`]).
enum Learner {
    /// The fused passes ([`fused::update`]), in the agent's [`Workspace`].
    Fused,
    /// candle on a device.
    Candle(Box<CandleLearner>),
}

/// What an agent has learned, copied by [`Agent::snapshot`].
#[derive(Clone, Debug)]
pub struct AgentSnapshot(AgentState);

/// A SAC or CrossQ agent (see the module docs).
pub struct Agent {
    config: AgentConfig,
    obs_dim: usize,
    act_dim: usize,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
    state: AgentState,
    act_rng: Mutex<ChaCha8Rng>,
    threads: usize,
    pool: Arc<rayon::ThreadPool>,
    /// The fused update's buffers (imitation's too, on either backend).
    ws: Workspace,
    /// The task it was trained on, once a training run has said so.
    task: Option<TaskRecord>,
    /// Updates leave the actor (and α) alone: a critic warm-up.
    actor_frozen: bool,
    actor_stats_frozen: bool,
    critic_stats_frozen: bool,
    anchor: Option<Anchor>,
    learner: Learner,
}

/// The first of `(what, length, expected length)` whose length is off, as an error.
fn check_lengths(items: &[(&str, usize, usize)]) -> Result<()> {
    match items.iter().find(|(_, got, expected)| got != expected) {
        Some(&(what, got, expected)) => Err(AgentError::Shape {
            what: what.into(),
            expected,
            got,
        }),
        None => Ok(()),
    }
}

impl Agent {
    /// A fresh agent for observations of `obs_dim` components and actions
    /// bounded by `action_low`, `action_high` (finite), weights drawn from
    /// `config.seed`.
    pub fn new(
        config: AgentConfig,
        obs_dim: usize,
        action_low: Vec<f32>,
        action_high: Vec<f32>,
    ) -> Result<Self> {
        config.validate("agent")?;
        let act_dim = action_low.len();
        if obs_dim == 0 || act_dim == 0 {
            return Err(AgentError::Other(format!(
                "an agent needs at least one observation and one action component (got {obs_dim} and {act_dim})"
            )));
        }
        if action_high.len() != act_dim
            || action_low
                .iter()
                .zip(&action_high)
                .any(|(l, h)| !(l.is_finite() && h.is_finite() && l < h))
        {
            return Err(AgentError::Other(format!(
                "the action space must be a bounded box with low < high in every component (low {action_low:?}, high {action_high:?})"
            )));
        }
        let mut init_rng = ChaCha8Rng::seed_from_u64(config.seed);
        let bn = config.batch_norm();
        let actor = Mlp::new(
            MlpSpec {
                input: obs_dim,
                hidden: config.actor_hidden.clone(),
                output: 2 * act_dim,
                batch_norm: bn,
            },
            config.brn.clone(),
            &mut init_rng,
        );
        let critic_spec = MlpSpec {
            input: obs_dim + act_dim,
            hidden: config.critic_hidden.clone(),
            output: 1,
            batch_norm: bn,
        };
        let critics = [
            Mlp::new(critic_spec.clone(), config.brn.clone(), &mut init_rng),
            Mlp::new(critic_spec, config.brn.clone(), &mut init_rng),
        ];
        let targets = match config.algorithm {
            Algorithm::Sac => CriticTargets::Polyak(Box::new(critics.clone())),
            Algorithm::CrossQ => CriticTargets::None,
        };
        let adam = config.adam();
        let learner = match config.backend {
            Backend::Fused => Learner::Fused,
            Backend::Candle => Learner::Candle(Box::new(CandleLearner::new(
                config.device.device("agent.device")?,
            ))),
        };
        let threads = resolve_threads(config.threads);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("robocraft-learner-{i}"))
            .build()
            .map_err(|e| {
                AgentError::Other(format!("starting the learner's {threads} threads: {e}"))
            })?;
        Ok(Self {
            state: AgentState {
                actor_opt: Adam::new(adam, actor.num_params()),
                critic_opts: [
                    Adam::new(adam, critics[0].num_params()),
                    Adam::new(adam, critics[1].num_params()),
                ],
                log_alpha: config.ent_coef_init.ln(),
                alpha_opt: Adam::new(config.alpha_adam(), 1),
                n_updates: 0,
                noise_rng: ChaCha8Rng::seed_from_u64(config.seed ^ 0x6e6f_6973_6521),
                actor,
                critics,
                targets,
            },
            act_rng: Mutex::new(ChaCha8Rng::seed_from_u64(config.seed ^ 0x6163_7421)),
            obs_dim,
            act_dim,
            action_low,
            action_high,
            config,
            threads,
            pool: Arc::new(pool),
            ws: Workspace::default(),
            task: None,
            actor_frozen: false,
            actor_stats_frozen: false,
            critic_stats_frozen: false,
            anchor: None,
            learner,
        })
    }

    /// The task settings it was trained under (recorded in checkpoints).
    pub fn task(&self) -> Option<&TaskRecord> {
        self.task.as_ref()
    }

    /// Records the task settings it is trained under.
    pub fn set_task(&mut self, task: Option<TaskRecord>) {
        self.task = task;
    }

    /// Freezes (or thaws) the actor: while frozen, [`Agent::update`] trains
    /// the critics only, so that critics new to an actor (a distilled or
    /// imported one) learn its values before it learns from them.
    pub fn set_actor_frozen(&mut self, frozen: bool) {
        self.actor_frozen = frozen;
    }

    /// Freezes (or thaws) the actor's batch-renormalisation running
    /// statistics: the actor still trains, on batch statistics, but the
    /// statistics it acts with stay those of its pretraining data. A
    /// multi-design policy finetuned on one design's transitions otherwise
    /// swaps its input normalisation for that design's within a few hundred
    /// updates (momentum 0.99), which alone wrecks it: measured on bez1, a
    /// guard score of 27.2 fell to 3.7 after 400 updates at learning rate 0.
    pub fn set_actor_stats_frozen(&mut self, frozen: bool) {
        self.actor_stats_frozen = frozen;
    }

    /// Freezes (or thaws) the critics' batch-renormalisation running
    /// statistics, as [`Agent::set_actor_stats_frozen`] does the actor's:
    /// the critics still train, but the statistics the actor's step
    /// evaluates them with stay those of their pretraining data.
    pub fn set_critic_stats_frozen(&mut self, frozen: bool) {
        self.critic_stats_frozen = frozen;
    }

    /// Whether the critics' running statistics are frozen.
    pub fn critic_stats_frozen(&self) -> bool {
        self.critic_stats_frozen
    }

    /// Whether the actor's running statistics are frozen.
    pub fn actor_stats_frozen(&self) -> bool {
        self.actor_stats_frozen
    }

    /// Whether the actor is frozen (see [`Agent::set_actor_frozen`]).
    pub fn actor_frozen(&self) -> bool {
        self.actor_frozen
    }

    /// One step of behaviour cloning: moves the deterministic actions
    /// `tanh(μ)` of the `b` observations `obs` towards `targets` (b × A, in
    /// [−1, 1]) by Adam on the mean squared error (summed over the action
    /// components, averaged over rows), with the actor's batch statistics
    /// in training mode. Returns the loss before the step.
    pub fn imitate(&mut self, obs: &[f32], targets: &[f32], b: usize) -> Result<f32> {
        let (o, a) = (self.obs_dim, self.act_dim);
        check_lengths(&[
            ("imitation observations", obs.len(), b * o),
            ("imitation targets", targets.len(), b * a),
        ])?;
        if b == 0 {
            return Err(AgentError::Other(
                "an imitation step needs at least one row".into(),
            ));
        }
        let threads = self.threads;
        let pool = self.pool.clone();
        let loss = pool.install(|| {
            let ws = &mut self.ws;
            self.state
                .actor
                .forward(obs, b, Mode::Train, &mut ws.actor_train, threads);
            let raw = ws.actor_train.output();
            ws.d_raw.clear();
            ws.d_raw.resize(b * 2 * a, 0.0);
            let mut loss = 0.0f32;
            for r in 0..b {
                for j in 0..a {
                    let t = raw[r * 2 * a + j].tanh();
                    let err = t - targets[r * a + j];
                    loss += err * err;
                    // d/dμ of (tanh μ − y)² / b; the log σ half gets no gradient.
                    ws.d_raw[r * 2 * a + j] = 2.0 * err * (1.0 - t * t) / b as f32;
                }
            }
            passes::actor_backward_step(
                (&mut self.state.actor, &mut self.state.actor_opt),
                &mut ws.actor_train,
                (&ws.d_raw, &mut ws.actor_grads),
                threads,
            );
            loss / b as f32
        });
        if !loss.is_finite() {
            return Err(AgentError::Other(format!(
                "imitation diverged: loss {loss} (lower the learning rate)"
            )));
        }
        Ok(loss)
    }

    /// The settings.
    pub fn config(&self) -> &AgentConfig {
        &self.config
    }

    /// Sets the learning rate of every optimiser (actor, critics, α),
    /// keeping their moments: a later curriculum stage may train slower.
    pub fn set_lr(&mut self, lr: f32) {
        self.config.lr = lr;
        for opt in std::iter::once(&mut self.state.actor_opt)
            .chain(self.state.critic_opts.iter_mut())
            .chain(std::iter::once(&mut self.state.alpha_opt))
        {
            opt.config.lr = lr;
        }
    }

    /// Sets the actor's learning rate and the critics' (the entropy
    /// coefficient's follows the critics'), keeping the moments: finetuning a
    /// pretrained policy moves its actor slower than its critics.
    pub fn set_learning_rates(&mut self, actor_lr: f32, critic_lr: f32) {
        self.set_lr(critic_lr);
        self.state.actor_opt.config.lr = actor_lr;
    }

    /// The actor's Adam learning rate.
    pub fn actor_lr(&self) -> f32 {
        self.state.actor_opt.config.lr
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Lower action bounds (env units).
    pub fn action_low(&self) -> &[f32] {
        &self.action_low
    }

    /// Upper action bounds (env units).
    pub fn action_high(&self) -> &[f32] {
        &self.action_high
    }

    /// The actor network.
    pub fn actor(&self) -> &Mlp {
        &self.state.actor
    }

    /// The actor, mutably: for writing an actor's weights from elsewhere
    /// (an imported ONNX policy).
    pub fn actor_mut(&mut self) -> &mut Mlp {
        &mut self.state.actor
    }

    /// The two critics.
    pub fn critics(&self) -> &[Mlp; 2] {
        &self.state.critics
    }

    /// The target critics (SAC; none for CrossQ).
    pub fn targets(&self) -> Option<&[Mlp; 2]> {
        self.state.targets.networks()
    }

    /// Current entropy coefficient α.
    pub fn ent_coef(&self) -> f32 {
        self.state.log_alpha.exp()
    }

    /// Sets the entropy coefficient α (its optimiser's moments kept).
    pub fn set_ent_coef(&mut self, alpha: f32) {
        self.state.log_alpha = alpha.ln();
    }

    /// Makes the policy's exploration noise state-independent: the actor's
    /// log-std outputs become `log_std` for every observation (the head's
    /// log-std weights zeroed, their biases set), its means untouched. A
    /// distilled student learned its means only, so its σ is whatever its
    /// initialisation left (log σ spread over ±4 on `assets/policy_distilled`),
    /// and its stochastic actions lose most of what the deterministic ones
    /// can do; finetuning starts from a known noise instead.
    pub fn set_log_std(&mut self, log_std: f32) {
        let a = self.act_dim;
        let actor = &mut self.state.actor;
        let out = actor.spec().output;
        if let Some(w) = actor.param_mut("head.weight") {
            for row in w.chunks_mut(out) {
                row[a..].fill(0.0);
            }
        }
        if let Some(b) = actor.param_mut("head.bias") {
            b[a..].fill(log_std);
        }
    }

    /// Anchors the actor to its present means: from now on each actor
    /// update also minimises `weight · mean over the batch of ‖μ(s) − μ_a(s)‖²`,
    /// with μ the pre-squash means and μ_a those of the actor as it is now
    /// (its log σ is free). A finetuning of a good policy on little data
    /// then moves it only where the critics' gradient outweighs the
    /// penalty, as the behaviour-cloning term of TD3+BC does. `None` (or a
    /// weight of 0) removes the anchor. It is not saved in checkpoints.
    pub fn set_anchor(&mut self, weight: Option<f32>) {
        self.anchor = weight.filter(|w| *w > 0.0).map(|weight| Anchor {
            actor: self.state.actor.clone(),
            weight,
        });
    }

    /// Gradient updates done.
    pub fn n_updates(&self) -> u64 {
        self.state.n_updates
    }

    /// Gradients computed by the latest update (diagnostics and tests): the
    /// actor's (from the latest update that stepped the actor) and each
    /// critic's, in the layout of the networks' parameters.
    pub fn last_gradients(&self) -> (&[f32], [&[f32]; 2]) {
        if let Learner::Candle(c) = &self.learner {
            return c.last_gradients();
        }
        (
            &self.ws.actor_grads,
            [&self.ws.critic_grads[0], &self.ws.critic_grads[1]],
        )
    }

    /// Threads of the update.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The thread pool the updates run on.
    pub(crate) fn pool(&self) -> &Arc<rayon::ThreadPool> {
        &self.pool
    }

    /// A copy of everything it has learned (networks, optimisers, α, the
    /// update count and the updates' noise stream), for
    /// [`Agent::restore_snapshot`]: keeping the best of a finetuning's
    /// checkpoints without a round trip to disk.
    pub fn snapshot(&self) -> AgentSnapshot {
        AgentSnapshot(self.state.clone())
    }

    /// Puts back what [`Agent::snapshot`] copied, as loading that
    /// checkpoint would (settings, training modes and the acting stream
    /// stay the agent's own).
    pub fn restore_snapshot(&mut self, snapshot: &AgentSnapshot) -> Result<()> {
        let same = |a: &Mlp, b: &Mlp| a.spec() == b.spec();
        let s = &snapshot.0;
        if !(same(&s.actor, &self.state.actor)
            && same(&s.critics[0], &self.state.critics[0])
            && same(&s.critics[1], &self.state.critics[1]))
        {
            return Err(AgentError::Other(
                "restore_snapshot: the snapshot is of an agent with other networks".into(),
            ));
        }
        self.state = s.clone();
        Ok(())
    }

    /// What it has learned, for checkpoint saving.
    pub(crate) fn state(&self) -> &AgentState {
        &self.state
    }

    /// What it has learned, mutably, for checkpoint loading and averaging.
    pub(crate) fn state_mut(&mut self) -> &mut AgentState {
        &mut self.state
    }

    /// The generator of its sampled actions (saved with the state so that
    /// a resumed run samples the same actions).
    pub(crate) fn act_rng(&self) -> ChaCha8Rng {
        self.act_rng
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Replaces the generator of its sampled actions (checkpoint loading).
    pub(crate) fn set_act_rng(&mut self, rng: ChaCha8Rng) {
        *self.act_rng.get_mut().unwrap_or_else(|e| e.into_inner()) = rng;
    }

    /// Policy actions in [−1, 1] for `n` observations (`obs`: n × obs_dim):
    /// `tanh(μ)` when `deterministic`, else a sample drawn with `rng`.
    pub fn act_normalized(
        &self,
        obs: &[f32],
        n: usize,
        deterministic: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f32>> {
        if obs.len() != n * self.obs_dim {
            return Err(AgentError::Shape {
                what: format!("observations for {n} rows"),
                expected: n * self.obs_dim,
                got: obs.len(),
            });
        }
        let mut cache = MlpCache::default();
        self.state.actor.forward_eval(obs, n, &mut cache, 1);
        let mut actions = vec![0f32; n * self.act_dim];
        if deterministic {
            squash::deterministic(cache.output(), n, self.act_dim, &mut actions);
        } else {
            let (mut eps, mut lp) = (Vec::new(), Vec::new());
            let out = cache.output();
            let sampled = (&mut actions, &mut lp);
            fused::sample_actions(rng, out, (n, self.act_dim), &mut eps, sampled);
        }
        Ok(actions)
    }

    /// Maps actions from [−1, 1] to the env's bounds.
    pub fn scale_actions(&self, normalized: &[f32]) -> Vec<f32> {
        normalized
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let j = i % self.act_dim;
                let (lo, hi) = (self.action_low[j], self.action_high[j]);
                lo + 0.5 * (a.clamp(-1.0, 1.0) + 1.0) * (hi - lo)
            })
            .collect()
    }

    /// Actions in env units, using the agent's own acting generator for samples.
    pub fn act(&self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        let mut rng = self.act_rng.lock().unwrap_or_else(|e| e.into_inner());
        let a = self.act_normalized(obs, n, deterministic, &mut rng)?;
        Ok(self.scale_actions(&a))
    }

    /// One gradient update on `batch` (see the module docs).
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateMetrics> {
        let b = batch.rows;
        let (o, a) = (self.obs_dim, self.act_dim);
        check_lengths(&[
            ("batch observations", batch.obs.len(), b * o),
            ("batch next observations", batch.next_obs.len(), b * o),
            ("batch actions", batch.actions.len(), b * a),
            ("batch rewards", batch.rewards.len(), b),
            ("batch terminated flags", batch.terminated.len(), b),
        ])?;
        if b == 0 {
            return Err(AgentError::Other(
                "an update needs a batch of at least one row".into(),
            ));
        }
        let pool = self.pool.clone();
        let m = pool.install(|| self.update_inner(batch))?;
        if !(m.critic_loss.is_finite() && m.actor_loss.is_none_or(f32::is_finite)) {
            return Err(AgentError::Other(format!(
                "training diverged at update {}: critic loss {}, actor loss {:?} (lower the learning rate, or resume from an earlier checkpoint)",
                self.state.n_updates, m.critic_loss, m.actor_loss
            )));
        }
        Ok(m)
    }

    /// The backend in use.
    pub fn backend(&self) -> Backend {
        match self.learner {
            Learner::Fused => Backend::Fused,
            Learner::Candle(_) => Backend::Candle,
        }
    }

    fn update_inner(&mut self, batch: &Batch) -> Result<UpdateMetrics> {
        let actor_due = !self.actor_frozen
            && self
                .state
                .n_updates
                .is_multiple_of(self.config.policy_delay() as u64);
        let anchor = self.anchor.as_mut().map(|a| (&mut a.actor, a.weight));
        let inputs = UpdateInputs {
            config: &self.config,
            act_dim: self.act_dim,
            actor_due,
            actor_stats_frozen: self.actor_stats_frozen,
            critic_stats_frozen: self.critic_stats_frozen,
            anchor,
            threads: self.threads,
        };
        match &mut self.learner {
            Learner::Fused => Ok(fused::update(&mut self.state, &mut self.ws, batch, inputs)),
            Learner::Candle(learner) => learner.update(&mut self.state, batch, inputs),
        }
    }
}
