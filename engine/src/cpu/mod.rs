//! The CPU backend: the reference every WGSL kernel is tested against, and
//! the fallback where no GPU adapter exists. Convolutions take the kernel
//! [`crate::kernel::choose_cpu`] picks: direct depthwise, or im2col + GEMM
//! (matrixmultiply, or the packed AVX2 / AVX-512 micro-kernel of [`gemm`]
//! when `SHEEPDOG_CPU_GEMM=packed` asks for it); everything else is plain loops, parallel over (batch,
//! channel) planes with rayon's pool (sized once, one thread per core).

pub mod executor;
pub mod gemm;
pub mod ops;
pub mod simd;

pub use executor::CpuGraph;
