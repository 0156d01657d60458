//! The localisation crate's error type: every variant names what was wrong
//! and where (file, header line, byte offset, point index).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LocalizationError {
    /// A PCD file that cannot be read: `at` is the header line (1-based) or
    /// the byte offset of the data where it went wrong.
    #[error("{path}: {at}: {reason}")]
    Pcd { path: PathBuf, at: PcdPlace, reason: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// An NDT map cache beside a PCD that cannot be used (stale, wrong version, corrupt).
    #[error("{path}: {reason}")]
    MapCache { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Image { path: PathBuf, reason: String },
    #[error("input: {0}")]
    Input(String),
    #[error(transparent)]
    Engine(#[from] sheepdog_engine::EngineError),
}

/// Where in a PCD file something went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdPlace {
    /// Header line, 1-based.
    Line(usize),
    /// Byte offset from the start of the file.
    Byte(usize),
    /// The header as a whole (a required line is missing).
    Header,
}

impl std::fmt::Display for PcdPlace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PcdPlace::Line(l) => write!(f, "line {l}"),
            PcdPlace::Byte(b) => write!(f, "byte {b}"),
            PcdPlace::Header => write!(f, "header"),
        }
    }
}

pub type Result<T, E = LocalizationError> = std::result::Result<T, E>;
