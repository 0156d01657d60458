//! The NDT localiser: the robot's pose on a map at every LiDAR sweep.
//!
//! Between sweeps the estimate moves with the Laikago's odometry. At a
//! sweep the odometry's increment since the last sweep is the prior; the
//! sweep (deskewed with the measured body velocity, into the robot frame
//! through the LiDAR mount, cropped, without the returns of the people the
//! perception last saw, voxel-filtered) is aligned by NDT against the map
//! from that prior. A match is taken only when it is healthy: converged,
//! its NVTL above a floor, and its correction within what the odometry's
//! uncertainty since the last good match allows. Otherwise the match is
//! counted as a divergence, the estimate stays on odometry and reports
//! itself unhealthy. Besides each match's own correction, the corrections
//! of the last second are summed: a matcher that keeps pulling one way
//! (the robot carried along a corridor, where every sweep fits nearly as
//! well 5 m on) is refused too. A refused match makes the localiser lost
//! (the robot was carried away, slipped badly, or the map changed) and the
//! next sweep confirms or clears it by re-localising: a correlative search
//! of the 2D obstacle points over a window around the odometry's estimate,
//! NDT from the best few hypotheses, the best converged one taken when its
//! NVTL is high (the estimate itself again, after a false alarm).

use std::sync::{Arc, Mutex};
use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};
use sheepdog_engine::Device;
use sheepdog_localization::{voxel_grid, NdtAlignConfig, NdtAligner, NdtMap, NdtResult, PointCloud, SearchWindow};
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::{LidarSweep, Pose2};

use crate::stages::{compose, wrap_angle, Localiser, LocaliserReport, PoseEstimate};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NdtLocaliserConfig {
    /// The sweep is voxel-filtered to this leaf before matching, metres.
    pub scan_leaf_m: f32,
    /// Returns nearer than this (the robot's own body) or farther are dropped, metres.
    pub min_range_m: f32,
    pub max_range_m: f32,
    /// Returns within this horizontal distance of a person the perception saw are dropped, metres.
    pub people_clearance_m: f64,
    /// A match whose NVTL (finest resolution) is below this is not trusted.
    pub min_nvtl: f64,
    /// A correction beyond this many of the odometry's sigmas is a divergence.
    pub jump_sigmas: f64,
    /// The odometry's sigma since the last good match: a floor plus a share
    /// of the distance walked (translation, metres); a floor plus shares of
    /// the rotation and of the distance (heading, radians).
    pub odom_sigma_floor_m: f64,
    pub odom_sigma_per_m: f64,
    pub odom_yaw_sigma_floor_rad: f64,
    pub odom_yaw_sigma_per_rad: f64,
    pub odom_yaw_sigma_per_m: f64,
    /// A match whose NVTL falls below this share of the recent matches'
    /// (an average over about `nvtl_memory` sweeps) is refused: the scene
    /// stopped fitting the map where the estimate is (the robot was carried
    /// away); 0 turns the test off.
    pub nvtl_drop_ratio: f64,
    pub nvtl_memory: f64,
    /// The same test on the NVTL of the sweep's obstacle points alone (at
    /// least `obstacle_min_z_m` above the ground, robot frame): the ground
    /// fits a planar match anywhere on a flat campus, so the whole sweep's
    /// NVTL barely drops after a kidnap while its walls and posts no
    /// longer fit. A match whose obstacle NVTL is below
    /// `obstacle_nvtl_drop_ratio` of the recent matches' (running mean over
    /// about `nvtl_memory` sweeps) is refused; 0 turns the test off.
    pub obstacle_min_z_m: f32,
    pub obstacle_nvtl_drop_ratio: f64,
    /// The taken corrections of the last `drift_window` sweeps, summed as
    /// world-frame vectors: beyond `drift_max_m` the matcher keeps pulling
    /// the estimate one way against the odometry (the robot was carried
    /// along a corridor, where each sweep's correction alone looks small)
    /// and the match is refused. 0 sweeps turns the test off.
    pub drift_window: usize,
    pub drift_max_m: f64,
    /// This many refused matches in a row and the localiser is lost (the
    /// next sweep re-localises: a search around the estimate that finds the
    /// estimate itself again when the refusal was a false alarm).
    pub lost_after: u32,
    /// Re-localisation: the search window around the odometry's estimate
    /// (half-widths, metres and radians), hypotheses refined by NDT, and
    /// the NVTL the best one needs.
    pub reinit_half_xy_m: f64,
    pub reinit_half_yaw_rad: f64,
    pub reinit_yaw_step_rad: f64,
    pub reinit_hypotheses: usize,
    pub reinit_min_nvtl: f64,
    /// The optimiser's settings (the prior is close: no yaw or correlative
    /// search, no 2 m layer); the three fields below are copied into it by
    /// [`NdtLocaliserConfig::apply_align_settings`] (settings read from text).
    #[serde(skip)]
    pub align: NdtAlignConfig,
    pub align_coarsest_m: f64,
    pub align_max_iterations: u32,
    /// DIRECT1 (the point's voxel only) instead of DIRECT7.
    pub align_direct1: bool,
    /// Solve for x, y and yaw only (z, roll, pitch stay at the ground's):
    /// the estimate keeps only those, and a free pitch pulls x along on a
    /// map taken from a single pass (see `NdtAlignConfig::planar`).
    pub align_planar: bool,
    /// Score over the thread pool on the CPU backend (false: on the
    /// localiser's own thread; see `NdtAlignConfig::cpu_parallel`).
    pub align_cpu_parallel: bool,
}

impl NdtLocaliserConfig {
    /// Copies the `align_*` fields into `align`.
    pub fn apply_align_settings(&mut self) {
        self.align.coarsest_resolution_m = self.align_coarsest_m;
        self.align.max_iterations = self.align_max_iterations;
        self.align.planar = self.align_planar;
        self.align.cpu_parallel = self.align_cpu_parallel;
        self.align.nvtl_above_z_m = self.obstacle_min_z_m;
        self.align.neighbours = if self.align_direct1 { sheepdog_engine::ndt::NdtNeighbours::Direct1 } else { sheepdog_engine::ndt::NdtNeighbours::Direct7 };
    }
}

impl Default for NdtLocaliserConfig {
    fn default() -> Self {
        Self {
            // 0.4 m and no 1 m layer: on seed 3 (20 s) the same RMSE as
            // 0.25 m with the 1 m layer (0.0953 against 0.0952 m), 5,700
            // points instead of 8,200, 3 Newton iterations instead of 5,
            // CPU time per sweep 24 ms instead of 55 (loaded machine).
            scan_leaf_m: 0.4,
            min_range_m: 0.8,
            max_range_m: 60.0,
            people_clearance_m: 0.5,
            min_nvtl: 0.15,
            jump_sigmas: 4.0,
            odom_sigma_floor_m: 0.05,
            odom_sigma_per_m: 0.1,
            odom_yaw_sigma_floor_rad: 0.5f64.to_radians(),
            odom_yaw_sigma_per_rad: 0.05,
            odom_yaw_sigma_per_m: 0.5f64.to_radians(),
            nvtl_drop_ratio: 0.0,
            nvtl_memory: 20.0,
            obstacle_min_z_m: 0.3,
            obstacle_nvtl_drop_ratio: 0.0,
            drift_window: 10,
            drift_max_m: 0.25,
            lost_after: 1,
            reinit_half_xy_m: 10.0,
            reinit_half_yaw_rad: 45f64.to_radians(),
            reinit_yaw_step_rad: 0.5f64.to_radians(),
            reinit_hypotheses: 4,
            reinit_min_nvtl: 0.25,
            align: NdtAlignConfig { yaw_search_rad: 0.0, correlative_xy_m: 0.0, correlative_yaw_rad: 0.0, max_iterations: 20, coarsest_resolution_m: 0.5, planar: true, cpu_parallel: false, nvtl_above_z_m: 0.3, ..Default::default() },
            align_coarsest_m: 0.5,
            align_max_iterations: 20,
            align_direct1: false,
            align_planar: true,
            align_cpu_parallel: false,
        }
    }
}

/// Why a sweep's match was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Rejection {
    NotConverged,
    LowNvtl,
    /// NVTL well below the recent matches'.
    NvtlDrop,
    /// The obstacle points' NVTL well below the recent matches'.
    ObstacleNvtlDrop,
    /// The recent corrections add up beyond `drift_max_m`.
    Drift,
    Jump,
}

/// The localiser's account of losing and finding itself, shared with
/// whoever holds a handle (the loop owns the localiser itself).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RelocalisationStats {
    /// Times the localiser declared itself lost.
    pub lost: u64,
    /// Re-localisations taken.
    pub recoveries: u64,
    /// Sweeps spent searching while lost.
    pub searches: u64,
    /// (time lost, time recovered) per episode, seconds.
    pub episodes: Vec<(f64, Option<f64>)>,
    /// CPU time of each sweep's matching over all the process's threads,
    /// milliseconds (Linux; empty elsewhere): what a sweep costs without
    /// the other programs a shared machine runs beside it.
    pub cpu_ms_per_scan: Vec<f64>,
    /// The same on the localiser's own thread alone (the whole cost when
    /// the scorer runs on it, `align_cpu_parallel` off).
    pub thread_cpu_ms_per_scan: Vec<f64>,
    /// One record per sweep: what the match saw and what it cost.
    pub trace: Vec<SweepTrace>,
}

/// One sweep's match as the localiser saw it (for the evaluation's
/// break-down of the error, the detection signal and the time per stage).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SweepTrace {
    pub time_s: f64,
    /// Returns in range, returns dropped as on people, points matched (after the voxel filter).
    pub in_range: usize,
    pub on_people: usize,
    pub matched_points: usize,
    /// Finest-layer NVTL of the match (0 when none ran), the same over the
    /// obstacle points alone, and Newton iterations.
    pub nvtl: f64,
    pub obstacle_nvtl: f64,
    pub iterations: u32,
    /// Wall time of the scan preparation and of the alignment, milliseconds.
    pub prepare_ms: f64,
    pub align_ms: f64,
    /// CPU time of the same two stages on the localiser's thread,
    /// milliseconds (Linux; 0 elsewhere): what they cost on a loaded
    /// machine (with the scorer on that thread, all of it).
    pub prepare_cpu_ms: f64,
    pub align_cpu_ms: f64,
    pub rejected: Option<Rejection>,
    /// The correction the match asked for against the propagated estimate (metres, radians).
    pub correction_m: f64,
    pub correction_rad: f64,
    pub lost: bool,
}

/// The CPU time all threads of this process have used, nanoseconds
/// (`/proc/self/task/*/schedstat`, Linux); None where it cannot be read.
pub fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        let Ok(text) = std::fs::read_to_string(path) else { continue };
        total += text.split_ascii_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

/// The CPU time the calling thread has used, nanoseconds
/// (`/proc/thread-self/schedstat`, Linux); None where it cannot be read.
pub fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_ascii_whitespace().next()?.parse::<u64>().ok()
}

/// The odometry's travel since the last good match: what its uncertainty grows with.
#[derive(Debug, Clone, Copy, Default)]
struct DeadReckoning {
    distance_m: f64,
    rotation_rad: f64,
}

pub struct NdtLocaliser {
    aligner: NdtAligner,
    robot_from_lidar: Isometry3<f64>,
    config: NdtLocaliserConfig,
    pose_world: Pose2,
    last_odom: Option<Pose2>,
    /// The body velocity the Laikago last measured (forward, side, yaw rate): deskews the sweep.
    velocity: [f64; 3],
    since_fix: DeadReckoning,
    healthy: bool,
    stamp: f64,
    report: LocaliserReport,
    last_result: Option<NdtResult>,
    last_rejection: Option<Rejection>,
    refused_in_row: u32,
    lost: bool,
    /// The NVTL of recent taken matches (running mean), once there is
    /// one; the same of their obstacle points.
    nvtl_recent: Option<f64>,
    obstacle_nvtl_recent: Option<f64>,
    /// World-frame corrections of the last taken matches (newest last).
    corrections: std::collections::VecDeque<[f64; 2]>,
    stats: Arc<Mutex<RelocalisationStats>>,
}

impl NdtLocaliser {
    /// A localiser on `map` (scoring on `device`: GPU adapter or CPU
    /// reference) from a known start pose.
    pub fn new(map: &NdtMap, device: &Device, start_world: Pose2, robot_from_lidar: Isometry3<f64>, config: NdtLocaliserConfig) -> sheepdog_localization::Result<Self> {
        // A sweep of the RS-16 has at most 16 x 2,000 returns.
        let aligner = NdtAligner::new(map, device, 40_000, config.align)?;
        let report = LocaliserReport { kind: "ndt".into(), backend: aligner.backend().into(), ..Default::default() };
        Ok(Self {
            aligner,
            robot_from_lidar,
            config,
            pose_world: start_world,
            last_odom: None,
            velocity: [0.0; 3],
            since_fix: DeadReckoning::default(),
            healthy: false,
            stamp: 0.0,
            report,
            last_result: None,
            last_rejection: None,
            refused_in_row: 0,
            lost: false,
            nvtl_recent: None,
            obstacle_nvtl_recent: None,
            corrections: std::collections::VecDeque::new(),
            stats: Arc::default(),
        })
    }

    /// A handle on the lost / recovered account, readable after the loop took the localiser.
    pub fn stats(&self) -> Arc<Mutex<RelocalisationStats>> {
        self.stats.clone()
    }

    /// Whether the localiser considers itself lost (re-localising at every sweep).
    pub fn is_lost(&self) -> bool {
        self.lost
    }

    fn with_stats(&self, f: impl FnOnce(&mut RelocalisationStats)) {
        match self.stats.lock() {
            Ok(mut s) => f(&mut s),
            Err(poisoned) => f(&mut poisoned.into_inner()),
        }
    }

    /// A localiser on the map of a PCD (its NDT voxels cached beside it).
    pub fn from_pcd(path: &std::path::Path, device: &Device, start_world: Pose2, robot_from_lidar: Isometry3<f64>, config: NdtLocaliserConfig) -> sheepdog_localization::Result<Self> {
        let map = NdtMap::load_or_build(path, &sheepdog_localization::NdtMapConfig::default())?;
        Self::new(&map, device, start_world, robot_from_lidar, config)
    }

    /// The last sweep's NDT result, when one was aligned.
    pub fn last_result(&self) -> Option<&NdtResult> {
        self.last_result.as_ref()
    }

    /// Why the last sweep's match was refused (None: it was taken).
    pub fn last_rejection(&self) -> Option<Rejection> {
        self.last_rejection
    }

    /// Moves the estimate by the odometry's increment since the last state.
    fn propagate(&mut self, odom: Pose2) {
        if let Some(last) = self.last_odom {
            let inc = relative(last, odom);
            self.pose_world = compose(self.pose_world, inc);
            self.since_fix.distance_m += inc.x.hypot(inc.y);
            self.since_fix.rotation_rad += wrap_angle(inc.yaw).abs();
        }
        self.last_odom = Some(odom);
    }

    /// Aligns one sweep from the propagated estimate; takes the match when healthy.
    fn correct(&mut self, sweep: &LidarSweep, people_world: &[[f64; 2]], time_s: f64) {
        let (cpu0, thread0) = (process_cpu_ns(), thread_cpu_ns());
        self.match_sweep(sweep, people_world, time_s, thread0);
        let ms = |a: Option<u64>, b: Option<u64>| a.zip(b).map(|(a, b)| b.saturating_sub(a) as f64 * 1e-6);
        let (process, thread) = (ms(cpu0, process_cpu_ns()), ms(thread0, thread_cpu_ns()));
        self.with_stats(|s| {
            s.cpu_ms_per_scan.extend(process);
            s.thread_cpu_ms_per_scan.extend(thread);
        });
    }

    fn match_sweep(&mut self, sweep: &LidarSweep, people_world: &[[f64; 2]], time_s: f64, cpu0: Option<u64>) {
        let started = Instant::now();
        let scan = prepare_scan_counted(sweep, &self.robot_from_lidar, self.velocity, self.pose_world, people_world, &self.config);
        let mut trace = SweepTrace { time_s, in_range: scan.in_range, on_people: scan.on_people, matched_points: scan.points.len(), prepare_ms: started.elapsed().as_secs_f64() * 1e3, ..Default::default() };
        let cpu_prepared = thread_cpu_ns();
        if let (Some(a), Some(b)) = (cpu0, cpu_prepared) {
            trace.prepare_cpu_ms = b.saturating_sub(a) as f64 * 1e-6;
        }
        let aligned = Instant::now();
        if self.lost {
            self.relocalise(&scan.points, time_s);
            trace.lost = true;
            trace.nvtl = self.last_result.as_ref().map_or(0.0, |r| r.nvtl);
            self.finish_sweep(trace, started, aligned, cpu_prepared);
            return;
        }
        let init = [self.pose_world.x, self.pose_world.y, 0.0, 0.0, 0.0, self.pose_world.yaw];
        let result = match self.aligner.align(&scan.points, &init) {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("NDT localiser: alignment failed: {e}");
                self.reject(Rejection::NotConverged);
                trace.rejected = Some(Rejection::NotConverged);
                self.finish_sweep(trace, started, aligned, cpu_prepared);
                return;
            }
        };
        let matched = Pose2 { x: result.pose[0], y: result.pose[1], yaw: result.pose[5] };
        let obstacle_nvtl = result.nvtl_above;
        (trace.nvtl, trace.obstacle_nvtl, trace.iterations) = (result.nvtl, obstacle_nvtl, result.iterations);
        trace.correction_m = (matched.x - self.pose_world.x).hypot(matched.y - self.pose_world.y);
        trace.correction_rad = wrap_angle(matched.yaw - self.pose_world.yaw);
        let verdict = self.judge(&result, obstacle_nvtl, matched);
        trace.rejected = verdict;
        match verdict {
            None => {
                self.corrections.push_back([matched.x - self.pose_world.x, matched.y - self.pose_world.y]);
                while self.corrections.len() > self.config.drift_window.max(1) {
                    self.corrections.pop_front();
                }
                self.pose_world = Pose2 { yaw: self.pose_world.yaw + wrap_angle(matched.yaw - self.pose_world.yaw), ..matched };
                let w = 1.0 / self.config.nvtl_memory.max(1.0);
                self.nvtl_recent = Some(self.nvtl_recent.map_or(result.nvtl, |m| m + w * (result.nvtl - m)));
                self.obstacle_nvtl_recent = Some(self.obstacle_nvtl_recent.map_or(obstacle_nvtl, |m| m + w * (obstacle_nvtl - m)));
                self.since_fix = DeadReckoning::default();
                self.healthy = true;
                self.last_rejection = None;
                self.refused_in_row = 0;
                self.report.matched += 1;
            }
            Some(why) => {
                self.reject(why);
                self.refused_in_row += 1;
                if self.refused_in_row >= self.config.lost_after {
                    self.lost = true;
                    self.with_stats(|s| {
                        s.lost += 1;
                        s.episodes.push((time_s, None));
                    });
                    tracing::info!(t = time_s, refused = self.refused_in_row, "NDT localiser: lost, re-localising");
                }
            }
        }
        self.last_result = Some(result);
        self.finish_sweep(trace, started, aligned, cpu_prepared);
    }

    /// The sweep's wall time into the report, its trace into the stats.
    fn finish_sweep(&mut self, mut trace: SweepTrace, started: Instant, aligned: Instant, cpu_prepared: Option<u64>) {
        trace.align_ms = aligned.elapsed().as_secs_f64() * 1e3;
        if let (Some(a), Some(b)) = (cpu_prepared, thread_cpu_ns()) {
            trace.align_cpu_ms = b.saturating_sub(a) as f64 * 1e-6;
        }
        self.report.ms_per_scan.push(started.elapsed().as_secs_f64() * 1e3);
        self.with_stats(|s| s.trace.push(trace));
    }

    /// One re-localisation attempt around the odometry's estimate.
    fn relocalise(&mut self, scan: &[[f32; 3]], time_s: f64) {
        let c = &self.config;
        let window = SearchWindow { half_xy_m: c.reinit_half_xy_m, half_yaw_rad: c.reinit_half_yaw_rad, yaw_step_rad: c.reinit_yaw_step_rad };
        let centre = [self.pose_world.x, self.pose_world.y, 0.0, 0.0, 0.0, self.pose_world.yaw];
        let (hypotheses, min_nvtl) = (c.reinit_hypotheses, c.reinit_min_nvtl);
        self.with_stats(|s| s.searches += 1);
        let found = match self.aligner.relocalise(scan, &centre, &window, hypotheses) {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("NDT localiser: re-localisation failed: {e}");
                None
            }
        };
        let Some(r) = found.filter(|r| r.nvtl >= min_nvtl) else { return };
        let matched = Pose2 { x: r.pose[0], y: r.pose[1], yaw: r.pose[5] };
        tracing::info!(t = time_s, nvtl = r.nvtl, jump_m = (matched.x - self.pose_world.x).hypot(matched.y - self.pose_world.y), "NDT localiser: re-localised");
        self.pose_world = Pose2 { yaw: self.pose_world.yaw + wrap_angle(matched.yaw - self.pose_world.yaw), ..matched };
        self.since_fix = DeadReckoning::default();
        self.corrections.clear();
        self.healthy = true;
        self.lost = false;
        self.refused_in_row = 0;
        self.last_rejection = None;
        self.report.matched += 1;
        self.last_result = Some(r);
        self.with_stats(|s| {
            s.recoveries += 1;
            if let Some(e) = s.episodes.last_mut() {
                e.1 = Some(time_s);
            }
        });
    }

    fn reject(&mut self, why: Rejection) {
        self.healthy = false;
        self.last_rejection = Some(why);
        self.report.divergences += 1;
        tracing::debug!(?why, "NDT localiser: match refused, staying on odometry");
    }

    /// None when the match is healthy, else why not.
    fn judge(&self, r: &NdtResult, obstacle_nvtl: f64, matched: Pose2) -> Option<Rejection> {
        let c = &self.config;
        if !r.converged {
            return Some(Rejection::NotConverged);
        }
        if r.nvtl < c.min_nvtl {
            return Some(Rejection::LowNvtl);
        }
        if self.nvtl_recent.is_some_and(|m| r.nvtl < c.nvtl_drop_ratio * m) {
            return Some(Rejection::NvtlDrop);
        }
        if self.obstacle_nvtl_recent.is_some_and(|m| obstacle_nvtl < c.obstacle_nvtl_drop_ratio * m) {
            return Some(Rejection::ObstacleNvtlDrop);
        }
        if c.drift_window > 0 {
            // This match's correction with those of the window's other sweeps.
            let skip = self.corrections.len().saturating_sub(c.drift_window - 1);
            let sum = self.corrections.iter().skip(skip).fold([matched.x - self.pose_world.x, matched.y - self.pose_world.y], |a, d| [a[0] + d[0], a[1] + d[1]]);
            if sum[0].hypot(sum[1]) > c.drift_max_m {
                return Some(Rejection::Drift);
            }
        }
        let d = self.since_fix;
        let sigma_t = c.odom_sigma_floor_m + c.odom_sigma_per_m * d.distance_m;
        let sigma_r = c.odom_yaw_sigma_floor_rad + c.odom_yaw_sigma_per_rad * d.rotation_rad + c.odom_yaw_sigma_per_m * d.distance_m;
        let jump_t = (matched.x - self.pose_world.x).hypot(matched.y - self.pose_world.y);
        let jump_r = wrap_angle(matched.yaw - self.pose_world.yaw).abs();
        (jump_t > c.jump_sigmas * sigma_t || jump_r > c.jump_sigmas * sigma_r).then_some(Rejection::Jump)
    }
}

impl Localiser for NdtLocaliser {
    fn update(&mut self, obs: &Observations, people_world: &[[f64; 2]]) -> PoseEstimate {
        if let Some(s) = &obs.state {
            self.propagate(s.pose_odom_from_robot);
            self.velocity = [s.forward, s.side, s.yaw_rate];
            self.stamp = obs.time_s;
        }
        // Without odometry there is no prior to match from yet.
        if let (Some(sweep), Some(_)) = (obs.sweeps.last(), self.last_odom) {
            self.report.sweeps += 1;
            self.correct(sweep, people_world, obs.time_s);
            self.stamp = obs.time_s;
        }
        PoseEstimate { pose_world_from_robot: self.pose_world, stamp: self.stamp, healthy: self.healthy }
    }

    fn report(&self) -> LocaliserReport {
        self.report.clone()
    }
}

/// `b` in `a`'s frame (`a^-1 * b`).
pub fn relative(a: Pose2, b: Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    Pose2 { x: c * dx + s * dy, y: -s * dx + c * dy, yaw: wrap_angle(b.yaw - a.yaw) }
}

/// The sweep as NDT matches it, robot frame at the sweep's last firing:
/// each return moved by the body's motion between its firing and the last
/// (constant measured velocity), through the LiDAR mount, cropped by range,
/// the returns near people dropped (`pose_world` places them), voxel-filtered.
pub fn prepare_scan(sweep: &LidarSweep, robot_from_lidar: &Isometry3<f64>, velocity: [f64; 3], pose_world: Pose2, people_world: &[[f64; 2]], config: &NdtLocaliserConfig) -> Vec<[f32; 3]> {
    prepare_scan_counted(sweep, robot_from_lidar, velocity, pose_world, people_world, config).points
}

/// A prepared sweep and what was taken out of it.
#[derive(Debug, Clone, Default)]
pub struct PreparedScan {
    pub points: Vec<[f32; 3]>,
    /// Returns within the range crop, and of those the ones dropped as on a person.
    pub in_range: usize,
    pub on_people: usize,
}

/// [`prepare_scan`], counting the returns in range and on people.
pub fn prepare_scan_counted(sweep: &LidarSweep, robot_from_lidar: &Isometry3<f64>, velocity: [f64; 3], pose_world: Pose2, people_world: &[[f64; 2]], config: &NdtLocaliserConfig) -> PreparedScan {
    let t_end = sweep.points.iter().map(|p| p.time).fold(f64::NEG_INFINITY, f64::max);
    let (s, c) = pose_world.yaw.sin_cos();
    let people_robot: Vec<[f64; 2]> = people_world
        .iter()
        .map(|q| {
            let (dx, dy) = (q[0] - pose_world.x, q[1] - pose_world.y);
            [c * dx + s * dy, -s * dx + c * dy]
        })
        .collect();
    let clear2 = config.people_clearance_m * config.people_clearance_m;
    let (r0, r1) = (config.min_range_m, config.max_range_m);
    let (mut in_range, mut on_people) = (0usize, 0usize);
    let mut points: Vec<[f32; 3]> = Vec::with_capacity(sweep.points.len());
    for p in &sweep.points {
        let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
        if !(r.is_finite() && r >= r0 && r <= r1) {
            continue;
        }
        in_range += 1;
        let q = robot_from_lidar * Point3::new(p.x as f64, p.y as f64, p.z as f64);
        // The body at the last firing is ahead of the body at this
        // firing by the velocity times the time between them.
        let dt = if t_end.is_finite() && p.time.is_finite() { (t_end - p.time).clamp(0.0, 0.2) } else { 0.0 };
        let (sy, cy) = (velocity[2] * dt).sin_cos();
        let (x, y) = (q.x - velocity[0] * dt, q.y - velocity[1] * dt);
        let (x, y) = (cy * x + sy * y, -sy * x + cy * y);
        if people_robot.iter().any(|h| (h[0] - x).powi(2) + (h[1] - y).powi(2) < clear2) {
            on_people += 1;
            continue;
        }
        points.push([x as f32, y as f32, q.z as f32]);
    }
    let cloud = PointCloud::from_points(points);
    let points = match voxel_grid(&cloud, config.scan_leaf_m) {
        Ok(c) => c.points,
        Err(e) => {
            tracing::warn!("NDT localiser: voxel filter: {e}; matching the unfiltered sweep");
            cloud.points
        }
    };
    PreparedScan { points, in_range, on_people }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_robot_io::types::LidarPoint;

    fn point(x: f32, y: f32, time: f64) -> LidarPoint {
        LidarPoint { x, y, z: 0.25, intensity: 0, ring: 0, azimuth: 0.0, time }
    }

    #[test]
    fn the_scan_drops_people_and_is_deskewed_to_the_last_firing() {
        let sweep = LidarSweep { points: vec![point(5.0, 0.0, 10.0), point(5.0, 0.3, 10.05), point(0.0, 4.0, 10.0), point(-3.0, 0.0, 10.1)], ..Default::default() };
        let mount = Isometry3::translation(0.0, 0.0, 0.5);
        let config = NdtLocaliserConfig { scan_leaf_m: 0.01, ..Default::default() };
        // A person at (6, 1) in the world; the robot at (1, 1), facing +x.
        let pose = Pose2 { x: 1.0, y: 1.0, yaw: 0.0 };
        let still = prepare_scan(&sweep, &mount, [0.0; 3], pose, &[[6.0, 1.0]], &config);
        let mut got: Vec<[f32; 3]> = still.clone();
        got.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert_eq!(got, vec![[-3.0, 0.0, 0.75], [0.0, 4.0, 0.75]]);
        // Walking at 1 m/s: a return fired 0.1 s before the last one is 0.1 m
        // further behind the body at the end; turning at 1 rad/s, it is
        // rotated back by 0.1 rad.
        let walking = prepare_scan(&sweep, &mount, [1.0, 0.0, 0.0], pose, &[], &config);
        let near = |want: [f32; 2]| walking.iter().any(|p| (p[0] - want[0]).abs() < 1e-4 && (p[1] - want[1]).abs() < 1e-4);
        assert!(near([-0.1, 4.0]) && near([4.9, 0.0]) && near([4.95, 0.3]) && near([-3.0, 0.0]), "{walking:?}");
        let turning = prepare_scan(&sweep, &mount, [0.0, 0.0, 1.0], pose, &[], &config);
        let (s, c) = (0.1f32.sin(), 0.1f32.cos());
        assert!(turning.iter().any(|p| (p[0] - 4.0 * s).abs() < 1e-4 && (p[1] - 4.0 * c).abs() < 1e-4), "{turning:?}");
        // The body's own returns are cropped.
        let body = LidarSweep { points: vec![point(0.3, 0.0, 0.0)], ..Default::default() };
        assert!(prepare_scan(&body, &mount, [0.0; 3], pose, &[], &config).is_empty());
    }

    #[test]
    fn relative_undoes_compose() {
        let a = Pose2 { x: 1.0, y: -2.0, yaw: 2.5 };
        let b = Pose2 { x: 0.3, y: 0.7, yaw: 1.0 };
        let c = relative(a, compose(a, b));
        assert!((c.x - b.x).abs() < 1e-12 && (c.y - b.y).abs() < 1e-12 && (c.yaw - b.yaw).abs() < 1e-12, "{c:?}");
    }
}
