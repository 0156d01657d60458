//! Benchmarks of the engine, shared by `sheepdog bench` and `cargo bench`:
//! every row carries ours beside the adapter's own ceiling measured in the
//! same run (the engine's best GEMM on large square matrices).

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::device::Device;
use crate::error::Result;
use crate::gpu::gemm::GpuGemm;
use crate::kernel::ProfileEntry;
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
    /// Convolutions alone: their FLOPs over their time, taken as the median
    /// run's latency times the convolutions' share of a profiled run (the
    /// profile waits for every dispatch separately, which inflates each by
    /// a fixed cost; scaling by the share rather than using the profiled
    /// times keeps that cost out).
    pub conv_gflops: f64,
    /// The first peer measured in the same run (onnxruntime for ONNX
    /// models, OpenVINO for YOLOv8n); every peer is in `peers`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peer_median_ms: Option<f64>,
    /// Rounds of ours and every peer alternated (each round: `runs` runs of
    /// ours, then `runs` of each peer); `median_ms` and each peer's figure
    /// are the smallest of their rounds' medians, the round least disturbed
    /// by the rest of a shared machine.
    pub rounds: usize,
    /// Every peer measured in the same run, same threads, same input shape.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub peers: Vec<PeerTiming>,
    /// The whole detection as `sheepdog detect` runs it, on real camera
    /// pictures: letterbox, network, decode, readback and NMS (median ms).
    /// `median_ms` above is the network alone on a letterboxed tensor.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_to_end_ms: Option<f64>,
    /// What the end-to-end row ran on (picture and size, detections found).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_to_end_input: Option<String>,
}

impl BenchRow {
    pub fn table_header() -> String {
        format!(
            "{:<44} {:<7} {:<22} {:>5} {:>5} {:>10} {:>8} {:>8} {:>8} {:>7} {:>9}",
            "adapter", "backend", "model", "size", "batch", "median ms", "GFLOP/s", "conv GF", "ceiling", "conv %", "peer ms"
        )
    }
    pub fn table_line(&self) -> String {
        let peer = if self.peers.is_empty() { "-".to_string() } else { self.peers.iter().map(|p| format!("{:.1}", p.median_ms)).collect::<Vec<_>>().join("/") };
        format!(
            "{:<44} {:<7} {:<22} {:>5} {:>5} {:>10.1} {:>8.2} {:>8.2} {:>8.2} {:>6.0}% {:>9}",
            truncate(&self.adapter, 44),
            self.backend,
            truncate(&self.model, 22),
            self.size,
            self.batch,
            self.median_ms,
            self.gflops,
            self.conv_gflops,
            self.ceiling_gflops,
            100.0 * self.conv_gflops / self.ceiling_gflops.max(1e-9),
            peer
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

/// Median time of `runs` runs of `graph` (after one warm-up run) and its conv FLOPs.
/// With `rounds` > 1 (or peers), ours and every peer are alternated
/// `rounds` times and the smallest median of each side is kept.
fn time_graph(device: &Device, graph: &crate::Graph, runs: usize, rounds: usize, peers: &[Peer], progress: &dyn Fn(usize)) -> Result<(Duration, f64, f64, Vec<PeerTiming>)> {
    let flops = graph.conv_flops();
    let mut compiled = device.compile(graph)?;
    let n = graph.shape(graph.inputs[0]).numel();
    let input: Vec<f32> = (0..n).map(|i| (i % 251) as f32 / 251.0).collect();
    let bytes: &[u8] = bytemuck::cast_slice(&input);
    compiled.run(&[bytes])?; // warm-up: pipelines, first-touch allocations
    let mut best: Option<Duration> = None;
    let mut peer_best: Vec<Option<PeerTiming>> = vec![None; peers.len()];
    for round in 0..rounds.max(1) {
        let mut times = Vec::with_capacity(runs);
        for i in 0..runs {
            let start = Instant::now();
            compiled.run(&[bytes])?;
            times.push(start.elapsed());
            progress(round * runs + i + 1);
        }
        let t = median(times);
        best = Some(best.map_or(t, |b| b.min(t)));
        for (peer, slot) in peers.iter().zip(&mut peer_best) {
            if let Some(p) = peer.time(runs) {
                if slot.as_ref().is_none_or(|b| p.median_ms < b.median_ms) {
                    *slot = Some(p);
                }
            }
        }
    }
    let profile = compiled.profile(&[bytes])?;
    let conv: f64 = profile.iter().filter(|e| e.op == "conv2d").map(|e| e.time.as_secs_f64()).sum();
    let all: f64 = profile.iter().map(|e| e.time.as_secs_f64()).sum();
    log_profile(&profile);
    let t = best.unwrap_or_default();
    let conv_time = t.as_secs_f64() * conv / all.max(1e-12);
    Ok((t, flops, flops / conv_time.max(1e-12) / 1e9, peer_best.into_iter().flatten().collect()))
}

/// The profile in the log (`--log sheepdog_engine=debug` for the time per
/// op kind, `trace` for every node): where to look before optimising.
fn log_profile(profile: &[ProfileEntry]) {
    let mut per_op: Vec<(&'static str, f64, usize)> = Vec::new();
    for e in profile {
        let (op, ms) = (&e.op, e.time.as_secs_f64() * 1e3);
        tracing::trace!(node = e.label.as_str(), op, kernel = e.kernel, ms, "profiled node");
        match per_op.iter_mut().find(|(o, _, _)| o == op) {
            Some(e) => {
                e.1 += ms;
                e.2 += 1;
            }
            None => per_op.push((op, ms, 1)),
        }
    }
    per_op.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (op, ms, nodes) in per_op {
        tracing::debug!(op, ms, nodes, "profile per op (each dispatch waited for on its own)");
    }
}

/// One profiled run of a network (after a warm-up): per node the kernel
/// that ran, its FLOPs and time, and per kernel the totals.
pub fn profile_graph(device: &Device, graph: &crate::Graph) -> Result<Vec<ProfileEntry>> {
    let mut compiled = device.compile(graph)?;
    let n = graph.shape(graph.inputs[0]).numel();
    let input: Vec<f32> = (0..n).map(|i| (i % 251) as f32 / 251.0).collect();
    let bytes: &[u8] = bytemuck::cast_slice(&input);
    compiled.run(&[bytes])?;
    compiled.profile(&[bytes])
}

/// The profile of a detector network on a batch of `batch`.
pub fn profile_detect(device: &Device, model: &Path, size: usize, batch: usize) -> Result<Vec<ProfileEntry>> {
    let det = Detector::load(device.clone(), model, DetectConfig { size, ..Default::default() })?;
    profile_graph(device, &det.network_graph(batch)?)
}

/// The profile of the re-id network on a batch of `batch` crops.
pub fn profile_embed(device: &Device, model: &Path, batch: usize) -> Result<Vec<ProfileEntry>> {
    let emb = crate::Embedder::load(device.clone(), model)?;
    profile_graph(device, &emb.network_graph(batch)?)
}

/// A profile as text: one line per node (time, kernel, FLOPs, GFLOP/s),
/// then the totals per (op, kernel), largest first.
pub fn profile_table(profile: &[ProfileEntry]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "{:<40} {:<15} {:<16} {:>9} {:>9} {:>8}", "node", "op", "kernel", "ms", "MFLOP", "GFLOP/s");
    for e in profile {
        let _ = writeln!(s, "{:<40} {:<15} {:<16} {:>9.3} {:>9.2} {:>8.2}", truncate(&e.label, 40), e.op, e.kernel, e.time.as_secs_f64() * 1e3, e.flops / 1e6, e.gflops_per_s());
    }
    let mut per: Vec<(&str, &str, f64, f64, usize)> = Vec::new();
    for e in profile {
        match per.iter_mut().find(|p| p.0 == e.op && p.1 == e.kernel) {
            Some(p) => {
                p.2 += e.time.as_secs_f64();
                p.3 += e.flops;
                p.4 += 1;
            }
            None => per.push((e.op, e.kernel, e.time.as_secs_f64(), e.flops, 1)),
        }
    }
    per.sort_by(|a, b| b.2.total_cmp(&a.2));
    let total: f64 = per.iter().map(|p| p.2).sum();
    let _ = writeln!(s, "\n{:<15} {:<16} {:>6} {:>9} {:>6} {:>9} {:>8}", "op", "kernel", "nodes", "ms", "share", "MFLOP", "GFLOP/s");
    for (op, kernel, t, f, n) in &per {
        let gf = if *t > 0.0 { f / t / 1e9 } else { 0.0 };
        let _ = writeln!(s, "{op:<15} {kernel:<16} {n:>6} {:>9.3} {:>5.1}% {:>9.1} {gf:>8.2}", t * 1e3, 100.0 * t / total.max(1e-12), f / 1e6);
    }
    let _ = writeln!(s, "total {:.3} ms over {} nodes (each node timed on its own)", total * 1e3, profile.len());
    s
}

/// One peer's figure from the same run.
#[derive(Clone, Debug, Serialize)]
pub struct PeerTiming {
    /// Name, version, device and threads, as the peer reports them.
    pub peer: String,
    /// Median of one round of `runs` batches.
    pub median_ms: f64,
}

/// A peer program that times the same network on the same thread count:
/// one of the scripts in `benches/peers/`, which print one JSON line.
#[derive(Clone, Debug)]
pub struct Peer {
    script: &'static str,
    model: std::path::PathBuf,
    batch: usize,
    size: usize,
}

impl Peer {
    /// The peers that can run `model`: onnxruntime for ONNX files, OpenVINO
    /// (f32 precision hint) for ONNX files and for YOLOv8's safetensors,
    /// which its script rebuilds with OpenVINO's opset and checks against
    /// the shared float64 golden before timing.
    pub fn for_model(model: &Path, batch: usize, size: usize) -> Vec<Peer> {
        let ext = model.extension().and_then(|e| e.to_str()).unwrap_or("");
        let yolov8 = ext == "safetensors" && model.file_name().and_then(|f| f.to_str()).is_some_and(|f| f.contains("yolov8"));
        let scripts: &[&'static str] = match ext {
            "onnx" => &["onnxruntime_peer.py", "openvino_peer.py"],
            _ if yolov8 => &["openvino_peer.py"],
            _ => &[],
        };
        scripts.iter().map(|&script| Peer { script, model: model.to_path_buf(), batch, size }).collect()
    }

    /// One round of `runs` timed batches (after the peer's own warm-up);
    /// `None`, with the reason in the log, when the peer is not installed
    /// or failed.
    pub fn time(&self, runs: usize) -> Option<PeerTiming> {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../benches/peers").join(self.script);
        let threads = rayon::current_num_threads();
        let golden = sheepdog_robot_io::shared_dir().join("golden");
        let out = std::process::Command::new("python3")
            .arg(&script)
            .arg(&self.model)
            .args(["--batch", &self.batch.to_string(), "--runs", &runs.to_string(), "--threads", &threads.to_string()])
            .args(["--size", &self.size.to_string()])
            .arg("--golden")
            .arg(&golden)
            .output();
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                tracing::warn!("peer {} unavailable: python3: {e}", self.script);
                return None;
            }
        };
        let v: serde_json::Value = match serde_json::from_slice(&out.stdout) {
            Ok(v) => v,
            Err(e) => {
                tracing::warn!("peer {} printed no JSON ({e}): {}", self.script, String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""));
                return None;
            }
        };
        if let Some(err) = v.get("error").and_then(|e| e.as_str()) {
            tracing::warn!("peer {} unavailable: {err}", self.script);
            return None;
        }
        Some(PeerTiming { peer: v["peer"].as_str()?.to_string(), median_ms: v["median_ms"].as_f64()? })
    }
}

fn row(device: &Device, model: String, size: usize, batch: usize, rounds: usize, (t, flops, conv_gflops, peers): (Duration, f64, f64, Vec<PeerTiming>)) -> Result<BenchRow> {
    let ceiling = gemm_ceiling(device, 1024, 5)?;
    Ok(BenchRow {
        adapter: device.adapter_name(),
        backend: device.backend_name().into(),
        model,
        size,
        batch,
        median_ms: t.as_secs_f64() * 1e3,
        gflops: flops / t.as_secs_f64() / 1e9,
        ceiling_gflops: ceiling,
        conv_gflops,
        peer: peers.first().map(|p| p.peer.clone()),
        peer_median_ms: peers.first().map(|p| p.median_ms),
        rounds: rounds.max(1),
        peers,
        end_to_end_ms: None,
        end_to_end_input: None,
    })
}

/// Times a detector network alone (input upload, all layers, decode and
/// readback) on a batch of `batch` images of `size` x `size` (ONNX
/// detectors bring their own size).
///
/// `peers`: also time the peers of [`Peer::for_model`], alternated with ours
/// over `rounds` rounds.
#[allow(clippy::too_many_arguments)]
pub fn bench_detect(device: &Device, model: &Path, size: usize, batch: usize, runs: usize, rounds: usize, peers: bool, progress: &dyn Fn(usize)) -> Result<BenchRow> {
    let det = Detector::load(device.clone(), model, DetectConfig { size, ..Default::default() })?;
    let size = det.config.size;
    let peers = if peers { Peer::for_model(model, batch, size) } else { Vec::new() };
    let timing = time_graph(device, &det.network_graph(batch)?, runs, rounds, &peers, progress)?;
    row(device, det.model_name().to_string(), size, batch, rounds, timing)
}

/// Median milliseconds of the whole detection on `images` (one batch), as
/// `sheepdog detect` runs it: letterbox and network on the device, decode,
/// readback and NMS; and the detections found (a check that the pictures
/// held something to suppress). One warm-up run first.
pub fn time_detect_end_to_end(device: &Device, model: &Path, size: usize, images: &[&image::RgbaImage], runs: usize) -> Result<(f64, usize)> {
    let mut det = Detector::load(device.clone(), model, DetectConfig { size, ..Default::default() })?;
    let found: usize = det.detect(images)?.iter().map(Vec::len).sum();
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let start = Instant::now();
        det.detect(images)?;
        times.push(start.elapsed());
    }
    Ok((median(times).as_secs_f64() * 1e3, found))
}

/// Times the re-id network on a batch of `batch` crops (`size` is the crop
/// height; OSNet's crops are 256 x 128).
pub fn bench_embed(device: &Device, model: &Path, batch: usize, runs: usize, rounds: usize, peers: bool, progress: &dyn Fn(usize)) -> Result<BenchRow> {
    let emb = crate::Embedder::load(device.clone(), model)?;
    let peers = if peers { Peer::for_model(model, batch, emb.height) } else { Vec::new() };
    let timing = time_graph(device, &emb.network_graph(batch)?, runs, rounds, &peers, progress)?;
    row(device, emb.model_name().to_string(), emb.height, batch, rounds, timing)
}

/// One projection benchmark row: `points` random points around the robot
/// into four 640x480 cameras at 90 degrees (upload, project, readback of the
/// box depths; and again with the depth images).
#[derive(Clone, Debug, Serialize)]
pub struct ProjectionRow {
    pub adapter: String,
    pub backend: String,
    pub points: usize,
    pub cameras: usize,
    pub boxes: usize,
    pub median_ms: f64,
    /// With the four depth images read back as well.
    pub with_depth_images_ms: f64,
    /// The CPU reference on the same input, same run.
    pub cpu_reference_ms: f64,
}

pub fn bench_projection(device: &Device, points: usize, runs: usize) -> Result<ProjectionRow> {
    use crate::projection::{project_cpu, ProjectionBox, ProjectionCamera, Projector};
    let cams: Vec<ProjectionCamera> = (0..4)
        .map(|i| {
            let (s, c) = (i as f32 * std::f32::consts::FRAC_PI_2).sin_cos();
            let fx = 320.0 / 40f32.to_radians().tan();
            ProjectionCamera {
                width: 640, height: 480, fx, fy: fx, cx: 320.0, cy: 240.0,
                k1: -0.05, k2: 0.01, k3: 0.0, p1: 0.001, p2: -0.0005,
                camera_from_lidar: [[s, -c, 0.0, 0.0], [0.0, 0.0, -1.0, -0.25], [c, s, 0.0, 0.0]],
                near: 0.2,
            }
        })
        .collect();
    // A deterministic cloud: 16 rings around the sensor at ranges 2-30 m.
    let pts: Vec<[f32; 3]> = (0..points)
        .map(|i| {
            let az = i as f32 * 0.013;
            let ring = (i % 16) as f32;
            let r = 2.0 + (i * 7919 % 2800) as f32 / 100.0;
            let el = (-15.0 + 2.0 * ring).to_radians();
            [r * el.cos() * az.cos(), r * el.cos() * az.sin(), r * el.sin()]
        })
        .collect();
    let boxes: Vec<ProjectionBox> = (0..16).map(|i| ProjectionBox { camera: i % 4, xyxy: [40.0 * (i / 4) as f32, 100.0, 40.0 * (i / 4) as f32 + 120.0, 400.0] }).collect();
    let mut projector = Projector::new(device, &cams, points, boxes.len(), 2048)?;
    projector.project(&pts, &boxes)?;
    let time = |f: &mut dyn FnMut() -> Result<()>| -> Result<f64> {
        let mut t = Vec::with_capacity(runs);
        for _ in 0..runs {
            let start = Instant::now();
            f()?;
            t.push(start.elapsed());
        }
        Ok(median(t).as_secs_f64() * 1e3)
    };
    let ours = time(&mut || projector.project_with(&pts, &boxes, false).map(|_| ()))?;
    let with_images = time(&mut || projector.project(&pts, &boxes).map(|_| ()))?;
    let reference = time(&mut || project_cpu(&pts, &cams, &boxes, 2048).map(|_| ()))?;
    Ok(ProjectionRow { adapter: device.adapter_name(), backend: device.backend_name().into(), points, cameras: 4, boxes: boxes.len(), median_ms: ours, with_depth_images_ms: with_images, cpu_reference_ms: reference })
}
