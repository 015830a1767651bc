//! A task whose soft action value is known in closed form, to check that
//! a learner's critics converge to the right number.
//!
//! Every step pays the same reward `r` whatever the action, the episode
//! terminates with probability `p` at each step, and it is truncated (a
//! time limit, which must not stop bootstrapping) after `max_steps` steps.
//! The observation is noise, uniform in `[−1, 1]`, so nothing in it tells
//! the time. For a policy π of constant entropy `H` and an entropy
//! coefficient α, the soft action value of SAC and CrossQ,
//! `Q(s, a) = r + γ (1 − p) E[Q(s', a') − α log π(a'|s')]`, is the same
//! everywhere:
//!
//! ```text
//! Q = (r + γ (1 − p) α H) / (1 − γ (1 − p))          (see `KnownValue::soft_q`)
//! ```
//!
//! A learner that bootstraps through truncations as if they were
//! terminations learns less; one that drops the entropy bonus, mis-scales
//! rewards or runs away learns something else.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::core::{Env, Info, Step};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;

/// Settings of [`KnownValue`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KnownValueConfig {
    /// The reward of every step.
    pub reward: f64,
    /// Probability that a step terminates the episode.
    pub p_terminate: f64,
    /// Steps after which an episode is truncated.
    pub max_steps: usize,
    /// Width of the (noise) observation.
    pub obs_dim: usize,
    /// Width of the action, in `[−1, 1]` each.
    pub act_dim: usize,
}

impl Default for KnownValueConfig {
    fn default() -> Self {
        Self {
            reward: 1.0,
            p_terminate: 0.1,
            max_steps: 20,
            obs_dim: 3,
            act_dim: 1,
        }
    }
}

/// The known-value task (see the module docs).
pub struct KnownValue {
    config: KnownValueConfig,
    rng: ChaCha8Rng,
    steps: usize,
    started: bool,
    observation_space: BoxSpace,
    action_space: BoxSpace,
}

impl KnownValue {
    /// The task with the given settings.
    pub fn new(config: KnownValueConfig) -> Result<Self> {
        let bad = |name: &str, value: String, allowed: &str| {
            Err(EnvError::InvalidSetting {
                name: name.into(),
                value,
                allowed: allowed.into(),
            })
        };
        if !config.reward.is_finite() {
            return bad("reward", config.reward.to_string(), "must be finite");
        }
        if !(0.0..=1.0).contains(&config.p_terminate) {
            return bad(
                "p_terminate",
                config.p_terminate.to_string(),
                "must be in [0, 1]",
            );
        }
        for (name, v) in [
            ("max_steps", config.max_steps),
            ("obs_dim", config.obs_dim),
            ("act_dim", config.act_dim),
        ] {
            if v == 0 || v > 1 << 20 {
                return bad(name, v.to_string(), "must be in 1..=1048576");
            }
        }
        Ok(Self {
            observation_space: BoxSpace::uniform(config.obs_dim, -1.0, 1.0),
            action_space: BoxSpace::uniform(config.act_dim, -1.0, 1.0),
            rng: ChaCha8Rng::seed_from_u64(0),
            steps: 0,
            started: false,
            config,
        })
    }

    /// The soft action value `(r + γ(1 − p) α H) / (1 − γ(1 − p))` of a
    /// policy of entropy `entropy` under entropy coefficient `alpha`.
    pub fn soft_q(&self, gamma: f64, alpha: f64, entropy: f64) -> f64 {
        let c = self.config.reward;
        let keep = gamma * (1.0 - self.config.p_terminate);
        (c + keep * alpha * entropy) / (1.0 - keep)
    }

    fn noise(&mut self) -> Vec<f32> {
        (0..self.config.obs_dim)
            .map(|_| self.rng.random_range(-1.0f32..=1.0))
            .collect()
    }
}

impl Env for KnownValue {
    type Options = ();

    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>, _options: Option<&()>) -> Result<(Vec<f32>, Info)> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.steps = 0;
        self.started = true;
        Ok((self.noise(), Info::default()))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step> {
        self.action_space.validate_action(action)?;
        if !self.started {
            return Err(EnvError::State(
                "step called before reset, or after the episode ended".into(),
            ));
        }
        self.steps += 1;
        let terminated = self.rng.random_bool(self.config.p_terminate);
        let truncated = !terminated && self.steps >= self.config.max_steps;
        self.started = !(terminated || truncated);
        Ok(Step {
            obs: self.noise(),
            reward: self.config.reward,
            terminated,
            truncated,
            info: Info::default(),
        })
    }
}
