//! The engine's error type: every variant names what was wrong and where.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("no GPU adapter found (searched Vulkan, Metal, DX12 and GL; for a software GPU install Mesa's lavapipe: `apt-get install mesa-vulkan-drivers libvulkan1`): {0}")]
    NoAdapter(String),
    #[error("unknown backend `{0}` (expected auto, gpu or cpu)")]
    UnknownBackend(String),
    #[error("GPU device request failed on `{adapter}`: {reason}")]
    DeviceRequest { adapter: String, reason: String },
    #[error("GPU error: {0}")]
    Gpu(String),
    #[error("graph node `{node}` ({op}): {reason}")]
    Graph { node: String, op: &'static str, reason: String },
    #[error("{path}: node `{node}` ({op_type}): {reason}")]
    Onnx { path: PathBuf, node: String, op_type: String, reason: String },
    #[error("{path}: {reason}")]
    Weights { path: PathBuf, reason: String },
    #[error("{path}: missing tensor `{name}`")]
    MissingTensor { path: PathBuf, name: String },
    #[error("{path}: tensor `{name}` has shape {actual:?}, expected {expected}")]
    TensorShape { path: PathBuf, name: String, actual: Vec<usize>, expected: String },
    #[error("{path}: {reason}")]
    Image { path: PathBuf, reason: String },
    #[error("input: {0}")]
    Input(String),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

pub type Result<T, E = EngineError> = std::result::Result<T, E>;
