//! The error of a co-design setting or config file: what the settings
//! (`config.rs`) and the preset names (`preset.rs`) both report.

use std::path::PathBuf;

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
