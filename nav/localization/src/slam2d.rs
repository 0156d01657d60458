//! 2D mapping of a planar laser log with the same NDT: every scan aligned
//! scan-to-map against the keyframes around it (the odometry's increment
//! as the prior, x, y and yaw taken from the match), keyframes every half
//! metre or ten degrees; when the robot comes back near an old keyframe,
//! a loop closure: the correlative matcher searches the old keyframes'
//! neighbourhood for the current keyframe's scan, NDT refines, and a
//! healthy match becomes a pose-graph edge; the graph is optimised and
//! every scan's pose follows its keyframe.
//!
//! The planar scans are matched as 3D points on a plane (z fixed half a
//! fine voxel up, so they sit inside the voxels and not on their faces):
//! the map's voxels are flat, which fixes height, roll and pitch.

use serde::Serialize;
use sheepdog_engine::Device;

use crate::correlative::{CorrelativeGrid, SearchWindow};
use crate::error::Result;
use crate::ndt_map::{NdtMap, NdtMapConfig};
use crate::ndt_optimize::{NdtAlignConfig, NdtAligner, NdtResult};
use crate::pose_graph::{between, compose, information_of, Edge2, PoseGraph2};

#[derive(Debug, Clone, PartialEq)]
pub struct Slam2dConfig {
    pub keyframe_distance_m: f64,
    pub keyframe_angle_rad: f64,
    /// The local map: this many keyframes back.
    pub local_keyframes: usize,
    /// Beams at or beyond this range are dropped (the logs mark "no return" with the maximum).
    pub max_range_m: f32,
    pub ndt: NdtMapConfig,
    pub align: NdtAlignConfig,
    /// A loop is looked for among keyframes at least this many keyframes
    /// old and within this distance of the current estimate.
    pub loop_min_gap: usize,
    pub loop_radius_m: f64,
    /// The neighbourhood of the old keyframe the scan is matched against (keyframes either side).
    pub loop_neighbourhood: usize,
    /// The correlative search around the estimate, and the score a candidate needs.
    pub loop_window: SearchWindow,
    pub loop_min_score: f64,
    /// NDT's NVTL a loop closure needs.
    pub loop_min_nvtl: f64,
    /// A match that corrects the odometry's prior by more than this
    /// (metres, radians) between two scans is refused (the prior is kept).
    pub max_correction_m: f64,
    pub max_correction_rad: f64,
    /// Sigmas of the odometry edges (scan-to-map between keyframes) and the loop edges.
    pub odom_sigma_m: f64,
    pub odom_sigma_rad: f64,
    pub loop_sigma_m: f64,
    pub loop_sigma_rad: f64,
}

impl Default for Slam2dConfig {
    fn default() -> Self {
        Self {
            keyframe_distance_m: 0.5,
            keyframe_angle_rad: 10f64.to_radians(),
            local_keyframes: 30,
            max_range_m: 40.0,
            // No 2 m layer: a 180-beam scan slides along corridors in voxels that coarse.
            ndt: NdtMapConfig { resolutions_m: vec![1.0, 0.5], min_points_per_voxel: 4, ..Default::default() },
            align: NdtAlignConfig { yaw_search_rad: 0.0, correlative_xy_m: 0.0, correlative_yaw_rad: 0.0, max_iterations: 40, epsilon: 1e-5, coarse_epsilon: 1e-3, min_points: 20, coarse_leaf_fraction: 0.0, ..Default::default() },
            loop_min_gap: 60,
            loop_radius_m: 6.0,
            loop_neighbourhood: 15,
            loop_window: SearchWindow { half_xy_m: 2.0, half_yaw_rad: 15f64.to_radians(), yaw_step_rad: 0.5f64.to_radians() },
            loop_min_score: 0.55,
            loop_min_nvtl: 0.6,
            // Tuned on the first 2,000 scans of ACES (0.3 m / 5 degrees let
            // a scan slide 0.3 m along a corridor in one step).
            max_correction_m: 0.05,
            max_correction_rad: 1f64.to_radians(),
            odom_sigma_m: 0.03,
            odom_sigma_rad: 0.5f64.to_radians(),
            loop_sigma_m: 0.05,
            loop_sigma_rad: 0.5f64.to_radians(),
        }
    }
}

/// How the mapping went.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Slam2dReport {
    pub scans: usize,
    pub keyframes: usize,
    pub failed_matches: usize,
    pub loop_candidates: usize,
    pub loop_closures: usize,
    pub optimisations: usize,
}

struct Keyframe {
    points: Vec<[f32; 2]>,
}

pub struct Slam2d {
    config: Slam2dConfig,
    device: Device,
    graph: PoseGraph2,
    keyframes: Vec<Keyframe>,
    /// Every scan: its keyframe and its pose in that keyframe's frame.
    scans: Vec<(f64, usize, [f64; 3])>,
    aligner: Option<NdtAligner>,
    pose: [f64; 3],
    last_odom: Option<[f64; 3]>,
    pub report: Slam2dReport,
}

/// The match as a correction of the prior, with its components along the
/// directions the scan does not constrain (a corridor's axis) removed: the
/// odometry knows those better. None when the match did not converge or
/// corrects by more than the limits.
fn constrained_correction(r: &NdtResult, prior: [f64; 3], max_m: f64, max_rad: f64) -> Option<[f64; 3]> {
    if !r.converged {
        return None;
    }
    let mut d = [r.pose[0] - prior[0], r.pose[1] - prior[1], 0.0, 0.0, 0.0, crate::pose_graph::wrap(r.pose[5] - prior[2])];
    for dir in &r.degenerate_directions {
        let along: f64 = (0..6).map(|k| d[k] * dir[k]).sum();
        for k in 0..6 {
            d[k] -= along * dir[k];
        }
    }
    (d[0].hypot(d[1]) <= max_m && d[5].abs() <= max_rad).then(|| [prior[0] + d[0], prior[1] + d[1], crate::pose_graph::wrap(prior[2] + d[5])])
}

/// Points of a planar scan as the 3D NDT takes them.
fn lift(points: &[[f32; 2]], z: f32) -> Vec<[f32; 3]> {
    points.iter().map(|p| [p[0], p[1], z]).collect()
}

fn transform(pose: [f64; 3], points: &[[f32; 2]]) -> impl Iterator<Item = [f64; 2]> + '_ {
    let (s, c) = pose[2].sin_cos();
    points.iter().map(move |p| [pose[0] + c * p[0] as f64 - s * p[1] as f64, pose[1] + s * p[0] as f64 + c * p[1] as f64])
}

impl Slam2d {
    pub fn new(device: &Device, config: Slam2dConfig) -> Self {
        Self { config, device: device.clone(), graph: PoseGraph2::default(), keyframes: Vec::new(), scans: Vec::new(), aligner: None, pose: [0.0; 3], last_odom: None, report: Slam2dReport::default() }
    }

    fn plane_z(&self) -> f32 {
        let finest = self.config.ndt.resolutions_m.iter().copied().fold(f64::INFINITY, f64::min);
        (0.5 * finest) as f32
    }

    /// One scan (laser-frame points) with its odometry pose and time.
    pub fn add_scan(&mut self, points: &[[f32; 2]], odom: [f64; 3], time_s: f64) -> Result<()> {
        self.report.scans += 1;
        let inc = self.last_odom.map_or([0.0; 3], |o| between(o, odom));
        self.last_odom = Some(odom);
        let prior = compose(self.pose, inc);
        self.pose = prior;
        let z = self.plane_z();
        if let Some(aligner) = self.aligner.as_mut() {
            let r = aligner.align(&lift(points, z), &[prior[0], prior[1], z as f64, 0.0, 0.0, prior[2]])?;
            match constrained_correction(&r, prior, self.config.max_correction_m, self.config.max_correction_rad) {
                Some(pose) => self.pose = pose,
                None => self.report.failed_matches += 1,
            }
        }
        let new_keyframe = match self.keyframes.last() {
            None => true,
            Some(_) => {
                let last = self.graph.poses[self.keyframes.len() - 1];
                let d = between(last, self.pose);
                d[0].hypot(d[1]) >= self.config.keyframe_distance_m || d[2].abs() >= self.config.keyframe_angle_rad
            }
        };
        if new_keyframe {
            self.add_keyframe(points)?;
        }
        let k = self.keyframes.len() - 1;
        self.scans.push((time_s, k, between(self.graph.poses[k], self.pose)));
        Ok(())
    }

    fn add_keyframe(&mut self, points: &[[f32; 2]]) -> Result<()> {
        let k = self.graph.add_pose(self.pose);
        self.keyframes.push(Keyframe { points: points.to_vec() });
        if k > 0 {
            let m = between(self.graph.poses[k - 1], self.pose);
            self.graph.add_edge(Edge2 { from: k - 1, to: k, measurement: m, information: information_of(self.config.odom_sigma_m, self.config.odom_sigma_rad) })?;
            if self.close_loop(k)? {
                self.report.optimisations += 1;
                self.graph.optimize(10, 1e-6);
                self.pose = self.graph.poses[k];
            }
        }
        self.report.keyframes = self.keyframes.len();
        let from = k.saturating_sub(self.config.local_keyframes);
        self.aligner = Some(self.aligner_over(from..=k)?);
        Ok(())
    }

    /// The NDT aligner over keyframes `range` at their graph poses.
    fn aligner_over(&self, range: std::ops::RangeInclusive<usize>) -> Result<NdtAligner> {
        let z = self.plane_z();
        let points: Vec<[f32; 3]> = range.flat_map(|i| transform(self.graph.poses[i], &self.keyframes[i].points).map(move |p| [p[0] as f32, p[1] as f32, z]).collect::<Vec<_>>()).collect();
        let map = NdtMap::build(&points, &self.config.ndt)?;
        NdtAligner::new(&map, &self.device, 4096, self.config.align)
    }

    /// Looks for a loop from keyframe `k` to an old one; adds the edge when found.
    fn close_loop(&mut self, k: usize) -> Result<bool> {
        let c = &self.config;
        if k < c.loop_min_gap {
            return Ok(false);
        }
        let here = self.graph.poses[k];
        let Some(old) = (0..=k - c.loop_min_gap).filter(|&i| (self.graph.poses[i][0] - here[0]).hypot(self.graph.poses[i][1] - here[1]) < c.loop_radius_m).min_by(|&a, &b| {
            let d = |i: usize| (self.graph.poses[i][0] - here[0]).hypot(self.graph.poses[i][1] - here[1]);
            d(a).total_cmp(&d(b))
        }) else {
            return Ok(false);
        };
        self.report.loop_candidates += 1;
        let lo = old.saturating_sub(c.loop_neighbourhood);
        let hi = (old + c.loop_neighbourhood).min(k - c.loop_min_gap);
        let obstacle: Vec<[f64; 2]> = (lo..=hi).flat_map(|i| transform(self.graph.poses[i], &self.keyframes[i].points).collect::<Vec<_>>()).collect();
        let grid = CorrelativeGrid::from_points(&obstacle, 0.05, 0.07, crate::correlative::DEFAULT_LEVELS)?;
        let points = self.keyframes[k].points.clone();
        let Some(best) = grid.search(&points, here, &c.loop_window, 1).first().copied() else { return Ok(false) };
        if best.score < c.loop_min_score {
            tracing::debug!(k, old, score = best.score, "slam2d: loop candidate refused by the correlative score");
            return Ok(false);
        }
        let mut aligner = self.aligner_over(lo..=hi)?;
        let z = self.plane_z();
        let r: NdtResult = aligner.align(&lift(&points, z), &[best.pose[0], best.pose[1], z as f64, 0.0, 0.0, best.pose[2]])?;
        if !r.converged || r.nvtl < c.loop_min_nvtl {
            tracing::debug!(k, old, nvtl = r.nvtl, "slam2d: loop candidate refused by NDT");
            return Ok(false);
        }
        let matched = [r.pose[0], r.pose[1], r.pose[5]];
        // The match is in the frame the old keyframes' poses define: the
        // edge is old keyframe -> this keyframe.
        let m = between(self.graph.poses[old], matched);
        self.graph.add_edge(Edge2 { from: old, to: k, measurement: m, information: information_of(c.loop_sigma_m, c.loop_sigma_rad) })?;
        self.report.loop_closures += 1;
        tracing::debug!(k, old, shift_m = (matched[0] - here[0]).hypot(matched[1] - here[1]), "slam2d: loop closed");
        Ok(true)
    }

    /// Every scan's pose (time, x, y, yaw) at its keyframe's optimised pose, in time order.
    pub fn trajectory(&self) -> Vec<(f64, [f64; 3])> {
        let mut t: Vec<(f64, [f64; 3])> = self.scans.iter().map(|(time, k, rel)| (*time, compose(self.graph.poses[*k], *rel))).collect();
        t.sort_by(|a, b| a.0.total_cmp(&b.0));
        t
    }

    /// Optimises the whole graph once more (the end of a run).
    pub fn finish(&mut self) {
        if self.graph.edges.len() > self.keyframes.len().saturating_sub(1) {
            self.graph.optimize(20, 1e-7);
            self.report.optimisations += 1;
        }
    }
}

/// Maps a whole log (its front-laser scans in order): the trajectory of
/// every scan and the run's account.
pub fn map_log(scans: &[crate::carmen::LaserScan2d], device: &Device, config: Slam2dConfig) -> Result<(Vec<(f64, [f64; 3])>, Slam2dReport)> {
    let max_range = config.max_range_m;
    let mut slam = Slam2d::new(device, config);
    for s in scans {
        slam.add_scan(&s.points(max_range), s.odom, s.time_s)?;
    }
    slam.finish();
    Ok((slam.trajectory(), slam.report.clone()))
}
