//! NDT scoring by pose: the pose parametrisation (x, y, z, roll, pitch,
//! yaw; `R = Rz(yaw) Ry(pitch) Rx(roll)`, the robot's convention), the
//! rotation's derivatives the engine's scorer takes, Magnusson's Gaussian
//! fit constants (d1, d2 from the outlier ratio and the resolution), the
//! [`NdtScorer`] trait the optimiser runs against, and the nearest-voxel
//! transformation likelihood (NVTL, as Autoware reports it).
//!
//! The per-point sums themselves (score, gradient, Hessian over DIRECT7 or
//! DIRECT1 neighbours) live in the engine: `ndt_score_cpu` (f64, the
//! reference) and the WGSL scorer, both behind [`EngineScorer`].

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion};
use sheepdog_engine::ndt::{NdtGrid, NdtNeighbours, NdtPoseDerivatives, NdtScoreConfig, NdtScorerEngine, NdtSums};
use sheepdog_engine::Device;

use crate::error::Result;
use crate::ndt_map::NdtLayer;

/// x, y, z (metres), roll, pitch, yaw (radians): `world_from_scan` as
/// `Translation(x, y, z) * Rz(yaw) * Ry(pitch) * Rx(roll)`.
pub type Pose6 = [f64; 6];

pub fn pose_to_isometry(p: &Pose6) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), UnitQuaternion::from_euler_angles(p[3], p[4], p[5]))
}

pub fn isometry_to_pose(iso: &Isometry3<f64>) -> Pose6 {
    let (r, p, y) = iso.rotation.euler_angles();
    let t = iso.translation.vector;
    [t.x, t.y, t.z, r, p, y]
}

fn rx(a: f64, order: u8) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    match order {
        0 => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        1 => Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s),
        _ => Matrix3::new(0.0, 0.0, 0.0, 0.0, -c, s, 0.0, -s, -c),
    }
}

fn ry(a: f64, order: u8) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    match order {
        0 => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        1 => Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s),
        _ => Matrix3::new(-c, 0.0, -s, 0.0, 0.0, 0.0, s, 0.0, -c),
    }
}

fn rz(a: f64, order: u8) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    match order {
        0 => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        1 => Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0),
        _ => Matrix3::new(-c, s, 0.0, -s, -c, 0.0, 0.0, 0.0, 0.0),
    }
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]])
}

/// The rotation of a pose and its first and second derivatives by roll,
/// pitch and yaw (the closed forms behind Magnusson's eqs. 6.19 and 6.21,
/// for the z-y-x order).
pub fn pose_derivatives(p: &Pose6) -> NdtPoseDerivatives {
    let (r, pi, y) = (p[3], p[4], p[5]);
    // R(order of roll, order of pitch, order of yaw derivative).
    let m = |a: u8, b: u8, c: u8| rz(y, c) * ry(pi, b) * rx(r, a);
    NdtPoseDerivatives {
        rotation: rows(&m(0, 0, 0)),
        translation: [p[0], p[1], p[2]],
        d_rotation: [rows(&m(1, 0, 0)), rows(&m(0, 1, 0)), rows(&m(0, 0, 1))],
        d2_rotation: [rows(&m(2, 0, 0)), rows(&m(1, 1, 0)), rows(&m(1, 0, 1)), rows(&m(0, 2, 0)), rows(&m(0, 1, 1)), rows(&m(0, 0, 2))],
    }
}

/// Magnusson's (and PCL's) fit of a Gaussian to the mixture of the voxel's
/// normal and a uniform outlier density: returns (d1, d2).
pub fn gauss_constants(outlier_ratio: f64, resolution_m: f64) -> (f64, f64) {
    let c1 = 10.0 * (1.0 - outlier_ratio);
    let c2 = outlier_ratio / resolution_m.powi(3);
    let d3 = -c2.ln();
    let d1 = -(c1 + c2).ln() - d3;
    let d2 = -2.0 * ((-(c1 * (-0.5f64).exp() + c2).ln() - d3) / d1).ln();
    (d1, d2)
}

/// What the optimiser needs from a scorer of one map resolution.
pub trait NdtScorer: Send {
    fn resolution_m(&self) -> f64;
    /// The scan (scan frame) the following calls score.
    fn set_scan(&mut self, points: &[[f32; 3]]) -> Result<()>;
    /// Score, gradient and (when asked) Hessian at a pose.
    fn derivatives(&mut self, pose: &Pose6, with_hessian: bool) -> Result<NdtSums>;
    /// The nearest-voxel transformation likelihood of the scan at a pose:
    /// per point the best neighbour voxel's score term, averaged over the
    /// points that have one (0 when none has).
    fn nvtl(&mut self, pose: &Pose6) -> f64 {
        self.nvtl_split(pose, f32::INFINITY).0
    }
    /// The NVTL of the whole scan, and of its points at least `min_z_m`
    /// high in the scan frame (a robot-frame scan's obstacles, without the
    /// ground that fits a planar match anywhere on a flat site).
    fn nvtl_split(&mut self, pose: &Pose6, min_z_m: f32) -> (f64, f64);
    /// "cpu" or "gpu".
    fn backend(&self) -> &'static str;
}

/// A scorer on the engine (GPU adapter or the f64 CPU reference) over one
/// layer of the map.
pub struct EngineScorer {
    engine: NdtScorerEngine,
    grid: Arc<NdtGrid>,
    config: NdtScoreConfig,
    scan: Vec<[f32; 3]>,
    /// Per point of the scan its NVTL term (reused buffer).
    terms: Vec<Option<f64>>,
    backend: &'static str,
}

impl EngineScorer {
    pub fn new(device: &Device, layer: &NdtLayer, outlier_ratio: f64, neighbours: NdtNeighbours, max_points: usize) -> Result<Self> {
        let grid = Arc::new(layer.engine_grid()?);
        let (d1, d2) = gauss_constants(outlier_ratio, layer.resolution_m);
        let engine = NdtScorerEngine::new(device, grid.clone(), max_points)?;
        Ok(Self { engine, grid, config: NdtScoreConfig { d1, d2, neighbours, planar: false }, scan: Vec::new(), terms: Vec::new(), backend: device.backend_name() })
    }

    /// Scores only x, y and yaw's derivatives (see `NdtScoreConfig::planar`).
    pub fn with_planar(mut self, planar: bool) -> Self {
        self.config.planar = planar;
        self
    }

    /// On the CPU backend, scores over the thread pool or on the calling
    /// thread alone (see `NdtScorerEngine::set_parallel`).
    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.engine.set_parallel(parallel);
        self
    }

    pub fn config(&self) -> &NdtScoreConfig {
        &self.config
    }
}

impl NdtScorer for EngineScorer {
    fn resolution_m(&self) -> f64 {
        self.grid.resolution_m
    }

    fn set_scan(&mut self, points: &[[f32; 3]]) -> Result<()> {
        self.scan.clear();
        self.scan.extend(points.iter().filter(|p| p.iter().all(|v| v.is_finite())));
        Ok(self.engine.set_points(&self.scan)?)
    }

    fn derivatives(&mut self, pose: &Pose6, with_hessian: bool) -> Result<NdtSums> {
        Ok(self.engine.score(&pose_derivatives(pose), &self.config, with_hessian)?)
    }

    fn nvtl_split(&mut self, pose: &Pose6, min_z_m: f32) -> (f64, f64) {
        let mut terms = std::mem::take(&mut self.terms);
        match self.engine.cpu() {
            // Through the CPU scorer's neighbour cache: the scan it holds is `self.scan`.
            Some(cpu) => cpu.best_terms(&pose_derivatives(pose), &self.config, &mut terms),
            None => best_terms(&self.grid, &self.scan, pose, &self.config, &mut terms),
        }
        let mean = |pick: &dyn Fn(&[f32; 3]) -> bool| {
            let (sum, n) = self.scan.iter().zip(&terms).filter(|(p, _)| pick(p)).filter_map(|(_, t)| *t).fold((0.0, 0usize), |(s, n), t| (s + t, n + 1));
            if n == 0 {
                0.0
            } else {
                sum / n as f64
            }
        };
        let split = (mean(&|_| true), mean(&|p| p[2] >= min_z_m));
        self.terms = terms;
        split
    }

    fn backend(&self) -> &'static str {
        self.backend
    }
}

/// NVTL on the CPU (one pass over the scan, no derivatives).
pub fn nvtl(grid: &NdtGrid, points: &[[f32; 3]], pose: &Pose6, config: &NdtScoreConfig) -> f64 {
    let mut terms = Vec::new();
    best_terms(grid, points, pose, config, &mut terms);
    let (sum, n) = terms.iter().flatten().fold((0.0, 0usize), |(s, n), t| (s + t, n + 1));
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Per point its best neighbour voxel's score term (None without one), as
/// `CpuNdtScorer::best_terms` computes them on the engine.
pub fn best_terms(grid: &NdtGrid, points: &[[f32; 3]], pose: &Pose6, config: &NdtScoreConfig, out: &mut Vec<Option<f64>>) {
    let iso = pose_to_isometry(pose);
    out.clear();
    for p in points {
        let y = iso * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let key = grid.key_of([y.x, y.y, y.z]);
        let mut best: Option<f64> = None;
        for off in config.neighbours.offsets() {
            let Some(v) = grid.lookup([key[0] + off[0], key[1] + off[1], key[2] + off[2]]) else { continue };
            let (m, c) = (grid.means[v], grid.inv_covs[v]);
            let d = [y.x - m[0], y.y - m[1], y.z - m[2]];
            let q = d[0] * (c[0] * d[0] + c[1] * d[1] + c[2] * d[2]) + d[1] * (c[1] * d[0] + c[3] * d[1] + c[4] * d[2]) + d[2] * (c[2] * d[0] + c[4] * d[1] + c[5] * d[2]);
            let s = -config.d1 * (-config.d2 * q / 2.0).exp();
            best = Some(best.map_or(s, |b: f64| b.max(s)));
        }
        out.push(best);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::ndt_map::{NdtLayer, NdtMapConfig};
    use rand::{Rng, SeedableRng};

    /// A small scene with structure in every direction: ground, two walls
    /// at right angles, a slanted wall and poles.
    pub(crate) fn scene(seed: u64, n: usize) -> Vec<[f32; 3]> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut pts = Vec::with_capacity(n);
        while pts.len() < n {
            let u: f32 = rng.gen_range(-10.0..10.0);
            let h: f32 = rng.gen_range(0.0..3.0);
            let p = match rng.gen_range(0..6) {
                0 | 1 => [rng.gen_range(-10.0..10.0), rng.gen_range(-10.0..10.0), 0.0],
                2 => [10.0, u, h],
                3 => [u, -8.0, h],
                4 => [u * 0.5, 4.0 + u * 0.3, h],
                _ => {
                    let a: f32 = rng.gen_range(0.0..std::f32::consts::TAU);
                    let c = [[3.0, 2.0], [-5.0, -3.0], [6.0, -5.0]][rng.gen_range(0..3)];
                    [c[0] + 0.2 * a.cos(), c[1] + 0.2 * a.sin(), h]
                }
            };
            pts.push(p);
        }
        pts
    }

    pub(crate) fn layer(res: f64) -> NdtLayer {
        NdtLayer::build(&scene(1, 60_000), res, &NdtMapConfig::default()).unwrap()
    }

    pub(crate) fn scan_of(seed: u64, n: usize, truth: &Pose6) -> Vec<[f32; 3]> {
        let inv = pose_to_isometry(truth).inverse();
        scene(seed, n)
            .iter()
            .map(|p| {
                let q = inv * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect()
    }

    #[test]
    fn gauss_constants_match_pcl_at_one_metre() {
        // PCL's values for outlier ratio 0.55 at 1 m (computed by hand from
        // its formulas): c1 = 4.5, c2 = 0.55.
        let (d1, d2) = gauss_constants(0.55, 1.0);
        let d3 = -(0.55f64).ln();
        let want_d1 = -(5.05f64).ln() - d3;
        let want_d2 = -2.0 * ((-(4.5 * (-0.5f64).exp() + 0.55).ln() - d3) / want_d1).ln();
        assert!((d1 - want_d1).abs() < 1e-12 && (d2 - want_d2).abs() < 1e-12);
        assert!(d1 < 0.0 && d2 > 0.0);
        assert!((d1 - -2.21723).abs() < 1e-4, "{d1}");
    }

    #[test]
    fn pose_derivatives_match_finite_differences_and_nalgebra() {
        let p: Pose6 = [0.3, -1.0, 0.2, 0.1, -0.2, 0.7];
        let d = pose_derivatives(&p);
        let r = pose_to_isometry(&p).rotation.to_rotation_matrix();
        for i in 0..3 {
            for j in 0..3 {
                assert!((d.rotation[i][j] - r[(i, j)]).abs() < 1e-12);
            }
        }
        let h = 1e-5;
        let pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
        for a in 0..3 {
            let (mut lo, mut hi) = (p, p);
            lo[3 + a] -= h;
            hi[3 + a] += h;
            let (dl, dh) = (pose_derivatives(&lo), pose_derivatives(&hi));
            for i in 0..3 {
                for j in 0..3 {
                    let fd = (dh.rotation[i][j] - dl.rotation[i][j]) / (2.0 * h);
                    assert!((fd - d.d_rotation[a][i][j]).abs() < 1e-8);
                }
            }
            for (k, &(x, y)) in pairs.iter().enumerate().filter(|(_, (x, _))| *x == a) {
                for i in 0..3 {
                    for j in 0..3 {
                        let fd = (dh.d_rotation[y][i][j] - dl.d_rotation[y][i][j]) / (2.0 * h);
                        assert!((fd - d.d2_rotation[k][i][j]).abs() < 1e-8, "pair {x}{y}");
                    }
                }
            }
        }
        let back = isometry_to_pose(&pose_to_isometry(&p));
        assert!(back.iter().zip(p).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    fn cpu_scorer(layer: &NdtLayer, neighbours: NdtNeighbours, scan: &[[f32; 3]]) -> EngineScorer {
        let mut s = EngineScorer::new(&Device::Cpu, layer, 0.55, neighbours, scan.len()).unwrap();
        s.set_scan(scan).unwrap();
        s
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let layer = layer(1.0);
        let truth: Pose6 = [0.4, -0.3, 0.05, 0.02, -0.01, 0.15];
        let scan = scan_of(2, 2000, &truth);
        for neighbours in [NdtNeighbours::Direct7, NdtNeighbours::Direct1] {
            let mut s = cpu_scorer(&layer, neighbours, &scan);
            let at: Pose6 = [0.3, -0.2, 0.0, 0.0, 0.0, 0.1];
            let base = s.derivatives(&at, true).unwrap();
            assert!(base.score > 100.0, "{}", base.score);
            // Steps small enough that few points change voxel.
            let h = 1e-6;
            for k in 0..6 {
                let (mut lo, mut hi) = (at, at);
                lo[k] -= h;
                hi[k] += h;
                let (sl, sh) = (s.derivatives(&lo, true).unwrap(), s.derivatives(&hi, true).unwrap());
                let fd = (sh.score - sl.score) / (2.0 * h);
                let g = base.gradient[k];
                assert!((fd - g).abs() <= 1e-4 * g.abs().max(1.0), "{neighbours:?} gradient {k}: fd {fd} vs {g}");
                for l in 0..6 {
                    let fd = (sh.gradient[l] - sl.gradient[l]) / (2.0 * h);
                    let hh = base.hessian[k][l];
                    let scale = base.hessian[l][l].abs().max(base.hessian[k][k].abs()).max(1.0);
                    assert!((fd - hh).abs() <= 1e-4 * scale, "{neighbours:?} hessian {k}{l}: fd {fd} vs {hh}");
                }
            }
        }
    }

    /// The split NVTL through the CPU scorer's neighbour cache (filled by
    /// a derivative pass at another pose) against the plain reference over
    /// the whole scan and over its points above the cut.
    #[test]
    fn the_split_nvtl_matches_the_reference_over_the_scan_and_its_upper_part() {
        let layer = layer(0.5);
        let truth: Pose6 = [0.4, -0.3, 0.0, 0.0, 0.0, 0.15];
        let scan = scan_of(4, 3000, &truth);
        let mut s = cpu_scorer(&layer, NdtNeighbours::Direct7, &scan);
        let at: Pose6 = [0.45, -0.32, 0.0, 0.0, 0.0, 0.16];
        s.derivatives(&[0.3, -0.2, 0.0, 0.0, 0.0, 0.1], true).unwrap();
        let (all, above) = s.nvtl_split(&at, 1.0);
        let grid = layer.engine_grid().unwrap();
        let upper: Vec<[f32; 3]> = scan.iter().copied().filter(|p| p[2] >= 1.0).collect();
        assert!(upper.len() > 300 && upper.len() < scan.len() - 300, "{}", upper.len());
        let (want_all, want_above) = (nvtl(&grid, &scan, &at, s.config()), nvtl(&grid, &upper, &at, s.config()));
        assert!(want_all > 0.1 && want_above > 0.1 && (want_all - want_above).abs() > 1e-3, "{want_all} {want_above}");
        assert!((all - want_all).abs() < 1e-9 && (above - want_above).abs() < 1e-9, "{all} vs {want_all}, {above} vs {want_above}");
        assert_eq!(s.nvtl(&at), all);
    }

    #[test]
    fn the_score_peaks_at_the_truth_and_nvtl_drops_away_from_it() {
        let layer = layer(1.0);
        let truth: Pose6 = [0.4, -0.3, 0.0, 0.0, 0.0, 0.15];
        let scan = scan_of(3, 2000, &truth);
        let mut s = cpu_scorer(&layer, NdtNeighbours::Direct7, &scan);
        let at_truth = s.derivatives(&truth, false).unwrap().score;
        let off: Pose6 = [0.7, -0.3, 0.0, 0.0, 0.0, 0.15];
        assert!(s.derivatives(&off, false).unwrap().score < 0.8 * at_truth);
        let (n_truth, n_off) = (s.nvtl(&truth), s.nvtl(&off));
        assert!(n_truth > 1.5 * n_off, "{n_truth} vs {n_off}");
        // An empty scan scores 0 everywhere, no panic.
        s.set_scan(&[]).unwrap();
        assert_eq!(s.derivatives(&truth, true).unwrap().score, 0.0);
        assert_eq!(s.nvtl(&truth), 0.0);
    }
}
