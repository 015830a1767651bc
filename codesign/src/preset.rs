//! The presets by name: the one list ([`PRESETS`]) that the CLI's
//! `--preset` help, grid files, run configs and their error messages read.
//!
//! A preset is the paper's settings with its differences laid over them;
//! this file holds the differences as data, and
//! [`crate::CodesignConfig::preset`] lays them over the paper's values. The
//! two small presets differ from each other only in their sizes
//! ([`SmallPreset`]); what they share (the finetuning chosen by the
//! experiment in `docs/notebook/finetuning.md`, the selection margin, the
//! 5 s episodes) is written once, in [`SmallPreset`]'s constants and
//! [`SmallPreset::finetune`]. A new preset is one entry of [`PRESETS`].

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::config_error::ConfigError;
use crate::finetune::{Accept, FinetuneConfig};

/// One preset as the registry knows it.
pub struct PresetSpec {
    /// The name in configs, grid files and the CLI (`"quick"`).
    pub name: &'static str,
    /// One line on what it is for, for `--help`.
    pub about: &'static str,
    /// Its differences from the paper's values: a small preset's sizes
    /// (`None`: the paper's settings themselves).
    pub(crate) small: Option<SmallPreset>,
}

/// Every preset, smallest first.
pub const PRESETS: &[PresetSpec] = &[
    PresetSpec {
        name: "quick",
        about: "under 5 minutes on two cores after the build: the demo and the tests",
        small: Some(QUICK_SIZES),
    },
    PresetSpec {
        name: "medium",
        about: "the smallest run worth reading (bez1 with evo: 26 min on two quiet cores)",
        small: Some(MEDIUM_SIZES),
    },
    PresetSpec {
        name: "paper",
        about: "the paper's settings: N_i = 100, N_r = 3, N_s = 10, K = 5, 1e5 finetuning steps",
        small: None,
    },
];

/// A registered preset, by name: parses from any registered name
/// (case-insensitive) and serialises as it.
#[derive(Clone, Copy)]
pub struct Preset(&'static PresetSpec);

impl Preset {
    /// The smallest: the demo, the tests, and the CLI's and grid files' default.
    pub const QUICK: Preset = Preset(&PRESETS[0]);
    /// The smallest run worth reading.
    pub const MEDIUM: Preset = Preset(&PRESETS[1]);
    /// The paper's settings.
    pub const PAPER: Preset = Preset(&PRESETS[2]);

    /// The name on the command line and in results.
    pub const fn as_str(self) -> &'static str {
        self.0.name
    }

    /// Its registry entry.
    pub fn spec(self) -> &'static PresetSpec {
        self.0
    }

    /// Every registered preset, smallest first.
    pub fn all() -> impl Iterator<Item = Preset> {
        PRESETS.iter().map(Preset)
    }

    /// The registered names, joined by `sep` (for messages and help).
    pub fn names(sep: &str) -> String {
        PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(sep)
    }
}

impl Default for Preset {
    fn default() -> Self {
        Preset::QUICK
    }
}

impl PartialEq for Preset {
    fn eq(&self, other: &Self) -> bool {
        self.0.name == other.0.name
    }
}

impl Eq for Preset {}

impl fmt::Debug for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Preset({})", self.0.name)
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0.name)
    }
}

impl std::str::FromStr for Preset {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, ConfigError> {
        let name = s.trim();
        Preset::all()
            .find(|p| p.0.name.eq_ignore_ascii_case(name))
            .ok_or_else(|| ConfigError::Invalid {
                name: "preset".into(),
                value: format!("{s:?}"),
                allowed: format!("unknown preset (allowed: {})", Preset::names(", ")),
            })
    }
}

impl Serialize for Preset {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0.name)
    }
}

impl<'de> Deserialize<'de> for Preset {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// The small presets' finetuning exploration, log σ = −2 (σ ≈ 0.14 before
/// the tanh), and entropy coefficient, α = 0.01 against a reward of order
/// 0.3 a step: the distilled π0's own σ and α were never trained, and
/// finetuning from them lost 10 points on bez1 where these settings gained
/// (`docs/notebook/finetuning.md` § Exploration the finetuning starts from).
/// The π0 trained from scratch that replaced it learnt α = 0.009 itself.
const EXPLORE_LOG_STD: f64 = -2.0;
const ENT_COEF: f64 = 0.01;

/// The small presets' anchor β (`[finetune]` `anchor`): `medium`'s 3000
/// actor updates an iteration moved a policy that already gets up from
/// 97 % of falls (sigmaban) far enough to lose 14 points, and β = 3 turned
/// that into a result within the noise. Over the six medium runs it gave
/// ΔJ > 0 on all six and +20 % on three, and over the five demo seeds a
/// mean gain of +19.9 % against +8.5 % without (`docs/notebook/finetuning.md`
/// § An anchor to π_i).
const ANCHOR: f64 = 3.0;

/// What sets one small preset apart from the other: its sizes (Algorithm
/// 1's N_i, N_r, N_s, K and the falls of each evaluation) and its
/// finetuning's length.
pub(crate) struct SmallPreset {
    pub(crate) iterations: usize,
    pub(crate) rounds: usize,
    pub(crate) samples: usize,
    pub(crate) buffer_size: usize,
    pub(crate) eval_episodes: usize,
    pub(crate) final_episodes: usize,
    pub(crate) select_episodes: usize,
    pub(crate) envs: usize,
    /// Finetuning env steps an iteration, and the replay's size.
    pub(crate) finetune_steps: u64,
    pub(crate) critic_warmup: u64,
    pub(crate) learning_starts: u64,
    pub(crate) guard_episodes: usize,
}

const QUICK_SIZES: SmallPreset = SmallPreset {
    iterations: 3,
    rounds: 2,
    samples: 4,
    buffer_size: 2,
    eval_episodes: 8,
    final_episodes: 50,
    select_episodes: 96,
    envs: 4,
    finetune_steps: 500,
    critic_warmup: 250,
    learning_starts: 100,
    guard_episodes: 10,
};

const MEDIUM_SIZES: SmallPreset = SmallPreset {
    iterations: 10,
    rounds: 3,
    samples: 6,
    buffer_size: 3,
    eval_episodes: 8,
    final_episodes: 100,
    select_episodes: 160,
    envs: 6,
    finetune_steps: 4000,
    critic_warmup: 1000,
    learning_starts: 500,
    guard_episodes: 12,
};

impl SmallPreset {
    /// The small presets' `select_z`: the guard's `guard_z`, so that ψN and
    /// πN are held to the same standard of evidence. It needs many selection
    /// falls (96 in `quick`, 160 in `medium`): the paired gains' standard error
    /// is 3-7 points on 40 falls, as large as the gains the search finds
    /// (`docs/notebook/finetuning.md` § The selection with a margin).
    pub(crate) const SELECT_Z: f64 = 1.5;

    /// The small presets' episode length (s).
    pub(crate) const EPISODE_SECONDS: f64 = 5.0;

    /// A small preset's finetuning: `finetune_steps` env steps an
    /// iteration with a replay of the same size, the critics warmed up for
    /// `critic_warmup` updates after `learning_starts` steps, and a guard
    /// of `guard_episodes` falls; the rest is what the experiment in
    /// `docs/notebook/finetuning.md` chose for both small presets (a slow
    /// actor, frozen actor statistics, π_i kept unless the finetuned policy
    /// scores higher, a set σ and α to explore from, an anchor to π_i).
    pub(crate) fn finetune(&self) -> FinetuneConfig {
        FinetuneConfig {
            steps: self.finetune_steps,
            actor_lr: 1e-5,
            critic_lr: 1e-3,
            critic_warmup: self.critic_warmup,
            learning_starts: self.learning_starts,
            replay_size: self.finetune_steps as usize,
            updates_per_step: 1.0,
            freeze_actor_stats: true,
            freeze_critic_stats: false,
            base_share: 0.25,
            accept: Accept::IfBetter,
            guard_episodes: self.guard_episodes,
            guard_z: 1.5,
            explore_log_std: Some(EXPLORE_LOG_STD),
            ent_coef: Some(ENT_COEF),
            anchor: Some(ANCHOR),
            ..FinetuneConfig::paper()
        }
    }
}
