//! The replay buffer: a ring of transitions in flat `f32` arrays.
//!
//! It holds up to `capacity` transitions `(s, a, r, s', terminated)`; once
//! full, each new transition overwrites the oldest. Actions are stored as
//! the policy emits them, in [−1, 1]. Only `terminated` stops bootstrapping:
//! a truncated episode (time limit) stores `terminated = 0` and its real
//! final observation as `s'`. Minibatches are drawn uniformly with
//! replacement, as SB3 does.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};

/// A minibatch, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Rows.
    pub rows: usize,
    /// Observations (rows × obs_dim).
    pub obs: Vec<f32>,
    /// Actions in [−1, 1] (rows × act_dim).
    pub actions: Vec<f32>,
    /// Rewards (rows).
    pub rewards: Vec<f32>,
    /// Next observations (rows × obs_dim).
    pub next_obs: Vec<f32>,
    /// 1 where the episode terminated at this transition, else 0 (rows).
    pub terminated: Vec<f32>,
}

/// The ring buffer (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
    pos: usize,
    len: usize,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(AgentError::setting("buffer_size", 0, "must be at least 1"));
        }
        Ok(Self {
            capacity,
            obs_dim,
            act_dim,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            rewards: vec![0.0; capacity],
            terminated: vec![0.0; capacity],
            pos: 0,
            len: 0,
        })
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Index the next transition is written to.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Forgets every transition.
    pub fn clear(&mut self) {
        self.pos = 0;
        self.len = 0;
    }

    /// A full buffer of `capacity` transitions of uniform noise in [−1, 1]
    /// (terminated with probability `p_terminated`), seeded: data for
    /// timing or comparing updates where what the data means does not matter.
    pub fn uniform_noise(
        capacity: usize,
        (obs_dim, act_dim): (usize, usize),
        p_terminated: f64,
        seed: u64,
    ) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut buf = Self::new(capacity, obs_dim, act_dim)?;
        fn noise(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
            (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
        }
        for _ in 0..capacity {
            let ob = noise(&mut rng, obs_dim);
            let nb = noise(&mut rng, obs_dim);
            let ac = noise(&mut rng, act_dim);
            let r = rng.random_range(-1.0..1.0);
            let done = rng.random_bool(p_terminated);
            buf.push(&ob, &ac, r, &nb, done)?;
        }
        Ok(buf)
    }

    /// Adds one transition.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        let (o, a) = (self.obs_dim, self.act_dim);
        for (what, got, expected) in [
            ("observation", obs.len(), o),
            ("next observation", next_obs.len(), o),
            ("action", action.len(), a),
        ] {
            if got != expected {
                return Err(AgentError::Shape {
                    what: format!("replay buffer {what}"),
                    expected,
                    got,
                });
            }
        }
        let i = self.pos;
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward;
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// Draws `rows` transitions uniformly with replacement into `out`.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample<R: Rng + ?Sized>(&self, rows: usize, rng: &mut R, out: &mut Batch) {
        assert!(self.len > 0, "sampling from an empty replay buffer");
        let (o, a) = (self.obs_dim, self.act_dim);
        out.rows = rows;
        out.obs.resize(rows * o, 0.0);
        out.next_obs.resize(rows * o, 0.0);
        out.actions.resize(rows * a, 0.0);
        out.rewards.resize(rows, 0.0);
        out.terminated.resize(rows, 0.0);
        for r in 0..rows {
            let i = rng.random_range(0..self.len);
            out.obs[r * o..(r + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.next_obs[r * o..(r + 1) * o].copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.actions[r * a..(r + 1) * a].copy_from_slice(&self.actions[i * a..(i + 1) * a]);
            out.rewards[r] = self.rewards[i];
            out.terminated[r] = self.terminated[i];
        }
    }

    /// The stored arrays, filled part only, in the order
    /// `obs, next_obs, actions, rewards, terminated` (checkpoints).
    pub fn arrays(&self) -> [(&'static str, &[f32], usize); 5] {
        let n = self.len;
        [
            ("obs", &self.obs[..n * self.obs_dim], self.obs_dim),
            ("next_obs", &self.next_obs[..n * self.obs_dim], self.obs_dim),
            ("actions", &self.actions[..n * self.act_dim], self.act_dim),
            ("rewards", &self.rewards[..n], 1),
            ("terminated", &self.terminated[..n], 1),
        ]
    }

    /// Rebuilds a buffer from saved arrays (see [`ReplayBuffer::arrays`]).
    pub fn from_arrays(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        pos: usize,
        arrays: [Vec<f32>; 5],
    ) -> Result<Self> {
        let mut b = Self::new(capacity, obs_dim, act_dim)?;
        let [obs, next_obs, actions, rewards, terminated] = arrays;
        let n = rewards.len();
        if n > capacity
            || obs.len() != n * obs_dim
            || next_obs.len() != n * obs_dim
            || actions.len() != n * act_dim
            || terminated.len() != n
            || (n < capacity && pos != n)
            || pos >= capacity
        {
            return Err(AgentError::Other(format!(
                "replay buffer arrays do not fit together: {n} rewards, {} obs, {} next_obs, {} actions, {} flags, \
                 position {pos}, capacity {capacity}, obs_dim {obs_dim}, act_dim {act_dim}",
                obs.len(),
                next_obs.len(),
                actions.len(),
                terminated.len()
            )));
        }
        b.obs[..obs.len()].copy_from_slice(&obs);
        b.next_obs[..next_obs.len()].copy_from_slice(&next_obs);
        b.actions[..actions.len()].copy_from_slice(&actions);
        b.rewards[..n].copy_from_slice(&rewards);
        b.terminated[..n].copy_from_slice(&terminated);
        b.len = n;
        b.pos = pos;
        Ok(b)
    }
}
