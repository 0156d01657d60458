//! 2D mapping of a planar laser log, as graph SLAM front- and back-ends do
//! it (Karto, Cartographer): every scan is matched scan-to-map against the
//! local map of the last keyframes (point-to-line ICP from the odometry's
//! prediction, the odometry increment as a prior that holds what the scan
//! does not constrain); keyframes every few decimetres or degrees become
//! pose-graph nodes; when the robot comes back near an old keyframe, a loop
//! closure is searched by branch-and-bound correlative matching of the new
//! keyframe's scan against the old keyframes' submap, refined by ICP, and
//! kept only when it passes its checks ([`crate::loop_closure2d`]); the
//! graph, loop edges under a robust kernel (DCS), is optimised at every
//! closure and at the end; every scan's pose follows its keyframe.

use serde::Serialize;

use crate::correlative::{CorrelativeGrid, SearchWindow};
use crate::error::Result;
use crate::icp2d::{self, IcpConfig, LineMap2d, LineMapConfig, PosePrior};
use crate::loop_closure2d::{self, LoopCheck, LoopConfig, LoopOutcome};
use crate::loop_refine2d::{self, RefineConfig, RefineRound};
use crate::pose_graph::{between, compose, information_of, Edge2, PoseGraph2};

#[derive(Debug, Clone, PartialEq)]
pub struct Slam2dConfig {
    pub keyframe_distance_m: f64,
    pub keyframe_angle_rad: f64,
    /// The local map: this many keyframes back.
    pub local_keyframes: usize,
    /// Beams at or beyond this range are dropped (the logs mark "no return" with the maximum).
    pub max_range_m: f32,
    pub line_map: LineMapConfig,
    pub icp: IcpConfig,
    /// The odometry increment's standard deviation as the scan match's
    /// prior: a floor plus a fraction of the increment (metres, radians).
    pub prior_sigma_m: f64,
    pub prior_sigma_rad: f64,
    pub prior_sigma_fraction: f64,
    /// A match with fewer inliers than this fraction of the scan is refused (the prediction is kept).
    pub min_inlier_fraction: f64,
    /// The correlative search around the prediction (None: ICP from the
    /// prediction only): run when ICP from the prediction fails (or always
    /// with `search_first`), ICP then starts from its best pose. The
    /// odometry's yaw is degrees off when the robot spins on the spot.
    pub scan_window: Option<SearchWindow>,
    pub search_first: bool,
    /// The field covers the local map's points within this distance of the keyframe.
    pub correlative_radius_m: f64,
    pub correlative_resolution_m: f64,
    pub correlative_sigma_m: f64,
    pub loops: LoopConfig,
    /// The last pass over the optimised graph (more constraints to old places).
    pub refine: RefineConfig,
    /// Keyframes at least between two optimisations of the graph.
    pub optimise_every: usize,
    /// Sigmas of the edges between consecutive keyframes (the scan-to-map chain).
    pub odom_sigma_m: f64,
    pub odom_sigma_rad: f64,
}

impl Default for Slam2dConfig {
    fn default() -> Self {
        Self {
            keyframe_distance_m: 0.3,
            keyframe_angle_rad: 10f64.to_radians(),
            local_keyframes: 30,
            max_range_m: 40.0,
            line_map: LineMapConfig::default(),
            icp: IcpConfig::default(),
            prior_sigma_m: 0.02,
            prior_sigma_rad: 1f64.to_radians(),
            prior_sigma_fraction: 0.2,
            min_inlier_fraction: 0.3,
            scan_window: Some(SearchWindow { half_xy_m: 0.25, half_yaw_rad: 15f64.to_radians(), yaw_step_rad: 0.5f64.to_radians() }),
            // Tuned on the first 2,000 scans of ACES: searching first and
            // keeping matches down to 30 % inliers gave 0.033 m / 0.29
            // degrees on its short relations, against 0.034 m / 0.32 with
            // the search as a fallback and 50 %.
            search_first: true,
            correlative_radius_m: 15.0,
            correlative_resolution_m: 0.05,
            correlative_sigma_m: 0.05,
            loops: LoopConfig::default(),
            refine: RefineConfig::default(),
            optimise_every: 10,
            odom_sigma_m: 0.02,
            odom_sigma_rad: 0.5f64.to_radians(),
        }
    }
}

/// How the mapping went.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Slam2dReport {
    pub scans: usize,
    pub keyframes: usize,
    /// Scan matches refused (too few inliers): the odometry's prediction was kept.
    pub failed_matches: usize,
    /// Scans that needed the correlative search.
    pub searches: usize,
    pub loop_candidates: usize,
    pub loop_closures: usize,
    /// Accepted closures the robust kernel switched off at the end (scale below 0.5).
    pub loop_closures_switched_off: usize,
    pub optimisations: usize,
    /// The refinement's rounds: matches tried and accepted.
    pub refine_rounds: Vec<RefineRound>,
    /// Refinement edges the robust kernel switched off at the end (scale below 0.5).
    pub refine_switched_off: usize,
    /// Per-scan match health: quantiles (0.5, 0.9, 0.99, max) of the inlier
    /// fraction, the RMS point-to-line distance (m), the ICP iterations, and
    /// the correction of the odometry's prediction (m, degrees).
    pub match_health: MatchHealth,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MatchHealth {
    pub inlier_fraction: [f64; 4],
    pub rms_m: [f64; 4],
    pub iterations: [f64; 4],
    pub correction_m: [f64; 4],
    pub correction_deg: [f64; 4],
}

/// One scan's match, for diagnosis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScanMatch {
    pub time_s: f64,
    pub inlier_fraction: f64,
    pub rms_m: f64,
    pub iterations: u32,
    pub correction_m: f64,
    pub correction_deg: f64,
    pub accepted: bool,
}

struct Keyframe {
    points: Vec<[f32; 2]>,
}

/// The map the front end matches against: the last keyframes' points, as a line map and
/// (when the front end searches first) a correlative field.
struct LocalMap {
    lines: LineMap2d,
    field: Option<CorrelativeGrid>,
}

/// The robust kernels' Phi multipliers of a graduated optimisation, widest first.
const GRADUATION: [f64; 4] = [1e4, 1e3, 1e2, 1e1];

pub struct Slam2d {
    config: Slam2dConfig,
    graph: PoseGraph2,
    keyframes: Vec<Keyframe>,
    /// Indices of the graph's loop edges and their checks.
    loop_edges: Vec<usize>,
    pub loop_checks: Vec<LoopCheck>,
    /// The refinement's matches of its last round.
    pub refine_checks: Vec<loop_refine2d::RefineMatch>,
    /// Every scan: its time, its keyframe and its pose in that keyframe's frame.
    scans: Vec<(f64, usize, [f64; 3])>,
    pub matches: Vec<ScanMatch>,
    local: Option<LocalMap>,
    pending_closures: bool,
    last_optimised: usize,
    pose: [f64; 3],
    last_odom: Option<[f64; 3]>,
    pub report: Slam2dReport,
}

/// Keyframe points at their graph poses, in the world frame.
pub(crate) fn world_points(pose: [f64; 3], points: &[[f32; 2]]) -> impl Iterator<Item = [f64; 2]> + '_ {
    let (s, c) = pose[2].sin_cos();
    points.iter().map(move |p| [pose[0] + c * p[0] as f64 - s * p[1] as f64, pose[1] + s * p[0] as f64 + c * p[1] as f64])
}

impl Slam2d {
    pub fn new(config: Slam2dConfig) -> Self {
        Self { config, graph: PoseGraph2::default(), keyframes: Vec::new(), loop_edges: Vec::new(), loop_checks: Vec::new(), refine_checks: Vec::new(), scans: Vec::new(), matches: Vec::new(), local: None, pending_closures: false, last_optimised: 0, pose: [0.0; 3], last_odom: None, report: Slam2dReport::default() }
    }

    /// The prior on the matched pose: the prediction with the odometry increment's uncertainty.
    fn prior(&self, prediction: [f64; 3], increment: [f64; 3]) -> PosePrior {
        let c = &self.config;
        let sm = c.prior_sigma_m + c.prior_sigma_fraction * increment[0].hypot(increment[1]);
        let sr = c.prior_sigma_rad + c.prior_sigma_fraction * increment[2].abs();
        PosePrior { pose: prediction, information: information_of(sm, sr) }
    }

    /// One scan (laser-frame points) with its odometry pose and time.
    pub fn add_scan(&mut self, points: &[[f32; 2]], odom: [f64; 3], time_s: f64) -> Result<()> {
        self.report.scans += 1;
        let inc = self.last_odom.map_or([0.0; 3], |o| between(o, odom));
        self.last_odom = Some(odom);
        let prediction = compose(self.pose, inc);
        self.pose = prediction;
        if let Some(local) = &self.local {
            let prior = self.prior(prediction, inc);
            let icp = &self.config.icp;
            let mut r = icp2d::align(&local.lines, points, prediction, Some(&prior), icp);
            if let (Some(field), Some(w)) = (&local.field, &self.config.scan_window) {
                if self.config.search_first || r.inlier_fraction < self.config.min_inlier_fraction {
                    self.report.searches += 1;
                    if let Some(c) = field.search(points, prediction, w, 1).first() {
                        let again = icp2d::align(&local.lines, points, c.pose, Some(&prior), icp);
                        if again.inlier_fraction > r.inlier_fraction {
                            r = again;
                        }
                    }
                }
            }
            let d = between(prediction, r.pose);
            let accepted = r.inlier_fraction >= self.config.min_inlier_fraction;
            self.matches.push(ScanMatch { time_s, inlier_fraction: r.inlier_fraction, rms_m: r.rms_m, iterations: r.iterations, correction_m: d[0].hypot(d[1]), correction_deg: d[2].abs().to_degrees(), accepted });
            if accepted {
                self.pose = r.pose;
            } else {
                self.report.failed_matches += 1;
            }
        }
        let new_keyframe = match self.keyframes.last() {
            None => true,
            Some(_) => {
                let d = between(self.graph.poses[self.keyframes.len() - 1], self.pose);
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
            self.pending_closures |= self.close_loop(k)?;
            // The whole graph is re-solved at most every few keyframes: a
            // revisit closes a loop at nearly every keyframe, and each
            // solve costs the whole graph.
            if self.pending_closures && k >= self.last_optimised + self.config.optimise_every {
                self.report.optimisations += 1;
                self.graph.optimize_graduated(&GRADUATION, 5, 1e-6);
                self.pose = self.graph.poses[k];
                self.pending_closures = false;
                self.last_optimised = k;
            }
        }
        self.report.keyframes = self.keyframes.len();
        self.local = Some(self.local_map(k));
        Ok(())
    }

    /// The local map over the last keyframes up to `k`, at their graph poses.
    fn local_map(&self, k: usize) -> LocalMap {
        let from = k.saturating_sub(self.config.local_keyframes);
        let points: Vec<[f64; 2]> = (from..=k).flat_map(|i| world_points(self.graph.poses[i], &self.keyframes[i].points)).collect();
        let lines = LineMap2d::build(&points, &self.config.line_map);
        let here = self.graph.poses[k];
        let r = self.config.correlative_radius_m;
        let near: Vec<[f64; 2]> = points.iter().copied().filter(|p| (p[0] - here[0]).hypot(p[1] - here[1]) <= r).collect();
        let field = self.config.scan_window.and_then(|_| CorrelativeGrid::from_points(&near, self.config.correlative_resolution_m, self.config.correlative_sigma_m, 3).ok());
        LocalMap { lines, field }
    }

    /// Looks for a loop from keyframe `k` to older ones; adds the edge when one passes its checks.
    fn close_loop(&mut self, k: usize) -> Result<bool> {
        let poses = &self.graph.poses;
        let clouds: Vec<&[[f32; 2]]> = self.keyframes.iter().map(|kf| kf.points.as_slice()).collect();
        let Some(check) = loop_closure2d::try_close(&self.config.loops, poses, &clouds, k, &self.config.line_map, &self.config.icp) else { return Ok(false) };
        self.report.loop_candidates += 1;
        let accepted = check.outcome == LoopOutcome::Accepted;
        if accepted {
            let c = &self.config.loops;
            let m = between(self.graph.poses[check.old], check.pose);
            self.graph.add_robust_edge(Edge2 { from: check.old, to: k, measurement: m, information: information_of(c.sigma_m, c.sigma_rad) }, c.dcs_phi)?;
            self.loop_edges.push(self.graph.edges.len() - 1);
            self.report.loop_closures += 1;
        }
        self.loop_checks.push(check);
        Ok(accepted)
    }

    /// Every scan's pose (time, x, y, yaw) at its keyframe's optimised pose, in time order.
    pub fn trajectory(&self) -> Vec<(f64, [f64; 3])> {
        let mut t: Vec<(f64, [f64; 3])> = self.scans.iter().map(|(time, k, rel)| (*time, compose(self.graph.poses[*k], *rel))).collect();
        t.sort_by(|a, b| a.0.total_cmp(&b.0));
        t
    }

    /// The keyframes' optimised poses.
    pub fn keyframe_poses(&self) -> &[[f64; 3]] {
        &self.graph.poses
    }

    /// Every keyframe's points in the world frame at its optimised pose (the map).
    pub fn map_points(&self) -> Vec<[f64; 2]> {
        self.keyframes.iter().zip(&self.graph.poses).flat_map(|(kf, p)| world_points(*p, &kf.points).collect::<Vec<_>>()).collect()
    }

    /// Optimises the whole graph once more (the end of a run) and fills the report's health figures.
    pub fn finish(&mut self) {
        if !self.loop_edges.is_empty() {
            self.graph.optimize_graduated(&GRADUATION, 10, 1e-7);
            self.report.optimisations += 1;
        }
        self.refine();
        self.report.loop_closures_switched_off = self.loop_edges.iter().filter(|&&e| self.graph.edge_scale(e) < 0.5).count();
        let q = |f: &dyn Fn(&ScanMatch) -> f64| quantiles(self.matches.iter().map(f).filter(|v| v.is_finite()).collect());
        self.report.match_health = MatchHealth {
            inlier_fraction: q(&|m| m.inlier_fraction),
            rms_m: q(&|m| m.rms_m),
            iterations: q(&|m| m.iterations as f64),
            correction_m: q(&|m| m.correction_m),
            correction_deg: q(&|m| m.correction_deg),
        };
    }
}

impl Slam2d {
    /// The refinement rounds ([`crate::loop_refine2d`]): each replaces the
    /// last round's edges with new matches from the re-optimised poses.
    fn refine(&mut self) {
        let c = self.config.refine;
        if c.rounds == 0 || !self.config.loops.enabled {
            return;
        }
        let base = self.graph.edges.len();
        for _ in 0..c.rounds {
            self.graph.truncate_edges(base);
            let clouds: Vec<&[[f32; 2]]> = self.keyframes.iter().map(|kf| kf.points.as_slice()).collect();
            let (matches, round) = loop_refine2d::find_matches(&c, &self.graph.poses, &clouds, &self.config.line_map, &self.config.icp);
            self.report.refine_rounds.push(round);
            for m in matches.iter().filter(|m| m.accepted) {
                // Valid by construction: both ends are graph nodes, the measurement finite.
                let _ = self.graph.add_robust_edge(Edge2 { from: m.centre, to: m.keyframe, measurement: m.measurement, information: information_of(c.sigma_m, c.sigma_rad) }, c.dcs_phi);
            }
            self.graph.optimize_graduated(&GRADUATION, 10, 1e-7);
            self.report.optimisations += 1;
            self.refine_checks = matches;
        }
        self.report.refine_switched_off = (base..self.graph.edges.len()).filter(|&e| self.graph.edge_scale(e) < 0.5).count();
    }
}

/// The 0.5, 0.9, 0.99 quantiles and the maximum (NaN when empty).
fn quantiles(mut v: Vec<f64>) -> [f64; 4] {
    if v.is_empty() {
        return [f64::NAN; 4];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.9), at(0.99), v[v.len() - 1]]
}

/// Maps a whole log (its front-laser scans in order): the mapper at the end (trajectory, report, diagnostics).
pub fn map_log(scans: &[crate::carmen::LaserScan2d], config: Slam2dConfig) -> Result<Slam2d> {
    let max_range = config.max_range_m;
    let mut slam = Slam2d::new(config);
    for s in scans {
        slam.add_scan(&s.points(max_range), s.odom, s.time_s)?;
    }
    slam.finish();
    Ok(slam)
}

