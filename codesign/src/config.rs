//! Settings of a co-design run, with the paper's preset and a small `quick`
//! one. A config file (TOML) overrides any subset of the preset's values.

use std::path::{Path, PathBuf};

use robocraft_env::fall_recovery::FallRecoveryConfig;
use serde::{Deserialize, Serialize};

use crate::search::{SearcherConfig, SearcherKind};

/// Errors of configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A value outside its allowed range.
    #[error("co-design setting '{name}' = {value} is invalid: {allowed}")]
    Invalid {
        /// The setting.
        name: String,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A config file that does not parse.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The two presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's settings: N_i = 100, N_r = 3, N_s = 10, K = 5, 10 episodes, 1e5 finetuning steps.
    Paper,
    /// Minutes on two cores: for the demo and the tests.
    Quick,
}

/// Every setting of a co-design run (names as in Algorithm 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CodesignConfig {
    /// Robot (bundled name, `uhg:<name>` or a profile TOML path).
    pub robot: String,
    /// Morphology searcher Ω.
    pub searcher: SearcherKind,
    /// The preset these values started from.
    pub preset: Preset,
    /// N_i: co-design iterations.
    pub iterations: usize,
    /// N_r: sampling rounds per iteration.
    pub rounds: usize,
    /// N_s: morphologies per round.
    pub samples: usize,
    /// K: priority buffer size.
    pub buffer_size: usize,
    /// Episodes per morphology evaluation (the same seeded falls for all).
    pub eval_episodes: usize,
    /// Falls of the final four evaluations (RQ1, RQ2): 200 in the paper.
    pub final_episodes: usize,
    /// Finetune the policy each iteration (false: the RQ3 ablation).
    pub finetune: bool,
    /// Environment steps of finetuning per iteration.
    pub finetune_steps: u64,
    /// Of those, the first steps in which only the critics learn, the actor
    /// frozen: the finetuning starts with fresh optimisers and an empty
    /// replay buffer, and a few hundred actor updates on a handful of
    /// transitions wreck a good π0 (measured on the quick preset with the
    /// shipped policy: J(π0, ψ0) 43.78 → J(πN, ψN) 4.76 on the demo's 12
    /// falls). The quick preset warms the critics up for all of its 400
    /// steps (its finetuning leaves the actor as it is); the paper's 0.
    #[serde(default)]
    pub finetune_critic_warmup: u64,
    /// Seed of the whole run.
    pub seed: u64,
    /// Parallel envs for evaluation and finetuning.
    pub envs: usize,
    /// Worker threads of the vector env.
    pub threads: usize,
    /// The pretrained policy π0 (checkpoint folder); `None`: the shipped one.
    pub policy: Option<PathBuf>,
    /// The fall-recovery env's settings.
    pub env: FallRecoveryConfig,
    /// Searcher hyperparameters.
    pub searchers: SearcherConfig,
}

impl CodesignConfig {
    /// The preset's values for `robot` and `searcher`.
    pub fn preset(preset: Preset, robot: &str, searcher: SearcherKind) -> Self {
        let base = Self {
            robot: robot.into(),
            searcher,
            preset,
            iterations: 100,
            rounds: 3,
            samples: 10,
            buffer_size: 5,
            eval_episodes: 10,
            final_episodes: 200,
            finetune: true,
            finetune_steps: 100_000,
            finetune_critic_warmup: 0,
            seed: 0,
            envs: 10,
            threads: 2,
            policy: None,
            env: FallRecoveryConfig::default(),
            searchers: SearcherConfig::default(),
        };
        match preset {
            Preset::Paper => base,
            Preset::Quick => {
                let mut c = Self {
                    iterations: 3,
                    rounds: 2,
                    samples: 4,
                    buffer_size: 2,
                    eval_episodes: 4,
                    final_episodes: 12,
                    finetune_steps: 400,
                    finetune_critic_warmup: 400,
                    envs: 4,
                    ..base
                };
                c.env.episode_seconds = 5.0;
                c
            }
        }
    }

    /// The preset with the values of a TOML file laid over it (any subset).
    pub fn with_overrides(self, path: &Path) -> Result<Self, ConfigError> {
        let file_err = |message: String| ConfigError::File {
            path: path.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_err(e.to_string()))?;
        let over: toml::Table = toml::from_str(&text).map_err(|e| file_err(e.to_string()))?;
        let mut base = toml::Table::try_from(&self).map_err(|e| file_err(e.to_string()))?;
        merge(&mut base, over);
        let config: Self = base
            .try_into()
            .map_err(|e: toml::de::Error| file_err(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Total morphology evaluations of the run (samples and re-evaluations).
    pub fn total_evaluations(&self) -> usize {
        self.iterations * self.rounds * self.samples
            + self.iterations.saturating_sub(1) * self.buffer_size
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |name: &str, value: &dyn std::fmt::Display, allowed: &str| {
            Err(ConfigError::Invalid {
                name: name.into(),
                value: value.to_string(),
                allowed: allowed.into(),
            })
        };
        for (name, v) in [
            ("iterations", self.iterations),
            ("rounds", self.rounds),
            ("samples", self.samples),
            ("buffer_size", self.buffer_size),
            ("eval_episodes", self.eval_episodes),
            ("final_episodes", self.final_episodes),
            ("envs", self.envs),
            ("threads", self.threads),
        ] {
            if v == 0 {
                return bad(
                    name,
                    &v,
                    "must be at least 1 (a zero budget does no co-design)",
                );
            }
        }
        if self.buffer_size > self.rounds * self.samples {
            return bad(
                "buffer_size",
                &self.buffer_size,
                &format!(
                    "K must not exceed the samples of one iteration, rounds × samples = {}",
                    self.rounds * self.samples
                ),
            );
        }
        if self.finetune && self.finetune_steps == 0 {
            return bad(
                "finetune_steps",
                &0,
                "must be at least 1 when finetune = true (set finetune = false for the RQ3 ablation)",
            );
        }
        self.env.validate().map_err(|e| ConfigError::Invalid {
            name: "env".into(),
            value: String::new(),
            allowed: e.to_string(),
        })
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
