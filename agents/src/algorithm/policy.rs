//! [`PolicyHandle`]: a snapshot of an agent's actor that acts on batches of
//! observations and can be cloned into evaluation threads while the agent
//! keeps training.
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
use crate::error::{AgentError, Result};
use crate::nn::mlp::{Mlp, MlpCache};
use crate::nn::squash;

/// A snapshot of an agent's actor (see the module docs).
#[derive(Clone)]
pub struct PolicyHandle {
    actor: Arc<Mlp>,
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
            actor: Arc::new(agent.actor().clone()),
            act_dim: agent.act_dim(),
            low: agent.action_low().into(),
            high: agent.action_high().into(),
            rng: Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed))),
            deterministic: true,
        }
    }

    /// The same snapshot acting with samples of the policy (through
    /// [`robocraft_env::Policy`]) instead of its mode.
    pub fn stochastic(mut self) -> Self {
        self.deterministic = false;
        self
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.actor.spec().input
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
        let mut a = self.act_normalized(obs, n, deterministic)?;
        self.scale(&mut a);
        Ok(a)
    }

    /// The actor network.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// Actions in [−1, 1] before scaling to the env's bounds.
    pub fn act_normalized(&self, obs: &[f32], n: usize, deterministic: bool) -> Result<Vec<f32>> {
        let obs_dim = self.actor.spec().input;
        if obs.len() != n * obs_dim {
            return Err(AgentError::Shape {
                what: format!("observations for {n} rows"),
                expected: n * obs_dim,
                got: obs.len(),
            });
        }
        let mut cache = MlpCache::default();
        self.actor.forward_eval(obs, n, &mut cache, 1);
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
        Ok(actions)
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
