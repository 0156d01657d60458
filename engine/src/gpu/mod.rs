//! The wgpu backend: adapter choice, a pipeline cache, and the graph
//! executor that records a whole model into one command submission.

pub mod context;
pub mod executor;
pub mod gemm;
pub mod readback;
pub mod uniforms;

pub use context::GpuContext;
pub use executor::GpuGraph;
