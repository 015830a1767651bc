//! Settings of a co-design run. They start from a preset: the paper's
//! values here, with the differences that `preset.rs` lists for the preset
//! laid over them; a config file (TOML) overrides any subset of them.

use std::path::{Path, PathBuf};

use robocraft_env::fall_recovery::FallRecoveryConfig;
use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;
use crate::finetune::FinetuneConfig;
use crate::preset::{Preset, SmallPreset};
use crate::search::{CodesignBudget, SearcherConfig, SearcherKind};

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
    /// Score the initial design ψ0 first, as a sample of iteration 0 (told
    /// to the searcher): the buffer then holds ψ0 until a morphology beats
    /// it, so a search that finds nothing better returns ψ0, not the best
    /// of its random draws. Off in the paper preset (Algorithm 1 samples only).
    #[serde(default)]
    pub include_initial: bool,
    /// Falls on which ψ0 and the final buffer are scored under πN once
    /// more to pick ψN (0: ψN is the buffer's best, as in the paper).
    #[serde(default)]
    pub select_episodes: usize,
    /// How sure the selection must be that a buffer member beats ψ0: its
    /// paired gain over ψ0 on the selection falls must clear `select_z`
    /// standard errors, or ψ0 stays (0: the best mean wins, ψ0 winning ties).
    /// The best of several noisy means overestimates its design (the
    /// winner's curse, measured in `docs/notebook/finetuning.md`); the margin asks
    /// the lead to be more than noise.
    #[serde(default)]
    pub select_z: f64,
    /// The per-iteration finetuning (`[finetune]`; `enabled = false` is the RQ3 ablation).
    pub finetune: FinetuneConfig,
    /// One last finetuning of πN on ψN alone, after the selection and before
    /// the final evaluations (`[final_finetune]`; `None`: none, as in the
    /// paper). Its keys are `[finetune]`'s, and a config file's
    /// `[final_finetune]` takes the ones it leaves out from `[finetune]`.
    /// The per-iteration finetunings train on the whole buffer for a few
    /// thousand env steps each; this one gives the chosen design the long
    /// run that round 8 of `docs/learning_per_cpu_hour.md` measured
    /// gaining where π0 does poorly. Its guard (with `accept = "if_better"`)
    /// scores πN and the finetuned policy on ψN over the guard falls of
    /// iteration N, which no other stage uses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_finetune: Option<FinetuneConfig>,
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
    /// The preset's values for `robot` and `searcher`: the paper's, with
    /// the preset's differences laid over them (see [`crate::PRESETS`]).
    ///
    /// The small presets scale the searchers' budgets to their samples
    /// per iteration, N_r × N_s, so that each searcher searches within the
    /// run: the evolutionary population is one iteration's samples, the RL
    /// searcher's warm-up no more than that, CMA-ES's λ = N_s. The paper
    /// preset keeps the paper's values.
    pub fn preset(preset: Preset, robot: &str, searcher: SearcherKind) -> Self {
        let mut c = Self::paper(robot, searcher);
        c.preset = preset;
        if let Some(small) = &preset.spec().small {
            c.lay_small_preset(small);
        }
        c
    }

    /// The paper's values for `robot` and `searcher`: what every preset
    /// lays its differences over.
    fn paper(robot: &str, searcher: SearcherKind) -> Self {
        Self {
            robot: robot.into(),
            searcher,
            preset: Preset::PAPER,
            iterations: 100,
            rounds: 3,
            samples: 10,
            buffer_size: 5,
            eval_episodes: 10,
            final_episodes: 200,
            include_initial: false,
            select_episodes: 0,
            select_z: 0.0,
            finetune: FinetuneConfig::paper(),
            final_finetune: None,
            seed: 0,
            envs: 10,
            threads: 2,
            policy: None,
            env: FallRecoveryConfig::default(),
            searchers: SearcherConfig::default(),
        }
    }

    /// Lays a small preset over the paper's values: its sizes, and what
    /// both small presets share ([`SmallPreset`]). The finetuning runs
    /// `finetune_steps` env steps an iteration ([`SmallPreset::finetune`]),
    /// and the searchers' budgets are fitted to the run's N_r × N_s samples
    /// an iteration, so that each searcher searches within it.
    fn lay_small_preset(&mut self, p: &SmallPreset) {
        self.iterations = p.iterations;
        self.rounds = p.rounds;
        self.samples = p.samples;
        self.buffer_size = p.buffer_size;
        self.eval_episodes = p.eval_episodes;
        self.final_episodes = p.final_episodes;
        self.include_initial = true;
        self.select_episodes = p.select_episodes;
        self.select_z = SmallPreset::SELECT_Z;
        self.envs = p.envs;
        self.finetune = p.finetune();
        self.env.episode_seconds = SmallPreset::EPISODE_SECONDS;
        self.scale_searchers();
    }

    /// Fits the searchers' budgets to N_r × N_s samples per iteration (see [`Self::preset`]).
    fn scale_searchers(&mut self) {
        let budget = CodesignBudget {
            per_iteration: self.rounds * self.samples,
            per_round: self.samples,
        };
        self.searchers
            .fit_codesign(budget)
            .expect("the default searcher configs fit any budget");
    }

    /// The preset with the values of a TOML file laid over it (any subset).
    pub fn with_overrides(self, path: &Path) -> Result<Self, ConfigError> {
        let file_err = |message: String| ConfigError::File {
            path: path.to_owned(),
            message,
        };
        let text = robocraft_fsutil::read_settings(path).map_err(|e| file_err(e.to_string()))?;
        let mut over: toml::Table = toml::from_str(&text).map_err(|e| file_err(e.to_string()))?;
        migrate(&mut over);
        let mut base = toml::Table::try_from(&self).map_err(|e| file_err(e.to_string()))?;
        merge(&mut base, over);
        inherit_final_finetune(&mut base);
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
            + usize::from(self.include_initial)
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
        // Stated maxima, checked before anything is built: a slip (1e9 for
        // 10) is an error naming the field, not hours of evaluations.
        use robocraft_agents::run::limits::{MAX_ENVS, MAX_EPISODES};
        for (name, v, max) in [
            ("envs", self.envs as u64, MAX_ENVS),
            ("threads", self.threads as u64, MAX_ENVS),
            ("eval_episodes", self.eval_episodes as u64, MAX_EPISODES),
            ("final_episodes", self.final_episodes as u64, MAX_EPISODES),
            ("samples", self.samples as u64, MAX_EPISODES),
            ("rounds", self.rounds as u64, MAX_EPISODES),
            ("iterations", self.iterations as u64, MAX_EPISODES),
        ] {
            if v > max {
                return bad(name, &v, &format!("must be in 1..={max}"));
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
        if !(self.select_z.is_finite() && (0.0..=10.0).contains(&self.select_z)) {
            return bad(
                "select_z",
                &self.select_z,
                "a number of standard errors from 0 to 10",
            );
        }
        if let Err((name, value, allowed)) = self.finetune.check() {
            return Err(ConfigError::Invalid {
                name,
                value,
                allowed,
            });
        }
        if let Some(Err((name, value, allowed))) = self.final_finetune.as_ref().map(|f| f.check()) {
            return Err(ConfigError::Invalid {
                name: format!("final_{name}"),
                value,
                allowed,
            });
        }
        self.searchers
            .validate()
            .map_err(|e| ConfigError::Invalid {
                name: "searchers".into(),
                value: String::new(),
                allowed: e.to_string(),
            })?;
        self.env.validate().map_err(|e| ConfigError::Invalid {
            name: "env".into(),
            value: String::new(),
            allowed: e.to_string(),
        })
    }
}

/// Parses a run folder's `config.toml`, written by this or an earlier version.
pub fn parse_run_config(text: &str) -> Result<CodesignConfig, String> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    migrate(&mut table);
    // An earlier version's run: its finetuning's other settings were fixed in code.
    if let Some(toml::Value::Table(t)) = table.get_mut("finetune") {
        let steps = t.get("steps").and_then(|v| v.as_integer()).unwrap_or(1);
        let legacy = FinetuneConfig {
            steps: steps as u64,
            learning_starts: (steps / 4).clamp(1, 2048) as u64,
            replay_size: (steps as usize).max(1024),
            ..FinetuneConfig::paper()
        };
        if let Ok(toml::Value::Table(d)) = toml::Value::try_from(&legacy) {
            for (k, v) in d {
                t.entry(k).or_insert(v);
            }
        }
    }
    table.try_into().map_err(|e: toml::de::Error| e.to_string())
}

/// Moves the settings of earlier versions into their places: `finetune = bool`,
/// `finetune_steps` and `finetune_critic_warmup` became `[finetune]`'s
/// `enabled`, `steps` and `critic_warmup`.
fn migrate(table: &mut toml::Table) {
    let mut moved = toml::Table::new();
    if let Some(toml::Value::Boolean(b)) = table.get("finetune").cloned() {
        table.remove("finetune");
        moved.insert("enabled".into(), toml::Value::Boolean(b));
    }
    for (old, new) in [
        ("finetune_steps", "steps"),
        ("finetune_critic_warmup", "critic_warmup"),
    ] {
        if let Some(v) = table.remove(old) {
            moved.insert(new.into(), v);
        }
    }
    if moved.is_empty() {
        return;
    }
    let section = table
        .entry("finetune")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = section {
        for (k, v) in moved {
            t.entry(k).or_insert(v);
        }
    }
}

/// Fills the keys a `[final_finetune]` table leaves out from `[finetune]`,
/// so that a config file names only what differs (`steps = 16000`).
fn inherit_final_finetune(table: &mut toml::Table) {
    let Some(toml::Value::Table(finetune)) = table.get("finetune").cloned() else {
        return;
    };
    if let Some(toml::Value::Table(last)) = table.get_mut("final_finetune") {
        for (k, v) in finetune {
            last.entry(k).or_insert(v);
        }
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
