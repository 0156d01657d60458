//! Benchmarks of the engine, shared by `sheepdog bench` and `cargo bench`:
//! every row carries ours beside the adapter's own ceiling measured in the
//! same run (the engine's best GEMM on large square matrices).

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::device::Device;
use crate::error::Result;
use crate::gpu::gemm::GpuGemm;
use crate::{DetectConfig, Detector};

#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub adapter: String,
    pub backend: String,
    pub model: String,
    pub size: usize,
    pub batch: usize,
    pub median_ms: f64,
    pub gflops: f64,
    pub ceiling_gflops: f64,
}

impl BenchRow {
    pub fn table_header() -> String {
        format!(
            "{:<44} {:<7} {:<22} {:>5} {:>5} {:>11} {:>8} {:>9} {:>6}",
            "adapter", "backend", "model", "size", "batch", "median ms", "GFLOP/s", "ceiling", "% ceil"
        )
    }
    pub fn table_line(&self) -> String {
        format!(
            "{:<44} {:<7} {:<22} {:>5} {:>5} {:>11.1} {:>8.2} {:>9.2} {:>5.0}%",
            truncate(&self.adapter, 44),
            self.backend,
            truncate(&self.model, 22),
            self.size,
            self.batch,
            self.median_ms,
            self.gflops,
            self.ceiling_gflops,
            100.0 * self.gflops / self.ceiling_gflops.max(1e-9)
        )
    }
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n { s.to_string() } else { s.chars().take(n - 1).chain(['~']).collect() }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

/// GFLOP/s of the backend's best GEMM on `n x n x n` (WGSL on a GPU adapter,
/// the blocked multi-threaded SGEMM on the CPU).
pub fn gemm_ceiling(device: &Device, n: usize, runs: usize) -> Result<f64> {
    let a = vec![0.5f32; n * n];
    let b = vec![0.25f32; n * n];
    let t = match device {
        Device::Gpu(ctx) => GpuGemm::new(ctx.clone(), &a, &b, n, n, n)?.time(runs)?,
        Device::Cpu => {
            let mut c = vec![0.0f32; n * n];
            crate::cpu::ops::sgemm_parallel(&a, &b, &mut c, n, n, n);
            median(
                (0..runs)
                    .map(|_| {
                        let start = Instant::now();
                        crate::cpu::ops::sgemm_parallel(&a, &b, &mut c, n, n, n);
                        start.elapsed()
                    })
                    .collect(),
            )
        }
    };
    Ok(2.0 * (n * n * n) as f64 / t.as_secs_f64() / 1e9)
}

/// Times the detector network alone (input upload, all layers, decode and
/// readback) on a batch of `batch` images of `size` x `size`.
pub fn bench_detect(device: &Device, model: &Path, size: usize, batch: usize, runs: usize, progress: &dyn Fn(usize)) -> Result<BenchRow> {
    let det = Detector::load_yolov8(device.clone(), model, DetectConfig { size, ..Default::default() })?;
    let graph = det.network_graph(batch)?;
    let flops = graph.conv_flops();
    let mut compiled = device.compile(&graph)?;
    let input: Vec<f32> = (0..batch * 3 * size * size).map(|i| (i % 251) as f32 / 251.0).collect();
    let bytes: &[u8] = bytemuck::cast_slice(&input);
    compiled.run(&[bytes])?; // warm-up: pipelines, first-touch allocations
    let mut times = Vec::with_capacity(runs);
    for i in 0..runs {
        let start = Instant::now();
        compiled.run(&[bytes])?;
        times.push(start.elapsed());
        progress(i + 1);
    }
    let t = median(times);
    let ceiling = gemm_ceiling(device, 1024, 5)?;
    Ok(BenchRow {
        adapter: device.adapter_name(),
        backend: device.backend_name().into(),
        model: det.model_name().to_string(),
        size,
        batch,
        median_ms: t.as_secs_f64() * 1e3,
        gflops: flops / t.as_secs_f64() / 1e9,
        ceiling_gflops: ceiling,
    })
}
