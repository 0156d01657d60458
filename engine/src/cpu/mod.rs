//! The CPU backend: the reference every WGSL kernel is tested against, and
//! the fallback where no GPU adapter exists. Convolutions are im2col + a
//! blocked, multi-threaded SGEMM (matrixmultiply); everything else is plain
//! loops, parallel over (batch, channel) planes with rayon.

pub mod executor;
pub mod ops;

pub use executor::CpuGraph;
