//! The NDT benchmark: ours (CPU reference and GPU adapter) beside PCL's NDT
//! (the peer program in `shared/peers/pcl_ndt`) on the same map, the same
//! scans and the same initial guesses, measured in one run.
//!
//! The scene is the simulator's campus: the map accumulated from 16-beam
//! sweeps every few metres along its patrol, voxel-filtered (about a million
//! points); the scans are held-out sweeps from poses drawn by the bench's
//! seed (off the mapping path, any heading), each with its own noise. Both
//! matchers get the same raw sweep voxel-filtered to the same leaf (PCL does
//! its own filtering with that leaf). A trial succeeds when the final pose is
//! within `success_m` and `success_deg` of the truth.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use sheepdog_engine::Device;
use sheepdog_robot_io::sim::world::{default_campus, World};
use sheepdog_robot_io::types::LIDAR_HEIGHT_M;

use crate::cloud::{voxel_grid, PointCloud};
use crate::error::{LocalizationError, Result};
use crate::ndt_map::{NdtMap, NdtMapConfig};
use crate::ndt_optimize::{NdtAlignConfig, NdtAligner};
use crate::ndt_score::{isometry_to_pose, pose_to_isometry, Pose6};
use crate::pcd::{write_pcd, PcdEncoding};
use crate::synthetic::{accumulate, poses_along, sweep, SweepPattern};

#[derive(Debug, Clone, PartialEq)]
pub struct NdtBenchConfig {
    /// Draws the held-out scan poses and their noise.
    pub seed: u64,
    pub scans: usize,
    /// Mapping sweeps every this many metres along the patrol.
    pub map_spacing_m: f64,
    pub map_leaf_m: f32,
    pub scan_leaf_m: f32,
    /// The timing case's initial offset (PCL's peer README: 0.94 m / 4 degrees).
    pub timing_offset_m: f64,
    pub timing_offset_deg: f64,
    /// Timed runs per scan (the median is kept).
    pub runs: usize,
    /// Basin cases (offset metres, offset degrees) and trials per case.
    pub basin: Vec<(f64, f64)>,
    pub basin_trials: usize,
    pub success_m: f64,
    pub success_deg: f64,
    /// PCL's NDT resolution (its best single resolution on this scene).
    pub pcl_resolution_m: f64,
    /// Also run the basin on the GPU adapter (slow on a software adapter).
    pub gpu_basin: bool,
}

impl Default for NdtBenchConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            scans: 4,
            map_spacing_m: 4.0,
            map_leaf_m: 0.04,
            scan_leaf_m: 0.2,
            timing_offset_m: 0.94,
            timing_offset_deg: 4.0,
            runs: 3,
            basin: vec![(0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0), (0.0, 5.0), (0.0, 10.0), (0.0, 20.0), (0.0, 30.0), (2.0, 20.0)],
            basin_trials: 8,
            success_m: 0.1,
            success_deg: 1.0,
            pcl_resolution_m: 2.0,
            gpu_basin: false,
        }
    }
}

/// The map and the held-out scans (LiDAR frame) with their true poses.
pub struct BenchScene {
    pub map: PointCloud,
    pub scans: Vec<(Pose6, Vec<[f32; 3]>)>,
}

/// The campus scene: a map from sweeps along the patrol, scans from poses
/// the seed draws within 2 m of the patrol's legs, any heading.
pub fn bench_scene(config: &NdtBenchConfig) -> Result<BenchScene> {
    let world = World::new(default_campus());
    let patrol = [[0.0, 0.0], [0.0, 35.0], [0.0, 0.0], [35.0, 0.0], [0.0, 0.0], [0.0, -35.0], [0.0, 0.0], [-35.0, 0.0], [0.0, 0.0]];
    let raw = accumulate(&world, &poses_along(&patrol, config.map_spacing_m), &SweepPattern::default());
    let map = voxel_grid(&PointCloud::from_points(raw), config.map_leaf_m)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(config.seed);
    let mut scans = Vec::with_capacity(config.scans);
    while scans.len() < config.scans {
        let leg = rng.gen_range(0..4);
        let along: f64 = rng.gen_range(3.0..30.0);
        let across: f64 = rng.gen_range(-2.0..2.0);
        let (x, y) = match leg {
            0 => (across, along),
            1 => (along, across),
            2 => (across, -along),
            _ => (-along, across),
        };
        // Not inside an obstacle.
        if world.clearance([x, y]) < 0.5 {
            continue;
        }
        let truth: Pose6 = [x, y, LIDAR_HEIGHT_M, 0.0, 0.0, rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)];
        // Noise seeds far from the mapping sweeps' (1 + pose index).
        let pattern = SweepPattern { seed: 1_000_000 + config.seed * 1000 + scans.len() as u64, ..Default::default() };
        scans.push((truth, sweep(&world, &pose_to_isometry(&truth), &pattern)));
    }
    Ok(BenchScene { map, scans })
}

/// One alignment: which matcher, of which scan, how it went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignRow {
    pub method: String,
    pub scan: usize,
    pub source_points: usize,
    pub align_ms: f64,
    pub iterations: u32,
    pub converged: bool,
    pub error_m: f64,
    pub error_deg: f64,
}

/// Success rate from one initial offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasinRow {
    pub method: String,
    pub offset_m: f64,
    pub offset_deg: f64,
    pub trials: usize,
    pub success: f64,
}

/// Medians over a method's timing rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    pub method: String,
    pub adapter: String,
    pub median_align_ms: f64,
    pub median_iterations: f64,
    pub median_error_m: f64,
    pub median_error_deg: f64,
    pub converged: usize,
    pub runs: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NdtBenchReport {
    pub seed: u64,
    pub map_points: usize,
    pub map_resolutions_m: Vec<f64>,
    pub pcl_resolution_m: f64,
    pub scans: usize,
    pub scan_leaf_m: f32,
    pub timing_offset_m: f64,
    pub timing_offset_deg: f64,
    pub success_m: f64,
    pub success_deg: f64,
    pub cpu: String,
    /// "measured", or why PCL is not beside ours.
    pub pcl: String,
    pub summary: Vec<MethodSummary>,
    /// PCL's median time over ours on the CPU backend.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speedup_cpu_vs_pcl: Option<f64>,
    pub timing: Vec<AlignRow>,
    pub basin: Vec<BasinRow>,
}

/// The pose error of `estimate` against `truth`: metres, degrees.
pub fn pose_error(estimate: &Pose6, truth: &Pose6) -> (f64, f64) {
    let d = pose_to_isometry(estimate).inverse() * pose_to_isometry(truth);
    (d.translation.vector.norm(), d.rotation.angle().to_degrees())
}

/// `truth` moved by a horizontal offset of `m` metres in direction `dir` and a yaw of `deg`.
pub fn offset_pose(truth: &Pose6, m: f64, dir: f64, deg: f64) -> Pose6 {
    let off = [m * dir.cos(), m * dir.sin(), 0.0, 0.0, 0.0, deg.to_radians()];
    isometry_to_pose(&(pose_to_isometry(truth) * pose_to_isometry(&off)))
}

/// A matcher the bench drives: aligns scan `k` from an initial pose.
trait Matcher {
    fn name(&self) -> String;
    fn align(&mut self, k: usize, init: &Pose6, runs: usize) -> Result<Option<(Pose6, u32, bool, f64, usize)>>;
}

struct Ours {
    aligner: NdtAligner,
    scans: Vec<Vec<[f32; 3]>>,
    name: String,
}

impl Matcher for Ours {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn align(&mut self, k: usize, init: &Pose6, runs: usize) -> Result<Option<(Pose6, u32, bool, f64, usize)>> {
        let scan = &self.scans[k];
        let mut times = Vec::with_capacity(runs);
        let mut last = None;
        for _ in 0..runs.max(1) {
            let t = Instant::now();
            let r = self.aligner.align(scan, init)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            last = Some(r);
        }
        Ok(last.map(|r| (r.pose, r.iterations, r.converged, median(&mut times), scan.len())))
    }
}

/// PCL's NDT through the peer program, on PCD files of the same scene.
pub struct PclPeer {
    pub binary: PathBuf,
    pub map_pcd: PathBuf,
    pub scan_pcds: Vec<PathBuf>,
    pub resolution_m: f64,
    pub leaf_m: f32,
}

/// What the peer prints (the fields the bench reads).
#[derive(Debug, Deserialize)]
struct PclOutput {
    source_points: usize,
    align_ms: f64,
    iterations: u32,
    converged: bool,
    pose: [f64; 6],
}

impl PclPeer {
    /// Runs the peer once: pose, iterations, converged, median ms, source points.
    pub fn align(&self, k: usize, init: &Pose6, runs: usize) -> Result<(Pose6, u32, bool, f64, usize)> {
        let scan = self.scan_pcds.get(k).ok_or_else(|| LocalizationError::Input(format!("PCL peer: no scan {k}")))?;
        let init_s = init.iter().map(|v| format!("{v:.9}")).collect::<Vec<_>>().join(",");
        let out = Command::new(&self.binary)
            .arg(&self.map_pcd)
            .arg(scan)
            .args(["--res", &self.resolution_m.to_string(), "--leaf", &self.leaf_m.to_string(), "--runs", &runs.max(1).to_string(), "--init", &init_s])
            .output()
            .map_err(|source| LocalizationError::Io { path: self.binary.clone(), source })?;
        if !out.status.success() {
            return Err(LocalizationError::Input(format!("{}: exit {}: {}", self.binary.display(), out.status, String::from_utf8_lossy(&out.stderr).trim())));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or("");
        let o: PclOutput = serde_json::from_str(line).map_err(|e| LocalizationError::Input(format!("{}: unreadable output {line:?}: {e}", self.binary.display())))?;
        Ok((o.pose, o.iterations, o.converged, o.align_ms, o.source_points))
    }
}

impl Matcher for PclPeer {
    fn name(&self) -> String {
        "pcl".into()
    }

    fn align(&mut self, k: usize, init: &Pose6, runs: usize) -> Result<Option<(Pose6, u32, bool, f64, usize)>> {
        PclPeer::align(self, k, init, runs).map(Some)
    }
}

/// Where the PCL peer binary is: the given path, `$SHEEPDOG_PCL_NDT`, or
/// `pcl_ndt` beside the target directory's builds; the places looked at when absent.
pub fn find_pcl(explicit: Option<&Path>) -> std::result::Result<PathBuf, Vec<PathBuf>> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    candidates.extend(explicit.map(Path::to_path_buf));
    candidates.extend(std::env::var_os("SHEEPDOG_PCL_NDT").map(PathBuf::from));
    if let Some(t) = std::env::var_os("CARGO_TARGET_DIR") {
        candidates.push(PathBuf::from(t).join("pcl_ndt"));
    }
    candidates.push(PathBuf::from("target/pcl_ndt"));
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => Err(candidates),
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Progress of a long bench, one call per alignment.
pub type Progress<'a> = &'a mut dyn FnMut(&str);

/// Runs the bench: ours on each device, PCL when `pcl` is given (its PCD
/// files are written into `work_dir`), timing and basin.
pub fn run_bench(config: &NdtBenchConfig, devices: &[Device], pcl: std::result::Result<PathBuf, String>, work_dir: &Path, progress: Progress) -> Result<NdtBenchReport> {
    progress("building the scene");
    let scene = bench_scene(config)?;
    let map = NdtMap::build(&scene.map.points, &NdtMapConfig::default())?;
    let filtered: Vec<Vec<[f32; 3]>> = scene.scans.iter().map(|(_, raw)| voxel_grid(&PointCloud::from_points(raw.clone()), config.scan_leaf_m).map(|c| c.points)).collect::<Result<_>>()?;
    let max_points = filtered.iter().map(Vec::len).max().unwrap_or(1);
    let mut matchers: Vec<(Box<dyn Matcher>, String, bool)> = Vec::new();
    for device in devices {
        let aligner = NdtAligner::new(&map, device, max_points, NdtAlignConfig::default())?;
        let basin = matches!(device, Device::Cpu) || config.gpu_basin;
        matchers.push((Box::new(Ours { aligner, scans: filtered.clone(), name: format!("ours-{}", device.backend_name()) }), device.adapter_name(), basin));
    }
    let pcl_status = match pcl {
        Ok(binary) => {
            progress("writing the PCD files for PCL");
            std::fs::create_dir_all(work_dir).map_err(|source| LocalizationError::Io { path: work_dir.to_path_buf(), source })?;
            let map_pcd = work_dir.join("bench-map.pcd");
            write_pcd(&map_pcd, &scene.map, PcdEncoding::Binary)?;
            let mut scan_pcds = Vec::new();
            for (k, (_, raw)) in scene.scans.iter().enumerate() {
                let p = work_dir.join(format!("bench-scan-{k}.pcd"));
                write_pcd(&p, &PointCloud::from_points(raw.clone()), PcdEncoding::Binary)?;
                scan_pcds.push(p);
            }
            let peer = PclPeer { binary, map_pcd, scan_pcds, resolution_m: config.pcl_resolution_m, leaf_m: config.scan_leaf_m };
            matchers.push((Box::new(peer), "PCL 1.13, single-threaded".into(), true));
            "measured".to_string()
        }
        Err(why) => why,
    };
    let mut timing = Vec::new();
    let mut basin = Vec::new();
    let mut summary = Vec::new();
    for (m, adapter, do_basin) in matchers.iter_mut() {
        let rows = time_matcher(m.as_mut(), &scene, config, progress)?;
        summary.push(summarise(&m.name(), adapter, &rows));
        timing.extend(rows);
        if *do_basin {
            basin.extend(basin_of(m.as_mut(), &scene, config, progress)?);
        }
    }
    let ms = |name: &str| summary.iter().find(|s| s.method == name).map(|s| s.median_align_ms);
    let speedup = match (ms("pcl"), ms("ours-cpu")) {
        (Some(p), Some(o)) if o > 0.0 => Some(p / o),
        _ => None,
    };
    Ok(NdtBenchReport {
        seed: config.seed,
        map_points: scene.map.len(),
        map_resolutions_m: map.config.resolutions_m.clone(),
        pcl_resolution_m: config.pcl_resolution_m,
        scans: scene.scans.len(),
        scan_leaf_m: config.scan_leaf_m,
        timing_offset_m: config.timing_offset_m,
        timing_offset_deg: config.timing_offset_deg,
        success_m: config.success_m,
        success_deg: config.success_deg,
        cpu: cpu_name(),
        pcl: pcl_status,
        summary,
        speedup_cpu_vs_pcl: speedup,
        timing,
        basin,
    })
}

fn time_matcher(m: &mut dyn Matcher, scene: &BenchScene, config: &NdtBenchConfig, progress: Progress) -> Result<Vec<AlignRow>> {
    let mut rows = Vec::new();
    for (k, (truth, _)) in scene.scans.iter().enumerate() {
        progress(&format!("{}: timing scan {k}", m.name()));
        let init = offset_pose(truth, config.timing_offset_m, 0.9 + k as f64, config.timing_offset_deg);
        if let Some((pose, iterations, converged, align_ms, source_points)) = m.align(k, &init, config.runs)? {
            let (error_m, error_deg) = pose_error(&pose, truth);
            rows.push(AlignRow { method: m.name(), scan: k, source_points, align_ms, iterations, converged, error_m, error_deg });
        }
    }
    Ok(rows)
}

/// Trials spread over the scans: directions around the circle, yaw signs alternating.
fn basin_of(m: &mut dyn Matcher, scene: &BenchScene, config: &NdtBenchConfig, progress: Progress) -> Result<Vec<BasinRow>> {
    let mut rows = Vec::new();
    let n = scene.scans.len().max(1);
    for &(offset_m, offset_deg) in &config.basin {
        progress(&format!("{}: basin {offset_m} m / {offset_deg} deg", m.name()));
        let mut ok = 0;
        for t in 0..config.basin_trials {
            let k = t % n;
            let truth = &scene.scans[k].0;
            let dir = t as f64 / config.basin_trials as f64 * std::f64::consts::TAU + 0.3;
            let sign = if t % 2 == 0 { 1.0 } else { -1.0 };
            let init = offset_pose(truth, offset_m, dir, sign * offset_deg);
            if let Some((pose, ..)) = m.align(k, &init, 1)? {
                let (em, ed) = pose_error(&pose, truth);
                ok += usize::from(em < config.success_m && ed < config.success_deg);
            }
        }
        rows.push(BasinRow { method: m.name(), offset_m, offset_deg, trials: config.basin_trials, success: ok as f64 / config.basin_trials.max(1) as f64 });
    }
    Ok(rows)
}

fn summarise(method: &str, adapter: &str, rows: &[AlignRow]) -> MethodSummary {
    let col = |f: fn(&AlignRow) -> f64| median(&mut rows.iter().map(f).collect::<Vec<_>>());
    MethodSummary {
        method: method.into(),
        adapter: adapter.into(),
        median_align_ms: col(|r| r.align_ms),
        median_iterations: col(|r| r.iterations as f64),
        median_error_m: col(|r| r.error_m),
        median_error_deg: col(|r| r.error_deg),
        converged: rows.iter().filter(|r| r.converged).count(),
        runs: rows.len(),
    }
}

/// The CPU's model name (Linux), else "unknown CPU".
pub fn cpu_name() -> String {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| s.lines().find_map(|l| l.strip_prefix("model name").and_then(|r| r.split_once(':')).map(|(_, v)| v.trim().to_string())));
    format!("{} ({cores} threads)", model.unwrap_or_else(|| "unknown CPU".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_and_errors_agree() {
        let truth = [3.0, -2.0, 0.75, 0.0, 0.0, 0.4];
        let init = offset_pose(&truth, 2.0, 0.7, 20.0);
        let (m, d) = pose_error(&init, &truth);
        assert!((m - 2.0).abs() < 1e-9 && (d - 20.0).abs() < 1e-9, "{m} {d}");
        assert_eq!(pose_error(&truth, &truth), (0.0, 0.0));
    }
}
