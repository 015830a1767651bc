//! [`PolicyHandle`]: a snapshot of an agent's actor that acts on batches of
//! observations and can be cloned into evaluation threads while the agent
//! keeps training: a SAC/CrossQ actor (the fused network) or a PPO agent
//! (its observation normaliser and actor, on candle's CPU device).
//!
//! It implements the workspace's one policy trait, [`robocraft_env::Policy`]
//! (deterministic actions, the mode of the policy, unless made
//! [`PolicyHandle::stochastic`]), so it plugs into
//! `robocraft_env::fall_recovery::evaluate_batched`.

use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::algorithm::agent::Agent;
use crate::algorithm::ppo::PpoAgent;
use crate::error::{AgentError, Result};
use crate::nn::mlp::{Mlp, MlpCache};
use crate::nn::squash;

/// The actor a [`PolicyHandle`] acts with.
#[derive(Clone)]
enum Actor {
    /// A SAC/CrossQ actor: the fused network with its tanh-squashed head.
    Fused(Arc<Mlp>),
    /// A PPO agent, which normalises the observations itself and acts in
    /// env units; behind a lock, as sampling moves its generator.
    Ppo(Arc<Mutex<PpoAgent>>),
}

/// A snapshot of an agent's actor (see the module docs).
#[derive(Clone)]
pub struct PolicyHandle {
    actor: Actor,
    obs_dim: usize,
    act_dim: usize,
    low: Arc<[f32]>,
    high: Arc<[f32]>,
    rng: Arc<Mutex<ChaCha8Rng>>,
    deterministic: bool,
}

impl PolicyHandle {
    /// A snapshot of `agent`'s actor; its samples come from a generator seeded `seed`.
    pub fn from_agent(agent: &Agent, seed: u64) -> Self {
        Self {
            actor: Actor::Fused(Arc::new(agent.actor().clone())),
            obs_dim: agent.actor().spec().input,
            act_dim: agent.act_dim(),
            low: agent.action_low().into(),
            high: agent.action_high().into(),
            rng: Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed))),
            deterministic: true,
        }
    }

    /// A policy of a PPO agent (`eval`, `select`, `video` and the Python
    /// package run PPO checkpoints through it). Its samples come from the
    /// agent's own generator.
    pub fn from_ppo(agent: PpoAgent) -> Self {
        Self {
            obs_dim: agent.obs_dim(),
            act_dim: agent.action_low().len(),
            low: agent.action_low().into(),
            high: agent.action_high().into(),
            actor: Actor::Ppo(Arc::new(Mutex::new(agent))),
            rng: Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(0))),
            deterministic: true,
        }
    }

    /// The same policy with its samples drawn from a generator seeded
    /// `seed` (a PPO policy samples from its agent's own generator, which
    /// its checkpoint restores).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.rng = Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed)));
        self
    }

    /// The same snapshot acting with samples of the policy (through
    /// [`robocraft_env::Policy`]) instead of its mode.
    pub fn stochastic(mut self) -> Self {
        self.deterministic = false;
        self
    }

    /// The same snapshot with its SAC/CrossQ actor edited by `edit` (a
    /// copy: the handle it came from keeps its own): what a search over
    /// the actor's weights scores. A PPO policy is an error.
    pub fn with_edited_actor(&self, edit: impl FnOnce(&mut Mlp)) -> Result<Self> {
        let Actor::Fused(actor) = &self.actor else {
            return Err(AgentError::Other(
                "with_edited_actor: a PPO policy's actor is not a fused network".into(),
            ));
        };
        let mut actor = Mlp::clone(actor);
        edit(&mut actor);
        Ok(Self {
            actor: Actor::Fused(Arc::new(actor)),
            ..self.clone()
        })
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Actions in env units for `n` observations (`obs`: n × obs_dim, row
    /// major): the mode of the policy when `deterministic`, else a sample.
    /// One batched forward pass serves all rows; a row's action does not
    /// depend on the other rows.
    pub fn actions(&self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        self.check_obs(obs, n)?;
        match &self.actor {
            Actor::Fused(actor) => {
                let mut a = self.fused_actions(actor, obs, n, deterministic);
                self.scale(&mut a);
                Ok(a)
            }
            Actor::Ppo(agent) => {
                let mut agent = agent.lock().unwrap_or_else(|e| e.into_inner());
                robocraft_env::Policy::act(&mut agent.policy(deterministic), obs, n)
                    .map_err(|e| AgentError::Other(e.to_string()))
            }
        }
    }

    fn check_obs(&self, obs: &[f32], n: usize) -> Result<()> {
        let obs_dim = self.obs_dim;
        if obs.len() != n * obs_dim {
            return Err(AgentError::Shape {
                what: format!("observations for {n} rows"),
                expected: n * obs_dim,
                got: obs.len(),
            });
        }
        Ok(())
    }

    /// Actions in [−1, 1] of the fused actor, before scaling to the env's bounds.
    fn fused_actions(&self, actor: &Mlp, obs: &[f32], n: usize, deterministic: bool) -> Vec<f32> {
        let mut cache = MlpCache::default();
        actor.forward_eval(obs, n, &mut cache, 1);
        let a = self.act_dim;
        let mut actions = vec![0f32; n * a];
        if deterministic {
            squash::deterministic(cache.output(), n, a, &mut actions);
        } else {
            let eps: Vec<f32> = {
                let mut rng = self.rng.lock().unwrap_or_else(|e| e.into_inner());
                (0..n * a)
                    .map(|_| StandardNormal.sample(&mut *rng))
                    .collect()
            };
            let mut lp = vec![0f32; n];
            squash::sample(cache.output(), n, a, &eps, &mut actions, &mut lp);
        }
        actions
    }

    fn scale(&self, normalized: &mut [f32]) {
        let a = self.act_dim;
        for (i, v) in normalized.iter_mut().enumerate() {
            let (lo, hi) = (self.low[i % a], self.high[i % a]);
            *v = lo + 0.5 * (v.clamp(-1.0, 1.0) + 1.0) * (hi - lo);
        }
    }
}

impl robocraft_env::Policy for PolicyHandle {
    fn act(&mut self, obs: &[f32], n: usize) -> robocraft_env::Result<Vec<f32>> {
        self.actions(obs, n, self.deterministic)
            .map_err(|e| robocraft_env::EnvError::Policy(e.to_string()))
    }
}
