//! The error type shared by every part of the env crate.
//!
//! Bad input is always an [`EnvError`] that names the problem (the file, the
//! field, the value and what was allowed), never a panic.

use std::path::PathBuf;

/// Everything that can go wrong when building or stepping an environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The action has the wrong number of components.
    #[error("action has {got} components, the action space has {expected}")]
    ActionLength {
        /// Length the action space requires.
        expected: usize,
        /// Length that was given.
        got: usize,
    },
    /// An action component is NaN or infinite.
    #[error("action component {index} is {value}: actions must be finite numbers")]
    NonFiniteAction {
        /// Index of the offending component.
        index: usize,
        /// The value given.
        value: f32,
    },
    /// A policy could not act on the observations it was given (its own
    /// message is kept: a checkpoint of another width, a failed forward).
    #[error("policy: {0}")]
    Policy(String),
    /// A robot name that is neither bundled nor a path to a profile.
    #[error("unknown robot '{name}': known robots are {known}")]
    UnknownRobot {
        /// The name asked for.
        name: String,
        /// Comma-separated list of the names that exist.
        known: String,
    },
    /// MuJoCo refused to load or compile a model; its own message is kept.
    #[error("MuJoCo could not load {source_name}: {message}")]
    Mujoco {
        /// The file (or a description of the in-memory XML) that failed.
        source_name: String,
        /// MuJoCo's message.
        message: String,
    },
    /// A compiled model with a value no simulation can run with: a
    /// timestep outside [`crate::sim::MIN_TIMESTEP`, `crate::sim::MAX_TIMESTEP`],
    /// a NaN or infinite position, mass or gain, an inverted range.
    #[error("model {source_name}: {message}")]
    Model {
        /// The model file (or a description of the edited spec).
        source_name: String,
        /// What is wrong, naming the element, the field, the value and what is allowed.
        message: String,
    },
    /// The simulation reached a NaN or infinite state (or one MuJoCo flags
    /// as diverging) where the task needs a finite one.
    #[error(
        "robot {robot} (model {hash}): the simulation diverged at physics step {step} of {during}: {detail}"
    )]
    NonFinite {
        /// The robot's name.
        robot: String,
        /// The first 12 hex digits of the model's content hash (the morphology).
        hash: String,
        /// Physics step (from the start of the phase named by `during`).
        step: usize,
        /// What was being simulated (e.g. "settling fall 3 of pool 0, attempt 16 of 16").
        during: String,
        /// What was found (the first non-finite value, or MuJoCo's warning).
        detail: String,
    },
    /// A robot profile names something the model does not have.
    #[error(
        "profile {profile}: {kind} '{name}' named in field '{field}' does not exist in the model {model}"
    )]
    MissingElement {
        /// The profile file (or robot name).
        profile: String,
        /// The kind of element (site, actuator, joint, body, sensor).
        kind: &'static str,
        /// The name the profile gives.
        name: String,
        /// The profile field holding the name.
        field: String,
        /// The model file.
        model: String,
    },
    /// A profile (TOML) that does not parse or has a bad value.
    #[error("profile {path}: {message}")]
    Profile {
        /// The profile file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A setting outside its allowed range.
    #[error("setting '{name}' = {value} is invalid: {allowed}")]
    InvalidSetting {
        /// The setting's name.
        name: String,
        /// The value given, as text.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// `step` was called before `reset`, or after the episode ended.
    #[error("{0}")]
    State(String),
    /// A worker thread of the vector env died.
    #[error("vector env worker {index} failed: {message}")]
    Worker {
        /// Index of the env whose worker failed.
        index: usize,
        /// What happened.
        message: String,
    },
    /// A file utility's failure or refusal ([`robocraft_fsutil`]): an
    /// atomic write, a sealed file, a run folder's lock.
    #[error(transparent)]
    Fs(#[from] robocraft_fsutil::FsError),
    /// File system errors, with the path involved. (The OS error is part of
    /// the message, not a `source`, so that a chain printed with `{:#}`
    /// does not show it twice.)
    #[error("{path}: {error}")]
    Io {
        /// The path being read or written.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// Anything else, with a message.
    #[error("{0}")]
    Other(String),
}

/// Result type of the env crate.
pub type Result<T, E = EnvError> = std::result::Result<T, E>;

/// A TOML parser's error with its reason first and where it is after:
/// `unknown field `populaton`, expected one of ... (line 3, column 1)`.
/// `text` is the parsed text (to turn the byte span into a line and column).
pub fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let reason = e.message().trim().trim_end_matches('.').to_string();
    match e.span() {
        Some(span) => {
            let Some(before) = text.get(..span.start.min(text.len())) else {
                return reason;
            };
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            // The line itself names the key a type error is about.
            let text: String = text
                .lines()
                .nth(line - 1)
                .unwrap_or("")
                .trim()
                .chars()
                .take(80)
                .collect();
            if text.is_empty() {
                format!("{reason} (line {line}, column {column})")
            } else {
                format!("{reason} (line {line}, column {column}: `{text}`)")
            }
        }
        None => reason,
    }
}

/// Deserialises a fixed-length array from a list of exactly `N` values.
/// serde's own `[T; N]` reads the first `N` entries of a TOML list and
/// drops the rest without a word; this refuses a list of another length
/// (`expected 5 values, found 6`). Use with `#[serde(deserialize_with = "robocraft_env::error::exact")]`.
pub fn exact<'de, D, T, const N: usize>(d: D) -> std::result::Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    let v: Vec<T> = serde::Deserialize::deserialize(d)?;
    let found = v.len();
    v.try_into().map_err(|_| {
        serde::de::Error::custom(format!("expected a list of {N} values, found {found}"))
    })
}

/// As [`exact`], for the values of a map (`name = [low, high]` tables).
pub fn exact_values<'de, D, T, const N: usize>(
    d: D,
) -> std::result::Result<std::collections::BTreeMap<String, [T; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    let m: std::collections::BTreeMap<String, Vec<T>> = serde::Deserialize::deserialize(d)?;
    m.into_iter()
        .map(|(k, v)| {
            let found = v.len();
            let a: [T; N] = v.try_into().map_err(|_| {
                serde::de::Error::custom(format!(
                    "'{k}': expected a list of {N} values, found {found}"
                ))
            })?;
            Ok((k, a))
        })
        .collect()
}

impl EnvError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EnvError::Io {
            path: path.into(),
            error: source,
        }
    }
}
