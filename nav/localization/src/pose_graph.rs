//! Pose-graph optimisation on SE(2): keyframe poses (x, y, yaw) as nodes,
//! relative-pose measurements (odometry between consecutive keyframes,
//! loop closures) as edges with an information matrix; Gauss-Newton with
//! the error and Jacobians of Grisetti et al.'s tutorial on graph-based
//! SLAM (2010), the first node held fixed. The normal equations are
//! block-sparse (3x3 blocks, one per node pair that shares an edge) and are
//! solved by conjugate gradients with a block-Jacobi preconditioner, which
//! stays linear in the edges for the few thousand keyframes of a patrol.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::error::{LocalizationError, Result};

/// `to` in `from`'s frame, with its information (inverse covariance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge2 {
    pub from: usize,
    pub to: usize,
    pub measurement: [f64; 3],
    pub information: [[f64; 3]; 3],
}

#[derive(Debug, Clone)]
pub struct PoseGraph2 {
    pub poses: Vec<[f64; 3]>,
    pub edges: Vec<Edge2>,
    /// Per edge: the Dynamic Covariance Scaling kernel's Phi (Agarwal et
    /// al. 2013) for an edge that may be wrong (a loop closure), None for
    /// a plain least-squares edge.
    kernels: Vec<Option<f64>>,
    /// Every kernel's Phi is multiplied by this (1 but during a graduated optimisation).
    phi_scale: f64,
}

impl Default for PoseGraph2 {
    fn default() -> Self {
        Self { poses: Vec::new(), edges: Vec::new(), kernels: Vec::new(), phi_scale: 1.0 }
    }
}

/// How an optimisation went: the weighted squared error before and after.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OptimizeReport {
    pub initial_chi2: f64,
    pub final_chi2: f64,
    pub iterations: u32,
}

/// `b` in `a`'s frame.
pub fn between(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (s, c) = a[2].sin_cos();
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    [c * dx + s * dy, -s * dx + c * dy, wrap(b[2] - a[2])]
}

/// `a` composed with `b` (b in a's frame).
pub fn compose(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (s, c) = a[2].sin_cos();
    [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2])]
}

pub fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl PoseGraph2 {
    pub fn add_pose(&mut self, pose: [f64; 3]) -> usize {
        self.poses.push(pose);
        self.poses.len() - 1
    }

    pub fn add_edge(&mut self, edge: Edge2) -> Result<()> {
        if edge.from >= self.poses.len() || edge.to >= self.poses.len() || edge.from == edge.to {
            return Err(LocalizationError::Input(format!("pose graph: edge {} -> {} over {} poses", edge.from, edge.to, self.poses.len())));
        }
        if edge.measurement.iter().chain(edge.information.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(LocalizationError::Input(format!("pose graph: edge {} -> {} has a non-finite measurement or information", edge.from, edge.to)));
        }
        self.edges.push(edge);
        self.kernels.push(None);
        Ok(())
    }

    /// An edge under Dynamic Covariance Scaling: its information is scaled
    /// by `s^2`, `s = min(1, 2 Phi / (Phi + chi2))`, so an edge that
    /// disagrees with the rest of the graph (a wrong loop closure) loses its
    /// pull instead of bending the map. `phi` > 0 (1 is the paper's choice).
    pub fn add_robust_edge(&mut self, edge: Edge2, phi: f64) -> Result<()> {
        if !(phi.is_finite() && phi > 0.0) {
            return Err(LocalizationError::Input(format!("pose graph: DCS Phi {phi} must be finite and > 0")));
        }
        self.add_edge(edge)?;
        if let Some(k) = self.kernels.last_mut() {
            *k = Some(phi);
        }
        Ok(())
    }

    /// Drops every edge from `len` on (a pass that re-derives its edges replaces the last pass's).
    pub fn truncate_edges(&mut self, len: usize) {
        self.edges.truncate(len);
        self.kernels.truncate(len);
    }

    /// The DCS scale of edge `index` at the current poses (1 for a plain edge).
    pub fn edge_scale(&self, index: usize) -> f64 {
        let e = &self.edges[index];
        match self.kernels.get(index).copied().flatten() {
            None => 1.0,
            Some(phi) => {
                let phi = phi * self.phi_scale;
                let r = self.error(e);
                let chi2 = (r.transpose() * info(e) * r)[(0, 0)];
                (2.0 * phi / (phi + chi2)).min(1.0)
            }
        }
    }

    /// Edge `index`'s information with its kernel's scale applied.
    fn weighted_info(&self, index: usize) -> Matrix3<f64> {
        let s = self.edge_scale(index);
        info(&self.edges[index]) * (s * s)
    }

    /// The error of one edge: the measurement's inverse times the poses' relative pose.
    fn error(&self, e: &Edge2) -> Vector3<f64> {
        let rel = between(self.poses[e.from], self.poses[e.to]);
        let z = e.measurement;
        let d = between(z, rel);
        Vector3::new(d[0], d[1], d[2])
    }

    /// The weighted squared error over all edges.
    pub fn chi2(&self) -> f64 {
        self.edges.iter().enumerate().map(|(k, e)| {
            let r = self.error(e);
            (r.transpose() * self.weighted_info(k) * r)[(0, 0)]
        }).sum()
    }

    /// Gauss-Newton under graduated kernels (graduated non-convexity, Yang
    /// et al. 2020): the robust edges' Phi starts `phi_scales[0]` times its
    /// value (nearly plain least squares, so a true closure far from the
    /// odometry's estimate still pulls) and shrinks phase by phase to its
    /// own, where an edge that disagrees with the rest is switched off. DCS
    /// at its final Phi alone, started from a drifted estimate, would switch
    /// off true closures too. `max_iterations` per phase.
    pub fn optimize_graduated(&mut self, phi_scales: &[f64], max_iterations: u32, tolerance: f64) -> OptimizeReport {
        let initial_chi2 = self.chi2();
        let mut iterations = 0;
        for &scale in phi_scales.iter().chain(std::iter::once(&1.0)) {
            self.phi_scale = scale.max(1.0);
            iterations += self.optimize(max_iterations, tolerance).iterations;
        }
        self.phi_scale = 1.0;
        OptimizeReport { initial_chi2, final_chi2: self.chi2(), iterations }
    }

    /// Gauss-Newton until the step is below `tolerance` (metres and
    /// radians) or `max_iterations`; node 0 stays fixed.
    pub fn optimize(&mut self, max_iterations: u32, tolerance: f64) -> OptimizeReport {
        let initial_chi2 = self.chi2();
        let mut iterations = 0;
        for _ in 0..max_iterations {
            iterations += 1;
            let step = self.gauss_newton_step();
            let mut largest = 0.0f64;
            for (k, d) in step.iter().enumerate().skip(1) {
                let p = &mut self.poses[k];
                p[0] += d[0];
                p[1] += d[1];
                p[2] = wrap(p[2] + d[2]);
                largest = largest.max(d.iter().fold(0.0f64, |m, v| m.max(v.abs())));
            }
            if largest < tolerance {
                break;
            }
        }
        OptimizeReport { initial_chi2, final_chi2: self.chi2(), iterations }
    }

    /// One linearisation: H dx = -b over the free nodes (1..n), by PCG.
    fn gauss_newton_step(&self) -> Vec<[f64; 3]> {
        let n = self.poses.len();
        let mut blocks: HashMap<(usize, usize), Matrix3<f64>> = HashMap::new();
        let mut b = vec![Vector3::zeros(); n];
        for (k, e) in self.edges.iter().enumerate() {
            let (a, bj) = self.jacobians(e);
            let omega = self.weighted_info(k);
            let r = self.error(e);
            let (i, j) = (e.from, e.to);
            *blocks.entry((i, i)).or_insert_with(Matrix3::zeros) += a.transpose() * omega * a;
            *blocks.entry((j, j)).or_insert_with(Matrix3::zeros) += bj.transpose() * omega * bj;
            *blocks.entry((i, j)).or_insert_with(Matrix3::zeros) += a.transpose() * omega * bj;
            *blocks.entry((j, i)).or_insert_with(Matrix3::zeros) += bj.transpose() * omega * a;
            b[i] += a.transpose() * omega * r;
            b[j] += bj.transpose() * omega * r;
        }
        // Node 0 fixed: drop its rows and columns.
        blocks.retain(|&(i, j), _| i != 0 && j != 0);
        let rhs: Vec<Vector3<f64>> = b.iter().map(|v| -v).collect();
        let x = pcg(&blocks, &rhs, n);
        x.iter().map(|v| [v[0], v[1], v[2]]).collect()
    }

    /// d error / d pose_from and d error / d pose_to (Grisetti et al., eq. 31-32).
    fn jacobians(&self, e: &Edge2) -> (Matrix3<f64>, Matrix3<f64>) {
        let xi = self.poses[e.from];
        let xj = self.poses[e.to];
        let (si, ci) = xi[2].sin_cos();
        let (sz, cz) = e.measurement[2].sin_cos();
        let ri_t = nalgebra::Matrix2::new(ci, si, -si, ci);
        let rz_t = nalgebra::Matrix2::new(cz, sz, -sz, cz);
        let dri_t = nalgebra::Matrix2::new(-si, ci, -ci, -si);
        let dt = nalgebra::Vector2::new(xj[0] - xi[0], xj[1] - xi[1]);
        let top_a = -rz_t * ri_t;
        let col = rz_t * dri_t * dt;
        let top_b = rz_t * ri_t;
        let a = Matrix3::new(top_a[(0, 0)], top_a[(0, 1)], col[0], top_a[(1, 0)], top_a[(1, 1)], col[1], 0.0, 0.0, -1.0);
        let bj = Matrix3::new(top_b[(0, 0)], top_b[(0, 1)], 0.0, top_b[(1, 0)], top_b[(1, 1)], 0.0, 0.0, 0.0, 1.0);
        (a, bj)
    }
}

fn info(e: &Edge2) -> Matrix3<f64> {
    let m = &e.information;
    Matrix3::new(m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2])
}

/// Conjugate gradients on the block-sparse system, block-Jacobi preconditioned.
fn pcg(blocks: &HashMap<(usize, usize), Matrix3<f64>>, rhs: &[Vector3<f64>], n: usize) -> Vec<Vector3<f64>> {
    let mut rows: Vec<Vec<(usize, Matrix3<f64>)>> = vec![Vec::new(); n];
    for (&(i, j), m) in blocks {
        rows[i].push((j, *m));
    }
    let precond: Vec<Matrix3<f64>> = (0..n)
        .map(|i| blocks.get(&(i, i)).and_then(|m| m.try_inverse()).unwrap_or_else(Matrix3::zeros))
        .collect();
    let apply = |x: &[Vector3<f64>]| -> Vec<Vector3<f64>> { rows.iter().map(|row| row.iter().fold(Vector3::zeros(), |acc, (j, m)| acc + m * x[*j])).collect() };
    let dot = |a: &[Vector3<f64>], b: &[Vector3<f64>]| -> f64 { a.iter().zip(b).map(|(u, v)| u.dot(v)).sum() };
    let mut x = vec![Vector3::zeros(); n];
    let mut r: Vec<Vector3<f64>> = rhs.to_vec();
    r[0] = Vector3::zeros();
    let mut z: Vec<Vector3<f64>> = r.iter().zip(&precond).map(|(v, p)| p * v).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let norm0 = dot(&r, &r).sqrt();
    if norm0 == 0.0 {
        return x;
    }
    for _ in 0..(30 * n).max(100) {
        let ap = apply(&p);
        let pap = dot(&p, &ap);
        if !(pap.is_finite() && pap > 0.0) {
            break;
        }
        let alpha = rz / pap;
        for k in 0..n {
            x[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        if dot(&r, &r).sqrt() < 1e-12 * norm0 {
            break;
        }
        z = r.iter().zip(&precond).map(|(v, m)| m * v).collect();
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + beta * p[k];
        }
    }
    x
}

/// An information matrix with the given standard deviations (metres, metres, radians).
pub fn information_of(sigma_xy_m: f64, sigma_yaw_rad: f64) -> [[f64; 3]; 3] {
    let t = 1.0 / (sigma_xy_m * sigma_xy_m);
    let r = 1.0 / (sigma_yaw_rad * sigma_yaw_rad);
    [[t, 0.0, 0.0], [0.0, t, 0.0], [0.0, 0.0, r]]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Poses along x with unit information: a linear least-squares problem
    /// whose solution is known in closed form (x1 = 1.1, x2 = 2.2).
    #[test]
    fn a_chain_with_a_loop_edge_matches_the_closed_form() {
        let mut g = PoseGraph2::default();
        for x in [0.0, 1.0, 2.0] {
            g.add_pose([x, 0.0, 0.0]);
        }
        let id = information_of(1.0, 1.0);
        for (from, to, dx) in [(0, 1, 1.0), (1, 2, 1.0), (0, 2, 2.3)] {
            g.add_edge(Edge2 { from, to, measurement: [dx, 0.0, 0.0], information: id }).unwrap();
        }
        let r = g.optimize(10, 1e-12);
        assert!((g.poses[1][0] - 1.1).abs() < 1e-9 && (g.poses[2][0] - 2.2).abs() < 1e-9, "{:?}", g.poses);
        assert!(g.poses.iter().all(|p| p[1].abs() < 1e-9 && p[2].abs() < 1e-9));
        // chi2 at the optimum: three residuals of 0.1.
        assert!((r.final_chi2 - 0.03).abs() < 1e-9 && r.initial_chi2 > r.final_chi2, "{r:?}");
        assert_eq!(g.poses[0], [0.0, 0.0, 0.0]);
    }

    /// 41 poses around a 10 m square, one metre apart, the last back at the start.
    fn square_loop() -> Vec<[f64; 3]> {
        (0..41)
            .map(|k| {
                let side = (k / 10).min(3);
                let s = (k % 10) as f64 + if k == 40 { 10.0 } else { 0.0 };
                let yaw = side as f64 * std::f64::consts::FRAC_PI_2;
                let corner = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]][side];
                [corner[0] + s * yaw.cos(), corner[1] + s * yaw.sin(), wrap(yaw)]
            })
            .collect()
    }

    /// The graph of odometry along `truth` that scales every step's distance
    /// by `distance_scale` and turns `extra_turn_deg` too far per step: poses
    /// dead-reckoned from the first, one edge per step.
    fn drifting_odometry(truth: &[[f64; 3]], distance_scale: f64, extra_turn_deg: f64) -> PoseGraph2 {
        let mut g = PoseGraph2::default();
        let mut odo = truth[0];
        g.add_pose(odo);
        for k in 1..truth.len() {
            let mut z = between(truth[k - 1], truth[k]);
            z[0] *= distance_scale;
            z[2] += extra_turn_deg.to_radians();
            odo = compose(odo, z);
            g.add_pose(odo);
            g.add_edge(Edge2 { from: k - 1, to: k, measurement: z, information: information_of(0.05, 0.02) }).unwrap();
        }
        g
    }

    /// A 40-pose loop around a square; odometry that overestimates distance
    /// by 4 % and turns 1 degree too far per step, exact loop closures at
    /// the corner the loop returns to: the optimised poses land near the
    /// truth, far nearer than the odometry's.
    #[test]
    fn loop_closure_pulls_a_drifting_square_back_onto_the_truth() {
        let truth = square_loop();
        let mut g = drifting_odometry(&truth, 1.04, 1.0);
        let odo = g.poses[40];
        let drift = (odo[0] - truth[40][0]).hypot(odo[1] - truth[40][1]);
        assert!(drift > 1.0, "odometry only {drift} m off");
        // Back at the start: the last pose seen from the first, exactly.
        g.add_edge(Edge2 { from: 0, to: 40, measurement: between(truth[0], truth[40]), information: information_of(0.01, 0.005) }).unwrap();
        g.add_edge(Edge2 { from: 1, to: 40, measurement: between(truth[1], truth[40]), information: information_of(0.01, 0.005) }).unwrap();
        let r = g.optimize(20, 1e-9);
        let worst = g.poses.iter().zip(&truth).map(|(p, t)| (p[0] - t[0]).hypot(p[1] - t[1])).fold(0.0, f64::max);
        let end = (g.poses[40][0] - truth[40][0]).hypot(g.poses[40][1] - truth[40][1]);
        assert!(end < 0.05, "end {end} m off");
        // The distributed error: the systematic bias cannot vanish, but it shrinks by far.
        assert!(worst < 0.35 * drift, "worst {worst} m, odometry {drift} m");
        assert!(r.final_chi2 < 0.01 * r.initial_chi2, "{r:?}");
    }

    #[test]
    fn consistent_measurements_are_recovered_exactly_from_a_perturbed_start() {
        let truth = [[0.0, 0.0, 0.0], [2.0, 1.0, 0.5], [3.0, 3.0, 2.0], [0.5, 4.0, -2.5], [-1.0, 1.5, 3.0]];
        let mut g = PoseGraph2::default();
        for (k, t) in truth.iter().enumerate() {
            let jitter = if k == 0 { 0.0 } else { 0.3 };
            g.add_pose([t[0] + jitter, t[1] - jitter, wrap(t[2] + jitter)]);
        }
        for (i, j) in [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0), (1, 3)] {
            g.add_edge(Edge2 { from: i, to: j, measurement: between(truth[i], truth[j]), information: information_of(0.1, 0.05) }).unwrap();
        }
        g.optimize(30, 1e-12);
        for (p, t) in g.poses.iter().zip(&truth) {
            assert!((p[0] - t[0]).abs() < 1e-7 && (p[1] - t[1]).abs() < 1e-7 && wrap(p[2] - t[2]).abs() < 1e-7, "{p:?} vs {t:?}");
        }
        assert!(g.chi2() < 1e-12);
        assert!(g.add_edge(Edge2 { from: 0, to: 9, measurement: [0.0; 3], information: information_of(1.0, 1.0) }).is_err());
    }

    /// The drifting square with its true closure and a false one (the end
    /// "seen" 3 m and 40 degrees away from the truth): plain least squares
    /// bends the map towards the false edge; under DCS the false edge's
    /// scale collapses and the map stays as good as with the true edge alone.
    #[test]
    fn a_false_loop_closure_is_switched_off_by_dcs() {
        let truth = square_loop();
        let build = |robust: bool| {
            let mut g = drifting_odometry(&truth, 1.02, 0.5);
            let good = Edge2 { from: 0, to: 40, measurement: between(truth[0], truth[40]), information: information_of(0.02, 0.01) };
            let bad = Edge2 { from: 5, to: 35, measurement: compose(between(truth[5], truth[35]), [3.0, 0.0, 40f64.to_radians()]), information: information_of(0.02, 0.01) };
            if robust {
                g.add_robust_edge(good, 1.0).unwrap();
                g.add_robust_edge(bad, 1.0).unwrap();
            } else {
                g.add_edge(good).unwrap();
                g.add_edge(bad).unwrap();
            }
            g.optimize_graduated(&[1e4, 1e3, 1e2, 1e1], 20, 1e-9);
            let worst = g.poses.iter().zip(&truth).map(|(p, t)| (p[0] - t[0]).hypot(p[1] - t[1])).fold(0.0, f64::max);
            (g, worst)
        };
        let (_, plain) = build(false);
        let (mut g, robust) = build(true);
        let n = g.edges.len();
        assert!(g.edge_scale(n - 1) < 0.05, "false edge kept at scale {}", g.edge_scale(n - 1));
        assert!(g.edge_scale(n - 2) > 0.9, "true edge scaled to {}", g.edge_scale(n - 2));
        // The drift of the odometry alone is 2 % of 40 m plus the heading error: the true
        // closure leaves well under a metre; the false edge without DCS pulls metres.
        assert!(robust < 0.6 && plain > 1.5, "worst with DCS {robust} m, without {plain} m");
        assert!(g.add_robust_edge(Edge2 { from: 0, to: 1, measurement: [0.0; 3], information: information_of(1.0, 1.0) }, 0.0).is_err());
    }
}
