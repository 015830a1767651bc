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
    /// File system errors, with the path involved.
    #[error("{path}: {source}")]
    Io {
        /// The path being read or written.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Anything else, with a message.
    #[error("{0}")]
    Other(String),
}

/// Result type of the env crate.
pub type Result<T, E = EnvError> = std::result::Result<T, E>;

impl EnvError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EnvError::Io {
            path: path.into(),
            source,
        }
    }
}
