//! Point-to-line scan matching in 2D (the refinement stage after a
//! correlative search, as Karto and Censi's PLICP do it): the map is a set
//! of points with local line normals (PCA over each point's neighbours), a
//! scan point's residual is its distance to the tangent line of its nearest
//! map point, and Gauss-Newton over (x, y, yaw) minimises the Huber-weighted
//! sum plus an optional prior on the pose (the odometry's), which holds the
//! directions a corridor leaves unconstrained. Map points whose
//! neighbourhood is no line (clutter: chair legs, plants, people) keep a
//! point-to-point residual instead of being dropped: in a cluttered room
//! they are most of the map, and without them the scan has no
//! correspondences there at all.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};

use crate::pose_graph::wrap;

/// Map points with normals in a hash grid for nearest-neighbour queries.
#[derive(Debug, Clone)]
pub struct LineMap2d {
    points: Vec<[f64; 2]>,
    /// Unit normals; zero where the neighbourhood is no line (point-to-point residual).
    normals: Vec<[f64; 2]>,
    cell_m: f64,
    cells: HashMap<(i32, i32), Vec<u32>>,
}

/// How the map is made from raw points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineMapConfig {
    /// Raw points are merged to one centroid per voxel of this size (overlapping scans would
    /// otherwise stack hundreds of points on every wall).
    pub voxel_m: f64,
    /// Neighbours within this radius fit a point's line.
    pub normal_radius_m: f64,
    /// A point keeps its normal when the fit's smaller eigenvalue is below
    /// this fraction of the larger (a line, not a blob).
    pub max_flatness: f64,
    /// Points without a line fit stay in the map with a point-to-point
    /// residual (false: they are dropped).
    pub keep_unlined: bool,
}

impl Default for LineMapConfig {
    fn default() -> Self {
        Self { voxel_m: 0.03, normal_radius_m: 0.15, max_flatness: 0.1, keep_unlined: true }
    }
}

fn key(p: [f64; 2], cell: f64) -> (i32, i32) {
    ((p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32)
}

impl LineMap2d {
    /// The map of world points; points whose neighbourhood is not a line
    /// get a zero normal, or are dropped without `keep_unlined`.
    pub fn build(points_world: &[[f64; 2]], config: &LineMapConfig) -> Self {
        let merged = voxel_centroids(points_world, config.voxel_m);
        let r = config.normal_radius_m;
        let grid = hash(&merged, r);
        let mut points = Vec::with_capacity(merged.len());
        let mut normals = Vec::with_capacity(merged.len());
        for &p in &merged {
            match fit_normal(p, &merged, &grid, r, config.max_flatness) {
                Some(n) => {
                    points.push(p);
                    normals.push(n);
                }
                None if config.keep_unlined => {
                    points.push(p);
                    normals.push([0.0; 2]);
                }
                None => {}
            }
        }
        Self { cells: HashMap::new(), cell_m: 0.0, points, normals }.indexed(r)
    }

    /// The hash grid with cells of `cell_m` (a query looks at the 3 x 3 cells around it).
    fn indexed(mut self, cell_m: f64) -> Self {
        self.cells = hash(&self.points, cell_m);
        self.cell_m = cell_m;
        self
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest map point within `max_m` (never farther than the grid's cell): index and squared distance.
    fn nearest(&self, q: [f64; 2], max_m: f64) -> Option<(usize, f64)> {
        let (cx, cy) = key(q, self.cell_m);
        let mut best: Option<(usize, f64)> = None;
        let max2 = max_m.min(self.cell_m).powi(2);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let Some(list) = self.cells.get(&(cx + dx, cy + dy)) else { continue };
                for &i in list {
                    let m = self.points[i as usize];
                    let d2 = (m[0] - q[0]).powi(2) + (m[1] - q[1]).powi(2);
                    if d2 <= max2 && best.is_none_or(|(_, b)| d2 < b) {
                        best = Some((i as usize, d2));
                    }
                }
            }
        }
        best
    }
}

fn hash(points: &[[f64; 2]], cell: f64) -> HashMap<(i32, i32), Vec<u32>> {
    let mut cells: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        cells.entry(key(*p, cell)).or_default().push(i as u32);
    }
    cells
}

fn voxel_centroids(points: &[[f64; 2]], voxel: f64) -> Vec<[f64; 2]> {
    let mut sums: HashMap<(i32, i32), ([f64; 2], u32)> = HashMap::new();
    for p in points.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
        let e = sums.entry(key(*p, voxel)).or_insert(([0.0; 2], 0));
        e.0[0] += p[0];
        e.0[1] += p[1];
        e.1 += 1;
    }
    let mut out: Vec<((i32, i32), [f64; 2])> = sums.into_iter().map(|(k, (s, n))| (k, [s[0] / n as f64, s[1] / n as f64])).collect();
    // Hash order is random: sort so the map, and every result, is deterministic.
    out.sort_unstable_by_key(|(k, _)| *k);
    out.into_iter().map(|(_, p)| p).collect()
}

/// The unit normal of the line through `p`'s neighbours within `r` (PCA), if they form a line.
fn fit_normal(p: [f64; 2], points: &[[f64; 2]], grid: &HashMap<(i32, i32), Vec<u32>>, r: f64, max_flatness: f64) -> Option<[f64; 2]> {
    let (cx, cy) = key(p, r);
    let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    for dy in -1..=1 {
        for dx in -1..=1 {
            for &i in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                let q = points[i as usize];
                let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
                if ex * ex + ey * ey > r * r {
                    continue;
                }
                n += 1.0;
                sx += ex;
                sy += ey;
                sxx += ex * ex;
                sxy += ex * ey;
                syy += ey * ey;
            }
        }
    }
    if n < 3.0 {
        return None;
    }
    let (mx, my) = (sx / n, sy / n);
    let (a, b, c) = (sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my);
    // Eigen-decomposition of [[a, b], [b, c]].
    let mean = 0.5 * (a + c);
    let disc = (0.25 * (a - c).powi(2) + b * b).sqrt();
    let (large, small) = (mean + disc, mean - disc);
    if !(large > 0.0) || small > max_flatness * large {
        return None;
    }
    // The eigenvector of the smaller eigenvalue: (b, small - a) or (small - c, b).
    let v = if (small - a).abs() + b.abs() > (small - c).abs() + b.abs() { [b, small - a] } else { [small - c, b] };
    let norm = v[0].hypot(v[1]);
    (norm > 0.0).then(|| [v[0] / norm, v[1] / norm])
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConfig {
    pub max_iterations: u32,
    /// Correspondences farther than this are outliers.
    pub max_distance_m: f64,
    /// The Huber kernel's width on the point-to-line residual.
    pub huber_m: f64,
    /// Converged when a step is below this (metres and radians).
    pub epsilon: f64,
    /// A point-to-line residual's standard deviation: weighs the data
    /// against the prior (the laser's noise plus the map's own).
    pub point_sigma_m: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self { max_iterations: 30, max_distance_m: 0.3, huber_m: 0.03, epsilon: 1e-5, point_sigma_m: 0.02 }
    }
}

/// The refined pose and the match's health.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    pub pose: [f64; 3],
    pub iterations: u32,
    pub converged: bool,
    /// Scan points with a correspondence at the end, and their fraction of the scan.
    pub inliers: usize,
    pub inlier_fraction: f64,
    /// RMS point-to-line distance over the inliers (metres).
    pub rms_m: f64,
    /// The data term's Gauss-Newton Hessian (no prior) at the result: its
    /// small eigenvalues name what the scan does not constrain.
    pub hessian: [[f64; 3]; 3],
}

/// A prior on the pose: its mean and information (inverse covariance) over (x, y, yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePrior {
    pub pose: [f64; 3],
    pub information: [[f64; 3]; 3],
}

/// Point-to-line Gauss-Newton of robot-frame scan points against the map from `start`.
pub fn align(map: &LineMap2d, scan: &[[f32; 2]], start: [f64; 3], prior: Option<&PosePrior>, config: &IcpConfig) -> IcpResult {
    let mut pose = start;
    let mut result = IcpResult { pose, iterations: 0, converged: false, inliers: 0, inlier_fraction: 0.0, rms_m: f64::NAN, hessian: [[0.0; 3]; 3] };
    if scan.is_empty() || map.is_empty() {
        return result;
    }
    for it in 1..=config.max_iterations {
        let lin = linearise(map, scan, pose, config);
        let w = 1.0 / (config.point_sigma_m * config.point_sigma_m);
        let (mut h, mut g) = (lin.h * w, lin.g * w);
        if let Some(p) = prior {
            let omega = Matrix3::from_fn(|r, c| p.information[r][c]);
            let e = Vector3::new(pose[0] - p.pose[0], pose[1] - p.pose[1], wrap(pose[2] - p.pose[2]));
            h += omega;
            g += omega * e;
        }
        result = IcpResult { pose, iterations: it, converged: false, inliers: lin.inliers, inlier_fraction: lin.inliers as f64 / scan.len() as f64, rms_m: lin.rms, hessian: to_array(&lin.h) };
        if lin.inliers < 3 && prior.is_none() {
            return result;
        }
        // A tiny damping keeps a degenerate system solvable; the prior, when there is one, dominates it.
        let damped = h + Matrix3::identity() * 1e-6 * (1.0 + h.trace());
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-g))) else { return result };
        pose = [pose[0] + step[0], pose[1] + step[1], wrap(pose[2] + step[2])];
        if step[0].abs().max(step[1].abs()).max(step[2].abs()) < config.epsilon {
            let lin = linearise(map, scan, pose, config);
            result = IcpResult { pose, iterations: it, converged: true, inliers: lin.inliers, inlier_fraction: lin.inliers as f64 / scan.len() as f64, rms_m: lin.rms, hessian: to_array(&lin.h) };
            return result;
        }
    }
    result.pose = pose;
    result
}

fn to_array(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]]
}

struct Linearised {
    h: Matrix3<f64>,
    g: Vector3<f64>,
    inliers: usize,
    rms: f64,
}

/// The Huber-weighted normal equations of the point-to-line residuals at `pose`.
fn linearise(map: &LineMap2d, scan: &[[f32; 2]], pose: [f64; 3], config: &IcpConfig) -> Linearised {
    let (s, c) = pose[2].sin_cos();
    let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
    let (mut inliers, mut sq) = (0usize, 0.0f64);
    for p in scan {
        let (px, py) = (p[0] as f64, p[1] as f64);
        let q = [pose[0] + c * px - s * py, pose[1] + s * px + c * py];
        let Some((i, _)) = map.nearest(q, config.max_distance_m) else { continue };
        let (m, n) = (map.points[i], map.normals[i]);
        // d q / d yaw = (-s px - c py, c px - s py).
        let dq = [-s * px - c * py, c * px - s * py];
        if n == [0.0; 2] {
            // No line here: the point-to-point residual, both axes, Huber on its length.
            let e = [q[0] - m[0], q[1] - m[1]];
            let len = e[0].hypot(e[1]);
            let w = if len <= config.huber_m { 1.0 } else { config.huber_m / len };
            for (axis, r) in e.into_iter().enumerate() {
                let j = if axis == 0 { Vector3::new(1.0, 0.0, dq[0]) } else { Vector3::new(0.0, 1.0, dq[1]) };
                h += w * j * j.transpose();
                g += w * r * j;
            }
            inliers += 1;
            sq += len * len;
            continue;
        }
        let r = n[0] * (q[0] - m[0]) + n[1] * (q[1] - m[1]);
        let j = Vector3::new(n[0], n[1], n[0] * dq[0] + n[1] * dq[1]);
        let w = if r.abs() <= config.huber_m { 1.0 } else { config.huber_m / r.abs() };
        h += w * j * j.transpose();
        g += w * r * j;
        inliers += 1;
        sq += r * r;
    }
    Linearised { h, g, inliers, rms: if inliers > 0 { (sq / inliers as f64).sqrt() } else { f64::NAN } }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Walls of an L-shaped room with a pillar, sampled every 2 cm.
    fn room() -> Vec<[f64; 2]> {
        let mut pts = Vec::new();
        let mut seg = |a: [f64; 2], b: [f64; 2]| {
            let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.02) as usize;
            for i in 0..=n {
                let t = i as f64 / n as f64;
                pts.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        };
        seg([-5.0, -3.0], [6.0, -3.0]);
        seg([6.0, -3.0], [6.0, 2.0]);
        seg([6.0, 2.0], [1.0, 2.0]);
        seg([1.0, 2.0], [1.0, 6.0]);
        seg([1.0, 6.0], [-5.0, 6.0]);
        seg([-5.0, 6.0], [-5.0, -3.0]);
        seg([-2.0, 0.0], [-1.0, 1.0]);
        pts
    }

    fn to_robot(points: &[[f64; 2]], pose: [f64; 3]) -> Vec<[f32; 2]> {
        let (s, c) = pose[2].sin_cos();
        points.iter().step_by(3).map(|p| {
            let (dx, dy) = (p[0] - pose[0], p[1] - pose[1]);
            [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32]
        }).collect()
    }

    #[test]
    fn normals_of_a_wall_are_perpendicular_to_it() {
        let map = LineMap2d::build(&room(), &LineMapConfig::default());
        assert!(map.len() > 500);
        // A point on the bottom wall (y = -3) has a normal along y.
        let (i, _) = map.nearest([0.0, -3.0], 0.1).unwrap();
        assert!(map.normals[i][1].abs() > 0.999, "{:?}", map.normals[i]);
        let (i, _) = map.nearest([-1.5, 0.5], 0.1).unwrap();
        let n = map.normals[i];
        assert!((n[0].abs() - 0.5f64.sqrt()).abs() < 0.01 && (n[0] + n[1]).abs() < 0.01, "{n:?}");
    }

    /// A scan taken at a known pose is matched from 0.2 m and 3 degrees off back to that pose.
    #[test]
    fn a_displaced_scan_returns_to_its_true_pose() {
        let map = LineMap2d::build(&room(), &LineMapConfig::default());
        let truth = [0.7, 0.4, 0.3];
        let scan = to_robot(&room(), truth);
        let start = [truth[0] + 0.15, truth[1] - 0.12, truth[2] + 3f64.to_radians()];
        let r = align(&map, &scan, start, None, &IcpConfig::default());
        assert!(r.converged, "{r:?}");
        assert!((r.pose[0] - truth[0]).abs() < 1e-3 && (r.pose[1] - truth[1]).abs() < 1e-3 && wrap(r.pose[2] - truth[2]).abs() < 1e-4, "{r:?}");
        assert!(r.inlier_fraction > 0.95 && r.rms_m < 0.005, "{r:?}");
    }

    /// In a corridor (two parallel walls) the axis is unconstrained: the prior holds it.
    #[test]
    fn a_corridor_keeps_the_prior_along_its_axis() {
        let mut walls = Vec::new();
        for i in 0..=1000 {
            let x = -10.0 + i as f64 * 0.02;
            walls.push([x, -1.0]);
            walls.push([x, 1.0]);
        }
        let map = LineMap2d::build(&walls, &LineMapConfig::default());
        let truth = [0.0, 0.2, 0.0];
        let scan = to_robot(&walls, truth);
        // Started 0.1 m off across and 0.5 m along the corridor, prior at the start.
        let start = [0.5, 0.3, 0.0];
        let prior = PosePrior { pose: start, information: [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 1000.0]] };
        let r = align(&map, &scan, start, Some(&prior), &IcpConfig::default());
        assert!((r.pose[1] - truth[1]).abs() < 2e-3 && r.pose[2].abs() < 1e-4, "{r:?}");
        assert!((r.pose[0] - 0.5).abs() < 1e-3, "the axis moved without evidence: {r:?}");
        // The data Hessian says so: no information along x.
        assert!(r.hessian[0][0] < 1e-6 * r.hessian[1][1], "{:?}", r.hessian);
    }

    /// A hall of thin posts (clutter: no neighbourhood is a line): without
    /// the point-to-point fallback the map is empty and nothing matches;
    /// with it the scan returns to its true pose.
    #[test]
    fn clutter_without_lines_is_matched_point_to_point() {
        let mut posts = Vec::new();
        for i in 0..12 {
            for j in 0..8 {
                // Irregular spacing, so that no shift maps the posts onto themselves.
                let (x, y) = (-6.0 + i as f64 * 1.1 + 0.13 * ((i * j) % 5) as f64, -4.0 + j as f64 * 1.05 + 0.11 * ((i + 2 * j) % 4) as f64);
                posts.push([x, y]);
                posts.push([x + 0.02, y + 0.01]);
            }
        }
        let lined = LineMapConfig { keep_unlined: false, ..Default::default() };
        assert!(LineMap2d::build(&posts, &lined).is_empty());
        let map = LineMap2d::build(&posts, &LineMapConfig::default());
        assert!(map.len() >= posts.len() / 2, "{}", map.len());
        let truth: [f64; 3] = [0.3, -0.2, 0.1];
        let (s, c) = truth[2].sin_cos();
        let scan: Vec<[f32; 2]> = posts.iter().map(|p| {
            let (dx, dy) = (p[0] - truth[0], p[1] - truth[1]);
            [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32]
        }).collect();
        let start = [truth[0] + 0.06, truth[1] - 0.05, truth[2] + 1f64.to_radians()];
        let r = align(&map, &scan, start, None, &IcpConfig::default());
        assert!((r.pose[0] - truth[0]).abs() < 1e-3 && (r.pose[1] - truth[1]).abs() < 1e-3 && wrap(r.pose[2] - truth[2]).abs() < 1e-4, "{r:?}");
        assert!(r.inlier_fraction > 0.95, "{r:?}");
    }

    #[test]
    fn an_empty_scan_or_map_does_not_converge() {
        let map = LineMap2d::build(&room(), &LineMapConfig::default());
        assert!(!align(&map, &[], [0.0; 3], None, &IcpConfig::default()).converged);
        let empty = LineMap2d::build(&[], &LineMapConfig::default());
        assert!(empty.is_empty());
        assert!(!align(&empty, &[[1.0, 0.0]], [0.0; 3], None, &IcpConfig::default()).converged);
    }
}
