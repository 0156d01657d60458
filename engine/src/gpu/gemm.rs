//! The engine's best WGSL GEMM as a standalone op: the adapter's ceiling in
//! the benchmarks, and a kernel tested against the CPU SGEMM.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::error::{EngineError, Result};
use crate::gpu::context::GpuContext;
use crate::gpu::uniforms::{GemmParams, Uniform};
use crate::shaders;

/// `C = A * B` for row-major A (m x k) and B (k x n); m a multiple of 8, n of 16.
pub struct GpuGemm {
    ctx: Arc<GpuContext>,
    pub m: usize,
    pub n: usize,
    pub k: usize,
    c: wgpu::Buffer,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    _inputs: [wgpu::Buffer; 3],
}

impl GpuGemm {
    pub fn new(ctx: Arc<GpuContext>, a: &[f32], b: &[f32], m: usize, n: usize, k: usize) -> Result<Self> {
        if !m.is_multiple_of(8) || !n.is_multiple_of(16) || a.len() != m * k || b.len() != k * n {
            return Err(EngineError::Input(format!("gemm {m}x{k} * {k}x{n}: m must be a multiple of 8, n of 16, and the data must match")));
        }
        let mut a_t = vec![0.0f32; k * m];
        for i in 0..m {
            for kk in 0..k {
                a_t[kk * m + i] = a[i * k + kk];
            }
        }
        let a_buf = ctx.storage_buffer_init("gemm.a_t", bytemuck::cast_slice(&a_t));
        let b_buf = ctx.storage_buffer_init("gemm.b", bytemuck::cast_slice(b));
        let c = ctx.storage_buffer("gemm.c", (m * n * 4) as u64);
        let params = ctx.uniform_buffer("gemm.params", GemmParams { m: m as u32, n: n as u32, k: k as u32, _pad: 0 }.words());
        let pipeline = ctx.pipeline(shaders::GEMM)?;
        let bind_group = ctx.bind_group(&pipeline, "gemm", &[&a_buf, &b_buf, &c, &params]);
        Ok(Self { ctx, m, n, k, c, pipeline, bind_group, _inputs: [a_buf, b_buf, params] })
    }

    fn encode(&self, repeats: usize) -> wgpu::CommandEncoder {
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            for _ in 0..repeats {
                pass.dispatch_workgroups(((self.n / 16) as u32).div_ceil(64), (self.m / 8) as u32, 1);
            }
        }
        encoder
    }

    pub fn run(&self) -> Result<Vec<f32>> {
        let out = self.ctx.submit_and_read(self.encode(1), &[(&self.c, (self.m * self.n * 4) as u64)])?;
        Ok(bytemuck::pod_collect_to_vec(&out[0]))
    }

    /// Median wall time of one GEMM over `runs` submissions (after a warm-up).
    pub fn time(&self, runs: usize) -> Result<Duration> {
        self.run()?;
        let mut times = Vec::with_capacity(runs);
        for _ in 0..runs {
            let start = Instant::now();
            self.ctx.submit_and_read(self.encode(1), &[(&self.c, 16)])?;
            times.push(start.elapsed());
        }
        times.sort();
        Ok(times[times.len() / 2])
    }
}
