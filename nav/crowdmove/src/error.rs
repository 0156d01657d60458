//! The CrowdMove crate's error type.

use std::path::PathBuf;

/// What can go wrong: bad configuration, the training stack, weight files.
#[derive(Debug, thiserror::Error)]
pub enum CrowdMoveError {
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("training stack (candle): {0}")]
    Candle(#[from] candle_core::Error),
    #[error("engine: {0}")]
    Engine(#[from] sheepdog_engine::EngineError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Image { path: PathBuf, reason: String },
}

pub type Result<T> = std::result::Result<T, CrowdMoveError>;
