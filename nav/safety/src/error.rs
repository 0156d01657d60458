//! The crate's typed error: every variant names what was wrong and where.

use std::path::PathBuf;

/// Errors of the safety layer.
#[derive(Debug, thiserror::Error)]
pub enum SafetyError {
    /// A configuration value out of its allowed range; `field` is the
    /// [`SafetyConfig`](crate::SafetyConfig) field's name.
    #[error("safety config: {field} = {value}: {what}")]
    Config { field: &'static str, value: f64, what: &'static str },
    /// A signal handler for the operator stop could not be registered.
    #[error("operator stop: cannot register the handler for {signal}: {source}")]
    Signal {
        signal: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// The operator stop file's directory does not exist, so touching the
    /// file could never stop the robot.
    #[error("operator stop: the stop file's directory does not exist: {path}")]
    StopFileDir { path: PathBuf },
}
