//! The crate's typed error. Every variant names what was wrong and where, so
//! a bad file or packet can be reported without a backtrace.

use std::path::PathBuf;

/// Errors of the robot I/O layer.
#[derive(Debug, thiserror::Error)]
pub enum RobotIoError {
    /// A packet that could not be decoded (the kind says why).
    #[error("bad packet: {0}")]
    Packet(#[from] crate::packets::PacketError),
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    File {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An I/O error on a socket or stream.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// A malformed file (pcap, MCAP, scene, image directory).
    #[error("{path}: {what}")]
    Malformed { path: PathBuf, what: String },
    /// A configuration value out of its allowed range.
    #[error("config: {0}")]
    Config(String),
    /// A TOML parse error on a named file.
    #[error("{path}: {source}")]
    Toml {
        path: PathBuf,
        #[source]
        source: toml::de::Error,
    },
    /// An image that could not be read or written.
    #[error("{path}: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

impl RobotIoError {
    /// Wraps an I/O error with the file it came from.
    pub fn file(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::File { path: path.into(), source }
    }
    /// A malformed-file error.
    pub fn malformed(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Self::Malformed { path: path.into(), what: what.into() }
    }
}

/// Result alias of this crate.
pub type Result<T, E = RobotIoError> = std::result::Result<T, E>;
