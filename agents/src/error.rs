//! The error type of the agents crate.
//!
//! Bad settings, unreadable or mismatched checkpoints and env failures are
//! all [`AgentError`]s whose message names the file, field or tensor, the
//! value found and what was expected.

use std::path::PathBuf;

/// Everything that can go wrong while building, training, saving or loading an agent.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A setting outside its allowed range.
    #[error("setting '{name}' = {value} is invalid: {allowed}")]
    InvalidSetting {
        /// The setting's name (as in the config file).
        name: String,
        /// The value given, as text.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A checkpoint that cannot be used: missing or corrupt files, or one made
    /// for other networks than the ones asked for.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A config file that does not parse.
    #[error("config {path}: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// Input data of the wrong shape (observations, actions, batches).
    #[error("{what}: expected {expected} values, got {got}")]
    Shape {
        /// What was being passed.
        what: String,
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] robocraft_env::EnvError),
    /// candle failed (the reference implementation).
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// File system errors, with the path involved. (The OS error is part
    /// of the message, not a `source`, so that a chain printed with `{:#}`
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

/// A file utility's error arrives as the env error that wraps it, as
/// everything the env crate reports does.
impl From<robocraft_fsutil::FsError> for AgentError {
    fn from(e: robocraft_fsutil::FsError) -> Self {
        Self::Env(e.into())
    }
}

/// Result type of the agents crate.
pub type Result<T, E = AgentError> = std::result::Result<T, E>;

impl AgentError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        AgentError::Io {
            path: path.into(),
            error: source,
        }
    }

    /// A checkpoint error about `path`.
    pub fn checkpoint(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        AgentError::Checkpoint {
            path: path.into(),
            message: message.into(),
        }
    }

    /// The first of the named counts that is 0, as an invalid setting.
    pub fn require_counts(counts: &[(&str, u64)]) -> Result<()> {
        match counts.iter().find(|(_, v)| *v == 0) {
            Some((name, v)) => Err(Self::setting(*name, v, "must be at least 1")),
            None => Ok(()),
        }
    }

    /// The name of setting `field` in the config file, whose section sits
    /// at `prefix` (`agent.lr`; `lr` for an empty prefix).
    pub(crate) fn setting_name(prefix: &str, field: &str) -> String {
        if prefix.is_empty() {
            field.to_string()
        } else {
            format!("{prefix}.{field}")
        }
    }

    /// Each `(name, widths)` must list at least one hidden layer width,
    /// each in 1..=65536.
    pub fn require_layer_widths(layers: &[(String, &[usize])]) -> Result<()> {
        for (name, widths) in layers {
            if widths.is_empty() || widths.iter().any(|&w| w == 0 || w > 65_536) {
                return Err(AgentError::setting(
                    name.as_str(),
                    format!("{widths:?}"),
                    "must list at least one layer width, each in 1..=65536",
                ));
            }
        }
        Ok(())
    }

    /// An invalid setting.
    pub fn setting(
        name: impl Into<String>,
        value: impl ToString,
        allowed: impl Into<String>,
    ) -> Self {
        AgentError::InvalidSetting {
            name: name.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}
