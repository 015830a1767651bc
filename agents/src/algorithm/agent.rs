//! The SAC / CrossQ agent: actor, twin critics, optimisers, entropy
//! coefficient, and one gradient update.
//!
//! # The update
//! Both algorithms minimise, for each critic `k`,
//! `½ E[(Q_k(s, a) − y)²]` with the soft target
//! `y = r + γ (1 − terminated) (min_k Q'_k(s', a') − α log π(a'|s'))`,
//! `a' ~ π(·|s')`, and the actor loss `E[α log π(a|s) − min_k Q_k(s, a)]`
//! with `a ~ π(·|s)` reparameterised ([`crate::nn::squash`]). The entropy
//! coefficient `α = exp(log α)` follows sbx: its loss is
//! `α · (H − H_target)` with `H = −E[log π]`, minimised by Adam on `log α`.
//!
//! * **SAC**: `Q'` are target critics, moved towards the critics by Polyak
//!   averaging (τ) after every update; the actor and α update every
//!   `policy_delay` (1) updates.
//! * **CrossQ**: no target networks; batch renormalisation in every
//!   network; `(s, a)` and `(s', a')` go through each critic in **one**
//!   training-mode forward pass over the concatenated batch (2B rows), so
//!   that the normalisation statistics cover both distributions; `Q'` is
//!   that pass's second half with the gradient stopped. The next actions
//!   come from the actor in evaluation mode; in the actor loss the critics
//!   are in evaluation mode. Adam β1 = 0.5, actor and α every 3 updates.
//!
//! # Speed
//! The forward and backward passes are written out ([`crate::nn::mlp`]) on
//! `gemm`, with every buffer kept across updates. The two critics are
//! independent networks applied to the same input: they run as one batched
//! computation, one critic per rayon thread (each thread running its
//! matrix products single-threaded), which on two cores beats splitting
//! each product across the cores. The actor's evaluation-mode pass on the
//! next observations is split the same way, by rows: one block of the batch
//! per thread ([`Mlp::forward_eval_split`]), bit-identical to one pass.
//! On a policy-delay update the actor's training-mode pass, which needs
//! only the actor and the batch, runs at the start beside that pass, one
//! whole pass per thread ([`Mlp::forward_eval_beside_train`]).
//!
//! # Backends
//! That is the `fused` backend, the default. With `backend = "candle"` the
//! same update runs in candle's tensor ops with autograd on candle's
//! `device` ([`crate::algorithm::candle`]), on the same [`AgentState`]:
//! everything else (acting, imitation, checkpoints) is shared.

use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::candle::{CandleLearner, UpdateInputs};
use crate::algorithm::config::{AgentConfig, Algorithm, Backend};
use crate::algorithm::replay::Batch;
use crate::algorithm::state::{AgentState, CriticTargets, UpdateMetrics};
use crate::algorithm::task::TaskRecord;
use crate::error::{AgentError, Result};
use crate::nn::adam::Adam;
use crate::nn::linalg::resolve_threads;
use crate::nn::mlp::{Mlp, MlpCache, MlpSpec, Mode, SplitEvalCache};
use crate::nn::profile::{self, Phase};
use crate::nn::squash;

mod finetuning;
pub use finetuning::{FinetuneSettings, Finetuning};

/// Multiply-adds of one critic pass below which an update runs on one thread.
const PARALLEL_WORK: usize = 1 << 20;

/// Buffers reused across updates.
#[derive(Default)]
struct Workspace {
    /// Scratch for [`forward_train_keeping_stats`] (the actor's statistics
    /// when frozen, the anchor's always).
    actor_stats: Vec<f32>,
    actor_next: SplitEvalCache,
    actor_train: MlpCache,
    /// Whether `actor_train` already holds this update's training-mode
    /// pass of the actor (run beside the next actions' pass).
    actor_train_ready: bool,
    critic: [MlpCache; 2],
    critic_eval: [MlpCache; 2],
    target: [MlpCache; 2],
    actor_grads: Vec<f32>,
    critic_grads: [Vec<f32>; 2],
    x: Vec<f32>,
    x_next: Vec<f32>,
    eps: Vec<f32>,
    actions: Vec<f32>,
    log_prob: Vec<f32>,
    target_q: Vec<f32>,
    d_q: [Vec<f32>; 2],
    d_x: [Vec<f32>; 2],
    d_actions: Vec<f32>,
    d_raw: Vec<f32>,
    /// The anchor actor's outputs on the actor step's batch.
    anchor: MlpCache,
}

/// The policy a finetuning must stay near: its actor as it was when
/// [`Agent::set_anchor`] was called, and the weight of the penalty.
struct Anchor {
    actor: Mlp,
    weight: f32,
}

/// Where the critic targets' next-state values come from.
#[derive(Clone, Copy)]
enum NextQ {
    /// CrossQ: rows `b..2b` of the critics' own joint pass over (s, a) and (s', a').
    JointPass,
    /// SAC: the Polyak target critics' pass over (s', a').
    TargetNets,
}

/// Which of the workspace's actor passes actions are sampled from.
#[derive(Clone, Copy)]
enum ActorPass {
    /// The eval-mode pass on the next observations (for the critic targets).
    Next,
    /// The train-mode pass on the batch (for the actor loss).
    Train,
}

impl Workspace {
    /// Samples `b` actions (and their log-probabilities) into `actions`,
    /// `log_prob` from the actor outputs of `pass`, keeping the noise in `eps`.
    fn sample_actions(&mut self, rng: &mut ChaCha8Rng, pass: ActorPass, dims: (usize, usize)) {
        let out = match pass {
            ActorPass::Next => self.actor_next.output(),
            ActorPass::Train => self.actor_train.output(),
        };
        sample_actions(
            rng,
            out,
            dims,
            &mut self.eps,
            &mut self.actions,
            &mut self.log_prob,
        );
    }
}

/// What computes the updates (see [`Backend`]).
enum Learner {
    /// The fused passes, with the agent's [`Workspace`].
    Fused,
    /// candle on a device.
    Candle(Box<CandleLearner>),
}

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
    /// Threads of the update in progress (1 for small networks).
    active_threads: usize,
    pool: Arc<rayon::ThreadPool>,
    ws: Workspace,
    /// The task it was trained on, once a training run has said so.
    task: Option<TaskRecord>,
    /// Updates leave the actor (and α) alone: a critic warm-up.
    actor_frozen: bool,
    actor_stats_frozen: bool,
    anchor: Option<Anchor>,
    learner: Learner,
}

/// A training-mode pass of `net` over `rows` rows of `input` that leaves
/// its running statistics as they were (`scratch` holds them meanwhile).
/// The backward pass reads the batch statistics from `cache`, not these.
fn forward_train_keeping_stats(
    net: &mut Mlp,
    (input, rows): (&[f32], usize),
    cache: &mut MlpCache,
    scratch: &mut Vec<f32>,
    threads: usize,
) {
    scratch.clear();
    scratch.extend_from_slice(net.stats());
    net.forward(input, rows, Mode::Train, cache, threads);
    net.stats_mut().copy_from_slice(scratch);
}

/// Runs `f` on both halves of a pair, in parallel when `threads > 1`.
fn par_pair<T: Send, R: Send>(
    threads: usize,
    pair: [T; 2],
    f: impl Fn(usize, T) -> R + Sync,
) -> [R; 2] {
    let [a, b] = pair;
    if threads > 1 {
        let (ra, rb) = rayon::join(|| f(0, a), || f(1, b));
        [ra, rb]
    } else {
        [f(0, a), f(1, b)]
    }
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

fn fill_normal(rng: &mut ChaCha8Rng, out: &mut Vec<f32>, n: usize) {
    out.resize(n, 0.0);
    for v in out.iter_mut() {
        *v = StandardNormal.sample(rng);
    }
}

/// `b` reparameterised samples of the squashed Gaussians whose means and
/// log σ the actor gave (`out`), with fresh noise from `rng` kept in `eps`
/// for the backward pass; the log-probabilities go to `log_prob`.
fn sample_actions(
    rng: &mut ChaCha8Rng,
    out: &[f32],
    (b, a): (usize, usize),
    eps: &mut Vec<f32>,
    actions: &mut Vec<f32>,
    log_prob: &mut Vec<f32>,
) {
    fill_normal(rng, eps, b * a);
    actions.resize(b * a, 0.0);
    log_prob.resize(b, 0.0);
    squash::sample(out, b, a, eps, actions, log_prob);
}

/// The soft Bellman targets r + γ(1 − d)(min(Q₁', Q₂') − α log π(a'|s'))
/// of a batch, from the two critics' values of the next state-action pairs.
fn soft_targets(
    out: &mut [f32],
    (q0, q1): (&[f32], &[f32]),
    batch: &Batch,
    (gamma, alpha): (f32, f32),
    log_prob: &[f32],
) {
    for i in 0..batch.rows {
        let next = q0[i].min(q1[i]) - alpha * log_prob[i];
        out[i] = batch.rewards[i] + gamma * (1.0 - batch.terminated[i]) * next;
    }
}

/// Writes rows `[obs | actions]` into `x` starting at row `at`.
fn concat_rows(
    x: &mut [f32],
    at: usize,
    obs: &[f32],
    actions: &[f32],
    rows: usize,
    o: usize,
    a: usize,
) {
    let w = o + a;
    for r in 0..rows {
        let dst = &mut x[(at + r) * w..(at + r + 1) * w];
        dst[..o].copy_from_slice(&obs[r * o..(r + 1) * o]);
        dst[o..].copy_from_slice(&actions[r * a..(r + 1) * a]);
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
            active_threads: threads,
            pool: Arc::new(pool),
            ws: Workspace::default(),
            task: None,
            actor_frozen: false,
            actor_stats_frozen: false,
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
            self.actor_backward_step(threads);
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
    /// initialisation left (log σ spread over ±4 on the shipped policy),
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
            sample_actions(rng, out, (n, self.act_dim), &mut eps, &mut actions, &mut lp);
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
        if let Learner::Candle(learner) = &mut self.learner {
            let actor_due = !self.actor_frozen
                && self
                    .state
                    .n_updates
                    .is_multiple_of(self.config.policy_delay() as u64);
            let inputs = UpdateInputs {
                config: &self.config,
                act_dim: self.act_dim,
                actor_due,
                actor_stats_frozen: self.actor_stats_frozen,
                anchor: self.anchor.as_mut().map(|a| (&mut a.actor, a.weight)),
                threads: self.threads,
            };
            return learner.update(&mut self.state, batch, inputs);
        }
        Ok(self.fused_update(batch))
    }

    fn fused_update(&mut self, batch: &Batch) -> UpdateMetrics {
        // Small networks finish a pass faster than threads can hand work
        // over: below about a million multiply-adds per critic pass, run on
        // one thread (the results are the same either way).
        let work = batch.rows * self.state.critics[0].macs_per_row();
        self.active_threads = if work < PARALLEL_WORK {
            1
        } else {
            self.threads
        };
        let actor_due = !self.actor_frozen
            && self
                .state
                .n_updates
                .is_multiple_of(self.config.policy_delay() as u64);
        // The actor's training pass depends only on the actor and the
        // batch, not on the critics' step: with two threads it runs at the
        // start, beside the next actions' pass.
        self.next_actions(batch, actor_due && self.active_threads > 1);
        // The targets are taken out for the step, so that it can borrow
        // them beside the critics it trains, and put back Polyak-updated.
        let mut metrics = match std::mem::replace(&mut self.state.targets, CriticTargets::None) {
            CriticTargets::None => self.critic_step_crossq(batch),
            CriticTargets::Polyak(mut targets) => {
                let m = self.critic_step_sac(&targets, batch);
                for (t, c) in targets.iter_mut().zip(&self.state.critics) {
                    t.soft_update_from(c, self.config.tau);
                }
                self.state.targets = CriticTargets::Polyak(targets);
                m
            }
        };
        if actor_due {
            let (actor_loss, entropy, alpha_loss) = self.actor_step(&batch.obs, batch.rows);
            metrics.actor_loss = Some(actor_loss);
            metrics.entropy = Some(entropy);
            metrics.ent_coef_loss = alpha_loss;
        }
        self.state.n_updates += 1;
        metrics
    }

    /// Next actions and their log-probabilities from the actor in eval mode
    /// (into `ws.actions`, `ws.log_prob`); with `with_train_pass`, the
    /// actor's training-mode pass on the batch's observations too, beside
    /// it (into `ws.actor_train`, for the actor step).
    fn next_actions(&mut self, batch: &Batch, with_train_pass: bool) {
        let (b, a) = (batch.rows, self.act_dim);
        let ws = &mut self.ws;
        let actor = &mut self.state.actor;
        if with_train_pass {
            profile::phase(Phase::ActorPasses, || {
                actor.forward_eval_beside_train(
                    (&batch.next_obs, b, &mut ws.actor_next),
                    (&batch.obs, b, &mut ws.actor_train),
                    self.actor_stats_frozen,
                    &mut ws.actor_stats,
                )
            });
            ws.actor_train_ready = true;
        } else {
            profile::phase(Phase::NextActions, || {
                actor.forward_eval_split(
                    &batch.next_obs,
                    b,
                    &mut ws.actor_next,
                    self.active_threads,
                )
            });
        }
        ws.sample_actions(&mut self.state.noise_rng, ActorPass::Next, (b, a));
    }

    /// Gradient of the critic loss for current rows `0..b` of each critic's
    /// output against `ws.target_q`; returns (loss, mean Q).
    fn critic_loss_grads(&mut self, b: usize, total_rows: usize) -> (f32, f32) {
        let ws = &mut self.ws;
        let mut loss = 0.0f32;
        let mut sum_q = 0.0f32;
        for k in 0..2 {
            let q = ws.critic[k].output();
            let d = &mut ws.d_q[k];
            d.clear();
            d.resize(total_rows, 0.0);
            let mut l = 0.0f32;
            for i in 0..b {
                let e = q[i] - ws.target_q[i];
                l += e * e;
                d[i] = e / b as f32;
                sum_q += q[i];
            }
            loss += 0.5 * l / b as f32;
        }
        (loss, sum_q / (2 * b) as f32)
    }

    /// Backward and Adam step of both critics from `ws.d_q`.
    fn critic_backward_step(&mut self) {
        let threads = self.active_threads;
        let inner = if threads > 1 { (threads / 2).max(1) } else { 1 };
        let ws = &mut self.ws;
        let [c0, c1] = &mut self.state.critics;
        let [o0, o1] = &mut self.state.critic_opts;
        let [k0, k1] = &mut ws.critic;
        let [g0, g1] = &mut ws.critic_grads;
        let [d0, d1] = &ws.d_q;
        profile::phase(Phase::CriticBackward, || {
            par_pair(
                threads,
                [(c0, o0, k0, g0, d0), (c1, o1, k1, g1, d1)],
                |_, (c, opt, cache, g, d)| {
                    g.resize(c.num_params(), 0.0);
                    c.backward(cache, d, Some(g), None, inner);
                    opt.step(c.params_mut(), g);
                },
            )
        });
    }

    fn critic_step_crossq(&mut self, batch: &Batch) -> UpdateMetrics {
        let b = batch.rows;
        let (o, a) = (self.obs_dim, self.act_dim);
        let alpha = self.ent_coef();
        // One joint batch: rows 0..b are (s, a), rows b..2b are (s', a').
        let ws = &mut self.ws;
        ws.x.resize(2 * b * (o + a), 0.0);
        concat_rows(&mut ws.x, 0, &batch.obs, &batch.actions, b, o, a);
        concat_rows(&mut ws.x, b, &batch.next_obs, &ws.actions, b, o, a);
        let threads = self.active_threads;
        let inner = if threads > 1 { (threads / 2).max(1) } else { 1 };
        {
            let [c0, c1] = &mut self.state.critics;
            let [k0, k1] = &mut ws.critic;
            let x = &ws.x;
            profile::phase(Phase::CriticForward, || {
                par_pair(threads, [(c0, k0), (c1, k1)], |_, (c, cache)| {
                    c.forward(x, 2 * b, Mode::Train, cache, inner);
                })
            });
        }
        self.finish_critic_step(batch, NextQ::JointPass, alpha)
    }

    fn critic_step_sac(&mut self, targets: &[Mlp; 2], batch: &Batch) -> UpdateMetrics {
        let b = batch.rows;
        let (o, a) = (self.obs_dim, self.act_dim);
        let alpha = self.ent_coef();
        let threads = self.active_threads;
        let inner = if threads > 1 { (threads / 2).max(1) } else { 1 };
        let ws = &mut self.ws;
        ws.x_next.resize(b * (o + a), 0.0);
        concat_rows(&mut ws.x_next, 0, &batch.next_obs, &ws.actions, b, o, a);
        ws.x.resize(b * (o + a), 0.0);
        concat_rows(&mut ws.x, 0, &batch.obs, &batch.actions, b, o, a);
        {
            let [t0, t1] = targets;
            let [tk0, tk1] = &mut ws.target;
            let [c0, c1] = &mut self.state.critics;
            let [k0, k1] = &mut ws.critic;
            let (x, x_next) = (&ws.x, &ws.x_next);
            profile::phase(Phase::CriticForward, || {
                par_pair(
                    threads,
                    [(t0, tk0, c0, k0), (t1, tk1, c1, k1)],
                    |_, (t, tcache, c, cache)| {
                        t.forward_eval(x_next, b, tcache, inner);
                        c.forward(x, b, Mode::Train, cache, inner);
                    },
                )
            });
        }
        self.finish_critic_step(batch, NextQ::TargetNets, alpha)
    }

    /// The soft Bellman targets from `next`'s values, the critic loss
    /// against them on the batch rows of the critics' pass, its gradient
    /// step, and the step's metrics.
    fn finish_critic_step(&mut self, batch: &Batch, next: NextQ, alpha: f32) -> UpdateMetrics {
        let b = batch.rows;
        let ws = &mut self.ws;
        ws.target_q.resize(b, 0.0);
        let (next_q, total_rows) = match next {
            NextQ::JointPass => (
                (&ws.critic[0].output()[b..], &ws.critic[1].output()[b..]),
                2 * b,
            ),
            NextQ::TargetNets => ((ws.target[0].output(), ws.target[1].output()), b),
        };
        let gamma = self.config.gamma;
        soft_targets(
            &mut ws.target_q,
            next_q,
            batch,
            (gamma, alpha),
            &ws.log_prob,
        );
        let (critic_loss, mean_q) = self.critic_loss_grads(b, total_rows);
        self.critic_backward_step();
        UpdateMetrics {
            critic_loss,
            ent_coef: alpha,
            mean_q,
            ..Default::default()
        }
    }

    /// Backpropagates `ws.d_raw` (the gradient of the loss with respect to
    /// the actor's raw outputs) through the actor's last training-mode pass
    /// and takes an Adam step.
    fn actor_backward_step(&mut self, threads: usize) {
        let ws = &mut self.ws;
        let state = &mut self.state;
        profile::phase(Phase::ActorBackward, || {
            ws.actor_grads.resize(state.actor.num_params(), 0.0);
            state.actor.backward(
                &mut ws.actor_train,
                &ws.d_raw,
                Some(&mut ws.actor_grads),
                None,
                threads,
            );
            state
                .actor_opt
                .step_on(state.actor.params_mut(), &ws.actor_grads, threads);
        });
    }

    /// Actor update (and α's); returns (actor loss, entropy, α loss).
    fn actor_step(&mut self, obs: &[f32], b: usize) -> (f32, f32, Option<f32>) {
        let (o, a) = (self.obs_dim, self.act_dim);
        let alpha = self.ent_coef();
        let threads = self.active_threads;
        let inner = if threads > 1 { (threads / 2).max(1) } else { 1 };
        let ws = &mut self.ws;
        let state = &mut self.state;
        profile::phase(Phase::ActorForward, || {
            if std::mem::take(&mut ws.actor_train_ready) {
                // Already run beside the next actions.
            } else if self.actor_stats_frozen {
                forward_train_keeping_stats(
                    &mut state.actor,
                    (obs, b),
                    &mut ws.actor_train,
                    &mut ws.actor_stats,
                    threads,
                );
            } else {
                state
                    .actor
                    .forward(obs, b, Mode::Train, &mut ws.actor_train, threads);
            }
            ws.sample_actions(&mut state.noise_rng, ActorPass::Train, (b, a));
        });
        ws.x.resize(b * (o + a), 0.0);
        concat_rows(&mut ws.x, 0, obs, &ws.actions, b, o, a);
        {
            let [c0, c1] = &self.state.critics;
            let [k0, k1] = &mut ws.critic_eval;
            let x = &ws.x;
            profile::phase(Phase::CriticEvalForward, || {
                par_pair(threads, [(c0, k0), (c1, k1)], |_, (c, cache)| {
                    c.forward_eval(x, b, cache, inner)
                })
            });
        }
        // loss = mean(α log π − min_k Q_k); the min's gradient goes to the smaller critic.
        let mut loss = 0.0f32;
        let mut sum_lp = 0.0f32;
        for k in 0..2 {
            ws.d_q[k].clear();
            ws.d_q[k].resize(b, 0.0);
        }
        {
            let (q0, q1) = (ws.critic_eval[0].output(), ws.critic_eval[1].output());
            for i in 0..b {
                let (qmin, k) = if q0[i] <= q1[i] {
                    (q0[i], 0)
                } else {
                    (q1[i], 1)
                };
                loss += alpha * ws.log_prob[i] - qmin;
                sum_lp += ws.log_prob[i];
                ws.d_q[k][i] = -1.0 / b as f32;
            }
        }
        let entropy = -sum_lp / b as f32;
        {
            let [c0, c1] = &self.state.critics;
            let [k0, k1] = &mut ws.critic_eval;
            let [dx0, dx1] = &mut ws.d_x;
            let [d0, d1] = &ws.d_q;
            profile::phase(Phase::CriticEvalBackward, || {
                par_pair(
                    threads,
                    [(c0, k0, dx0, d0), (c1, k1, dx1, d1)],
                    |_, (c, cache, dx, d)| {
                        dx.resize(b * (o + a), 0.0);
                        c.backward(cache, d, None, Some(dx), inner);
                    },
                )
            });
        }
        ws.d_actions.resize(b * a, 0.0);
        for i in 0..b {
            for j in 0..a {
                let at = i * (o + a) + o + j;
                ws.d_actions[i * a + j] = ws.d_x[0][at] + ws.d_x[1][at];
            }
        }
        ws.d_raw.resize(b * 2 * a, 0.0);
        squash::backward(
            ws.actor_train.output(),
            &ws.eps,
            b,
            a,
            &ws.d_actions,
            alpha / b as f32,
            &mut ws.d_raw,
        );
        let loss = loss + self.anchor_gradient(obs, b, threads);
        self.actor_backward_step(threads);

        let alpha_loss = self.config.learn_ent_coef.then(|| {
            let (loss, grad) = self.config.ent_coef_loss_and_grad(alpha, entropy, a);
            self.state
                .alpha_opt
                .step(std::slice::from_mut(&mut self.state.log_alpha), &[grad]);
            loss
        });
        (loss / b as f32, entropy, alpha_loss)
    }

    /// Adds the anchor's penalty gradient to the actor-output gradient of
    /// the batch `obs` (the train-mode pass in the workspace) and returns
    /// the penalty summed over the batch (0 without an anchor).
    fn anchor_gradient(&mut self, obs: &[f32], b: usize, threads: usize) -> f32 {
        let Some(anchor) = &mut self.anchor else {
            return 0.0;
        };
        let a = self.act_dim;
        let ws = &mut self.ws;
        // The anchor's training-mode pass on the same batch, so that the
        // penalty compares like with like and is 0 before the first step.
        forward_train_keeping_stats(
            &mut anchor.actor,
            (obs, b),
            &mut ws.anchor,
            &mut ws.actor_stats,
            threads,
        );
        let (now, then) = (ws.actor_train.output(), ws.anchor.output());
        let mut penalty = 0.0f32;
        for i in 0..b {
            for j in i * 2 * a..i * 2 * a + a {
                let d = now[j] - then[j];
                penalty += anchor.weight * d * d;
                ws.d_raw[j] += 2.0 * anchor.weight * d / b as f32;
            }
        }
        penalty
    }
}
