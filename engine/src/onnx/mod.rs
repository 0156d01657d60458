//! ONNX import: a protobuf reader ([`proto`]), the model as plain data
//! ([`OnnxModel`], also what `sheepdog import-onnx` stores as safetensors
//! metadata), and the importer that constant-folds the shape arithmetic
//! and emits the engine's statically shaped op graph ([`import`]).

pub mod import;
pub mod model;
pub mod proto;

pub use import::{import, import_into, ImportOptions, Imported};
pub use model::OnnxModel;
