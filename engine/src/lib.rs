//! sheepdog's perception engine: statically shaped op graphs executed by
//! WGSL compute kernels through wgpu, with a pure-Rust CPU backend that is
//! both the reference every kernel is tested against and the fallback where
//! no GPU adapter exists.
//!
//! Layers: [`graph`] (ops and shapes) -> [`rewrite`] (folding and fusion,
//! the same pass for every model) -> [`kernel`] (the kernel of each op,
//! picked from its shape) -> [`planner`] (buffer reuse) ->
//! backends ([`gpu`], [`cpu`]) behind [`Device`]; models ([`models`]) build
//! graphs from weights loaded with [`weights::VarBuilder`]; [`detect`] turns
//! network outputs into detections.

pub mod bench;
pub mod cpu;
pub mod detect;
pub mod device;
pub mod draw;
pub mod embed;
pub mod error;
pub mod gpu;
pub mod graph;
pub mod kernel;
pub mod metrics;
pub mod models;
pub mod ndt;
pub mod onnx;
pub mod paths;
pub mod pipeline;
pub mod planner;
pub mod projection;
pub mod rewrite;
pub mod shaders;
pub mod weights;

pub use detect::{Detection, DetectConfig, Detector};
pub use embed::{CropBox, Embedder};
pub use device::{BackendKind, CompiledGraph, Device};
pub use error::{EngineError, Result};
pub use graph::{Activation, Conv2d, Graph, Op, Shape, ValueId};
