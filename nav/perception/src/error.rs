//! The nav crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in nav on input from outside (files, config).
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    BadLine { path: PathBuf, line: usize, message: String },
    #[error("no trajectory files for scene `{scene}` in {dir} (looked for {expected})")]
    MissingScene { scene: String, dir: PathBuf, expected: String },
    #[error("bad configuration file {path}: {message}")]
    ConfigFile { path: PathBuf, message: String },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("cannot encode image {path}: {message}")]
    Image { path: PathBuf, message: String },
}
