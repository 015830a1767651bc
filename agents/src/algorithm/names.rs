//! The training algorithms by name: the one list ([`ALGORITHMS`]) that
//! `robocraft train --algorithm` (its help, its choice of trainer), an
//! agent config's `algorithm` and their error messages read.
//!
//! Two of them are [`Algorithm`]s of the off-policy [`Agent`](crate::Agent)
//! (CrossQ, SAC); PPO has its own agent and trainer
//! ([`ppo`](crate::algorithm::ppo)). A new algorithm is one entry here plus
//! what trains it.

use crate::algorithm::config::Algorithm;
use crate::error::{AgentError, Result};

/// What trains an algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Trains {
    /// The off-policy [`Agent`](crate::Agent) and [`Trainer`](crate::Trainer),
    /// with this algorithm's losses.
    OffPolicy(Algorithm),
    /// The PPO agent and its trainer ([`train_ppo`](crate::run::train_ppo)).
    Ppo,
}

/// One training algorithm as the registry knows it.
#[derive(Debug)]
pub struct AlgorithmSpec {
    /// The name in configs and on the command line (`"crossq"`).
    pub name: &'static str,
    /// One line on the method, for `--help`.
    pub about: &'static str,
    /// What trains it.
    pub trains: Trains,
}

/// Every training algorithm, the paper's first.
pub const ALGORITHMS: &[AlgorithmSpec] = &[
    AlgorithmSpec {
        name: "crossq",
        about: "CrossQ (the paper's): SAC with batch renormalisation and no target networks",
        trains: Trains::OffPolicy(Algorithm::CrossQ),
    },
    AlgorithmSpec {
        name: "sac",
        about: "Soft Actor-Critic with Polyak target critics",
        trains: Trains::OffPolicy(Algorithm::Sac),
    },
    AlgorithmSpec {
        name: "ppo",
        about: "PPO, on-policy, on candle (its settings in a config's [ppo] section)",
        trains: Trains::Ppo,
    },
];

/// The registered names, joined by `sep` (for messages and help).
pub fn algorithm_names(sep: &str) -> String {
    ALGORITHMS
        .iter()
        .map(|s| s.name)
        .collect::<Vec<_>>()
        .join(sep)
}

/// The algorithm named `name` (case-insensitive); an unknown name is an
/// error listing the registered ones.
pub fn algorithm_spec(name: &str) -> Result<&'static AlgorithmSpec> {
    let trimmed = name.trim();
    ALGORITHMS
        .iter()
        .find(|s| s.name.eq_ignore_ascii_case(trimmed))
        .ok_or_else(|| {
            AgentError::setting(
                "algorithm",
                format!("{name:?}"),
                format!("unknown algorithm (allowed: {})", algorithm_names(", ")),
            )
        })
}

impl Algorithm {
    /// The name it is registered under.
    pub fn as_str(self) -> &'static str {
        ALGORITHMS
            .iter()
            .find(|s| s.trains == Trains::OffPolicy(self))
            .map(|s| s.name)
            .expect("every off-policy algorithm is registered")
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Algorithm {
    type Err = AgentError;

    /// A registered name of an off-policy algorithm; PPO's is an error
    /// that says where PPO is trained.
    fn from_str(s: &str) -> Result<Self> {
        match algorithm_spec(s)?.trains {
            Trains::OffPolicy(a) => Ok(a),
            Trains::Ppo => {
                let off_policy: Vec<&str> = ALGORITHMS
                    .iter()
                    .filter(|s| matches!(s.trains, Trains::OffPolicy(_)))
                    .map(|s| s.name)
                    .collect();
                Err(AgentError::setting(
                    "algorithm",
                    format!("{s:?}"),
                    format!(
                        "an off-policy agent's algorithm is one of {}; PPO has its own agent \
                         (`robocraft train --algorithm ppo`, a config's [ppo] section)",
                        off_policy.join(", ")
                    ),
                ))
            }
        }
    }
}

impl serde::Serialize for Algorithm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for Algorithm {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}
