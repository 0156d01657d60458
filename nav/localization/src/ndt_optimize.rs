//! The NDT optimiser, plain CPU code over any [`NdtScorer`]: Newton steps
//! (saddle-free: the Hessian's eigenvalues taken by magnitude and floored,
//! so a step is always uphill), clamped to a trust region and backtracked
//! until the score rises (Armijo), coarse to fine over the map's
//! resolutions. The result carries its health: convergence, NVTL, the
//! Hessian, the Laplace covariance and the directions the scan does not
//! constrain (a corridor's axis, an open field's plane).

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector6};
use serde::Serialize;
use sheepdog_engine::ndt::{NdtNeighbours, NdtSums};
use sheepdog_engine::Device;

use crate::cloud::{voxel_grid, PointCloud};
use crate::correlative::{CorrelativeGrid, SearchWindow, DEFAULT_LEVELS};
use crate::error::{LocalizationError, Result};
use crate::ndt_map::NdtMap;
use crate::ndt_score::{EngineScorer, NdtScorer, Pose6};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NdtAlignConfig {
    /// Share of the scan taken as outliers in the Gaussian fit (PCL: 0.55).
    pub outlier_ratio: f64,
    pub neighbours: NdtNeighbours,
    /// Newton iterations per resolution.
    pub max_iterations: u32,
    /// Converged when a step moves the pose by less than this (norm of
    /// the six parameters, metres and radians, as PCL's epsilon).
    pub epsilon: f64,
    /// The same at the coarser resolutions.
    pub coarse_epsilon: f64,
    /// Trust region: a step moves at most this fraction of the resolution
    /// in translation, and at most `max_step_rad` in rotation.
    pub max_step_resolution_fraction: f64,
    pub max_step_rad: f64,
    /// A scan with fewer (finite) points is not aligned at all.
    pub min_points: usize,
    /// Coarser resolutions match the scan voxel-filtered to this fraction
    /// of their resolution (0: the whole scan everywhere); the finest always
    /// takes the whole scan. Half the resolution was too coarse: centroids
    /// of leaves that straddle a wall and the ground float in the air.
    pub coarse_leaf_fraction: f64,
    /// Before the coarsest resolution's Newton run, the score is tried at
    /// yaw offsets of up to +/- this (radians, in `yaw_search_step_rad`
    /// steps) and Newton starts from the best: NDT's own yaw basin is only
    /// a few degrees wide. 0 turns the search off.
    pub yaw_search_rad: f64,
    pub yaw_search_step_rad: f64,
    /// Before NDT, a correlative 2D search (x, y, yaw) of the scan's
    /// obstacle points against the map's (the finest layer's voxels in the
    /// same height band) within +/- `correlative_xy_m` and
    /// +/- `correlative_yaw_rad` of the initial guess: NDT's own basin is a
    /// metre or so and a few degrees. 0 turns it off (then the yaw search
    /// above runs instead).
    pub correlative_xy_m: f64,
    pub correlative_yaw_rad: f64,
    /// The height band of the obstacle points, metres above `ground_z_m`
    /// (world frame; the scan's points are levelled by the guess's z, roll and pitch).
    pub correlative_band_m: [f64; 2],
    pub ground_z_m: f64,
    /// Layers coarser than this are skipped (a prior known to a few
    /// centimetres needs no 2 m voxels); infinity runs them all.
    pub coarsest_resolution_m: f64,
    /// A direction is degenerate when its marginal information is below
    /// this fraction of the best direction's (translation and rotation apart).
    pub degenerate_ratio: f64,
    /// Solve for x, y and yaw only; z, roll and pitch stay at the initial
    /// guess's. For a robot on the ground: left free, they fit the ring
    /// pattern of a single viewpoint's map (a few tenths of a degree of
    /// pitch, centimetres of height), and x, which pitch couples to,
    /// follows them: scan-to-keyframe matching on the simulated patrol
    /// landed 0.5-2 cm ahead of the truth per keyframe, a drift of about
    /// 1 % of the distance in the map.
    pub planar: bool,
    /// On the CPU backend, score over the thread pool (true) or on the
    /// calling thread alone: a localiser's sweep of a few thousand points
    /// costs less CPU on one thread (no hand-off, no idle workers spinning).
    pub cpu_parallel: bool,
    /// `NdtResult::nvtl_above` is the NVTL of the scan's points at least
    /// this high in the scan frame (metres).
    pub nvtl_above_z_m: f32,
}

impl Default for NdtAlignConfig {
    fn default() -> Self {
        Self {
            outlier_ratio: 0.55,
            neighbours: NdtNeighbours::Direct7,
            max_iterations: 30,
            epsilon: 1e-4,
            coarse_epsilon: 1e-2,
            max_step_resolution_fraction: 0.5,
            max_step_rad: 0.15,
            min_points: 10,
            coarse_leaf_fraction: 0.25,
            yaw_search_rad: 30f64.to_radians(),
            yaw_search_step_rad: 5f64.to_radians(),
            degenerate_ratio: 0.02,
            correlative_xy_m: 3.5,
            correlative_yaw_rad: 35f64.to_radians(),
            correlative_band_m: [0.3, 3.0],
            ground_z_m: 0.0,
            coarsest_resolution_m: f64::INFINITY,
            planar: false,
            cpu_parallel: true,
            nvtl_above_z_m: 0.3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NdtResult {
    /// `world_from_scan` (x, y, z, roll, pitch, yaw).
    pub pose: Pose6,
    pub converged: bool,
    /// Newton iterations over all resolutions.
    pub iterations: u32,
    /// Of which at each resolution, coarse to fine.
    pub layer_iterations: Vec<u32>,
    /// The NDT score at the finest resolution (sum over points, PCL's sign: larger is better).
    pub score: f64,
    /// Autoware's nearest-voxel transformation likelihood at the finest resolution.
    pub nvtl: f64,
    /// The same over the scan's points at least `NdtAlignConfig::nvtl_above_z_m`
    /// high (scan frame): for a robot-frame scan its obstacles alone, which
    /// stop fitting after a kidnap while the ground still fits.
    pub nvtl_above: f64,
    /// Score Hessian at the pose (negative definite at a well-constrained optimum).
    pub hessian: [[f64; 6]; 6],
    /// Laplace approximation: the inverse of the negated Hessian (a
    /// pseudo-inverse along directions without information).
    pub covariance: [[f64; 6]; 6],
    /// Unit 6-vectors (x, y, z, roll, pitch, yaw) along which the scan
    /// barely constrains the pose.
    pub degenerate_directions: Vec<[f64; 6]>,
}

impl NdtResult {
    fn failed(init: &Pose6) -> Self {
        let mut covariance = [[0.0; 6]; 6];
        for (k, row) in covariance.iter_mut().enumerate() {
            row[k] = f64::INFINITY;
        }
        let degenerate_directions = (0..6).map(|k| std::array::from_fn(|i| if i == k { 1.0 } else { 0.0 })).collect();
        Self { pose: *init, converged: false, iterations: 0, layer_iterations: Vec::new(), score: 0.0, nvtl: 0.0, nvtl_above: 0.0, hessian: [[0.0; 6]; 6], covariance, degenerate_directions }
    }
}

/// Scorers for every resolution of a map, coarse to fine, and the optimiser over them.
pub struct NdtAligner {
    scorers: Vec<Box<dyn NdtScorer>>,
    /// The map's obstacles as a likelihood field, for the correlative stage.
    correlative: Option<CorrelativeGrid>,
    pub config: NdtAlignConfig,
}

impl NdtAligner {
    /// Scorers on `device` (GPU adapter or CPU reference) for every layer of
    /// `map`, for scans of up to `max_points`.
    pub fn new(map: &NdtMap, device: &Device, max_points: usize, config: NdtAlignConfig) -> Result<Self> {
        let mut aligner = Self::tracking(map, device, max_points, config)?;
        // Built even when the coarse stage is off: re-localisation searches it.
        aligner.correlative = obstacle_field(map, &config);
        Ok(aligner)
    }

    /// As [`NdtAligner::new`] without the obstacle field of the correlative
    /// stage and of re-localisation (an eigen-decomposition per voxel and a
    /// multi-level grid): for a tracker whose config has the correlative
    /// stage off and that never re-localises (the mapper, which rebuilds
    /// its aligner at every keyframe).
    pub fn tracking(map: &NdtMap, device: &Device, max_points: usize, config: NdtAlignConfig) -> Result<Self> {
        let scorers = map
            .layers
            .iter()
            .map(|l| EngineScorer::new(device, l, config.outlier_ratio, config.neighbours, max_points).map(|s| Box::new(s.with_planar(config.planar).with_parallel(config.cpu_parallel)) as Box<dyn NdtScorer>))
            .collect::<Result<Vec<_>>>()?;
        Self::with_scorers(scorers, config)
    }

    /// Any scorers, coarse to fine.
    pub fn with_scorers(scorers: Vec<Box<dyn NdtScorer>>, config: NdtAlignConfig) -> Result<Self> {
        if scorers.is_empty() {
            return Err(LocalizationError::Input("an NDT aligner needs at least one resolution".into()));
        }
        Ok(Self { scorers, correlative: None, config })
    }

    pub fn backend(&self) -> &'static str {
        self.scorers[0].backend()
    }

    /// Aligns a scan (scan frame) to the map from `init` (`world_from_scan`).
    /// Too few points give `converged: false` at `init`.
    pub fn align(&mut self, scan: &[[f32; 3]], init: &Pose6) -> Result<NdtResult> {
        let coarse = self.config.correlative_xy_m > 0.0 || self.config.correlative_yaw_rad > 0.0;
        self.align_from(scan, init, coarse)
    }

    /// Re-localisation when the pose is lost: the correlative search over
    /// `window` around `centre` (x, y, yaw of a `world_from_scan` guess whose
    /// z, roll and pitch are kept), NDT from each of the best `hypotheses`,
    /// and the converged result with the highest NVTL. None when no
    /// hypothesis converges (or the map has no obstacle field).
    pub fn relocalise(&mut self, scan: &[[f32; 3]], centre: &Pose6, window: &SearchWindow, hypotheses: usize) -> Result<Option<NdtResult>> {
        let Some(grid) = &self.correlative else { return Ok(None) };
        let points = obstacle_points(scan, centre, &self.config);
        if points.len() < self.config.min_points {
            return Ok(None);
        }
        let candidates = grid.search(&points, [centre[0], centre[1], centre[5]], window, hypotheses.max(1));
        let mut best: Option<NdtResult> = None;
        for c in candidates {
            let init = [c.pose[0], c.pose[1], centre[2], centre[3], centre[4], c.pose[2]];
            let r = self.align_from(scan, &init, false)?;
            tracing::debug!(correlative = c.score, nvtl = r.nvtl, converged = r.converged, x = r.pose[0], y = r.pose[1], "NDT re-localisation hypothesis");
            if r.converged && best.as_ref().is_none_or(|b| r.nvtl > b.nvtl) {
                best = Some(r);
            }
        }
        Ok(best)
    }

    fn align_from(&mut self, scan: &[[f32; 3]], init: &Pose6, coarse_search: bool) -> Result<NdtResult> {
        let finite = scan.iter().filter(|p| p.iter().all(|v| v.is_finite())).count();
        if finite < self.config.min_points || init.iter().any(|v| !v.is_finite()) {
            tracing::debug!(points = finite, "NDT: scan too small to align");
            return Ok(NdtResult::failed(init));
        }
        let mut pose = *init;
        let mut layer_iterations = Vec::with_capacity(self.scorers.len());
        let mut last = None;
        let layers = self.scorers.len();
        // The finest layer always runs, whatever the limit says.
        let first = self.scorers.iter().position(|s| s.resolution_m() <= self.config.coarsest_resolution_m).unwrap_or(layers - 1);
        for (i, scorer) in self.scorers.iter_mut().enumerate().skip(first) {
            let leaf = self.config.coarse_leaf_fraction * scorer.resolution_m();
            let coarse = if i + 1 < layers && leaf > 0.0 { Some(voxel_grid(&PointCloud::from_points(scan.to_vec()), leaf as f32)?.points) } else { None };
            match coarse {
                Some(sub) if sub.len() >= self.config.min_points => scorer.set_scan(&sub)?,
                _ => scorer.set_scan(scan)?,
            }
            // Coarse resolutions only have to bring the pose into the fine
            // one's basin: a centimetre / ten milliradians is enough there.
            let epsilon = if i + 1 < layers { self.config.epsilon.max(self.config.coarse_epsilon) } else { self.config.epsilon };
            if i == first {
                pose = match &self.correlative {
                    Some(grid) if coarse_search => correlative_start(grid, scorer.as_mut(), scan, pose, &self.config)?,
                    _ => yaw_search(scorer.as_mut(), pose, &self.config)?,
                };
            }
            let run = newton(scorer.as_mut(), pose, epsilon, &self.config)?;
            layer_iterations.push(run.iterations);
            pose = run.pose;
            last = Some(run);
        }
        let Some(run) = last else { return Ok(NdtResult::failed(init)) };
        pose[5] = wrap_angle(pose[5]);
        pose[3] = wrap_angle(pose[3]);
        let (finest, above) = self.scorers.last_mut().map(|s| s.nvtl_split(&pose, self.config.nvtl_above_z_m)).unwrap_or((0.0, 0.0));
        let health = if self.config.planar { Health::of_planar(&run.sums, self.config.degenerate_ratio) } else { Health::of(&run.sums, self.config.degenerate_ratio) };
        Ok(NdtResult {
            pose,
            converged: run.converged && run.sums.score > 0.0,
            iterations: layer_iterations.iter().sum(),
            layer_iterations,
            score: run.sums.score,
            nvtl: finest,
            nvtl_above: above,
            hessian: run.sums.hessian,
            covariance: health.covariance,
            degenerate_directions: health.degenerate,
        })
    }
}

fn wrap_angle(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

/// The obstacle field of a map: per voxel of the finest layer whose mean
/// lies in the height band, its mean and the two ends of its longest axis
/// (one standard deviation out), so walls are lines and not dots.
fn obstacle_field(map: &NdtMap, config: &NdtAlignConfig) -> Option<CorrelativeGrid> {
    let layer = map.layers.last()?;
    let (lo, hi) = (config.ground_z_m + config.correlative_band_m[0], config.ground_z_m + config.correlative_band_m[1]);
    let mut points = Vec::new();
    for v in layer.voxels.values().filter(|v| v.mean[2] > lo && v.mean[2] < hi) {
        let c = Matrix3::from_fn(|r, k| v.covariance[r][k]);
        let e = SymmetricEigen::new(c);
        let (k, l) = e.eigenvalues.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (k, &l)| if l > b.1 { (k, l) } else { b });
        let axis = e.eigenvectors.column(k) * l.max(0.0).sqrt();
        for s in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            points.push([v.mean[0] + s * axis[0], v.mean[1] + s * axis[1]]);
        }
    }
    match CorrelativeGrid::from_points(&points, 0.1, 0.2, DEFAULT_LEVELS) {
        Ok(g) => Some(g),
        Err(e) => {
            tracing::debug!("NDT: no correlative stage: {e}");
            None
        }
    }
}

/// The scan's obstacle points for the correlative stage: levelled by the
/// guess's roll and pitch, in the height band, thinned to one per 0.2 m cell.
fn obstacle_points(scan: &[[f32; 3]], init: &Pose6, config: &NdtAlignConfig) -> Vec<[f32; 2]> {
    let level = crate::ndt_score::pose_to_isometry(&[0.0, 0.0, init[2], init[3], init[4], 0.0]);
    let (lo, hi) = (config.ground_z_m + config.correlative_band_m[0], config.ground_z_m + config.correlative_band_m[1]);
    let mut seen = std::collections::HashSet::new();
    scan.iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .filter_map(|p| {
            let q = level * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let cell = ((q.x / 0.2).floor() as i64, (q.y / 0.2).floor() as i64);
            (q.z > lo && q.z < hi && seen.insert(cell)).then_some([q.x as f32, q.y as f32])
        })
        .collect()
}

/// The correlative search's best pose when NDT's coarsest score prefers it
/// to the initial guess (a guess already in the basin is kept).
fn correlative_start(grid: &CorrelativeGrid, scorer: &mut dyn NdtScorer, scan: &[[f32; 3]], init: Pose6, config: &NdtAlignConfig) -> Result<Pose6> {
    let points = obstacle_points(scan, &init, config);
    if points.len() < config.min_points {
        return yaw_search(scorer, init, config);
    }
    let window = SearchWindow { half_xy_m: config.correlative_xy_m, half_yaw_rad: config.correlative_yaw_rad, yaw_step_rad: 0.5f64.to_radians() };
    let Some(best) = grid.search(&points, [init[0], init[1], init[5]], &window, 1).first().copied() else { return Ok(init) };
    let cand: Pose6 = [best.pose[0], best.pose[1], init[2], init[3], init[4], best.pose[2]];
    // Within NDT's own basin the guess is kept (with the yaw search): the field is built from
    // 0.5 m voxels and its peak can sit a few decimetres off, which NDT
    // recovers from only where the scene constrains every direction.
    if (cand[0] - init[0]).hypot(cand[1] - init[1]) < 1.0 && wrap_angle(cand[5] - init[5]).abs() < 5f64.to_radians() {
        return yaw_search(scorer, init, config);
    }
    let (a, b) = (scorer.derivatives(&init, false)?.score, scorer.derivatives(&cand, false)?.score);
    tracing::trace!(score = best.score, ndt_init = a, ndt_candidate = b, "NDT: correlative start");
    Ok(if b > a { cand } else { init })
}

/// The pose among yaw offsets of the initial guess that scores best.
fn yaw_search(scorer: &mut dyn NdtScorer, pose: Pose6, config: &NdtAlignConfig) -> Result<Pose6> {
    if config.yaw_search_rad.is_nan() || config.yaw_search_rad <= 0.0 || config.yaw_search_step_rad.is_nan() || config.yaw_search_step_rad <= 0.0 {
        return Ok(pose);
    }
    let steps = (config.yaw_search_rad / config.yaw_search_step_rad).round().min(180.0) as i32;
    let mut best = (scorer.derivatives(&pose, false)?.score, pose);
    for k in (-steps..=steps).filter(|&k| k != 0) {
        let mut cand = pose;
        cand[5] += k as f64 * config.yaw_search_step_rad;
        let score = scorer.derivatives(&cand, false)?.score;
        if score > best.0 {
            best = (score, cand);
        }
    }
    Ok(best.1)
}

struct Run {
    pose: Pose6,
    sums: NdtSums,
    iterations: u32,
    converged: bool,
}

fn newton(scorer: &mut dyn NdtScorer, mut pose: Pose6, epsilon: f64, config: &NdtAlignConfig) -> Result<Run> {
    let mut sums = scorer.derivatives(&pose, true)?;
    let max_t = config.max_step_resolution_fraction * scorer.resolution_m();
    for it in 0..config.max_iterations {
        let (step, definite) = if config.planar {
            let (mut step, definite) = newton_step(&planar_only(&sums), max_t, config.max_step_rad);
            // Exactly: the eigen-solve leaves round-off in the fixed ones.
            step[2..5].fill(0.0);
            (step, definite)
        } else {
            newton_step(&sums, max_t, config.max_step_rad)
        };
        let slope: f64 = (0..6).map(|k| sums.gradient[k] * step[k]).sum();
        let mut alpha = 1.0;
        let mut accepted = None;
        for _ in 0..6 {
            let cand: Pose6 = std::array::from_fn(|k| pose[k] + alpha * step[k]);
            let cs = scorer.derivatives(&cand, true)?;
            if cs.score >= sums.score + 1e-4 * alpha * slope {
                accepted = Some((cand, cs));
                break;
            }
            alpha *= 0.5;
        }
        let Some((cand, cs)) = accepted else {
            // No step raises the score: at the optimum within the score's noise.
            return Ok(Run { pose, sums, iterations: it + 1, converged: true });
        };
        let moved = alpha * step.iter().map(|v| v * v).sum::<f64>().sqrt();
        pose = cand;
        sums = cs;
        // A short step is convergence only at a maximum: where the score is
        // not concave the saddle-free step is short but the pose is not done.
        if moved < epsilon && definite {
            return Ok(Run { pose, sums, iterations: it + 1, converged: true });
        }
    }
    Ok(Run { pose, sums, iterations: config.max_iterations, converged: false })
}

/// The sums with z, roll and pitch taken out of the step: their gradient
/// and couplings zeroed, their own curvature made a unit maximum, so the
/// Newton step leaves them where they are.
fn planar_only(sums: &NdtSums) -> NdtSums {
    let mut s = *sums;
    for k in [2usize, 3, 4] {
        s.gradient[k] = 0.0;
        for l in 0..6 {
            s.hessian[k][l] = 0.0;
            s.hessian[l][k] = 0.0;
        }
        s.hessian[k][k] = -1.0;
    }
    s
}

fn matrix6(m: &[[f64; 6]; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|r, c| m[r][c])
}

/// The uphill Newton step `(-H)^-1 g`, with `-H`'s eigenvalues taken by
/// magnitude and floored at 1e-6 of the largest, clamped to the trust
/// region; and whether `-H` is positive definite (a maximum nearby).
fn newton_step(sums: &NdtSums, max_t: f64, max_r: f64) -> ([f64; 6], bool) {
    let a = -matrix6(&sums.hessian);
    let g = Vector6::from_column_slice(&sums.gradient);
    let eig = SymmetricEigen::new(a);
    let top = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(top.is_finite() && top > 0.0) {
        return ([0.0; 6], true);
    }
    let definite = eig.eigenvalues.iter().all(|&l| l > 0.0);
    let inv = eig.eigenvalues.map(|l| 1.0 / l.abs().max(1e-6 * top));
    let step = eig.eigenvectors * Matrix6::from_diagonal(&inv) * eig.eigenvectors.transpose() * g;
    let mut step: [f64; 6] = std::array::from_fn(|k| step[k]);
    let nt = (step[0] * step[0] + step[1] * step[1] + step[2] * step[2]).sqrt();
    let nr = (step[3] * step[3] + step[4] * step[4] + step[5] * step[5]).sqrt();
    let scale = (max_t / nt.max(1e-300)).min(max_r / nr.max(1e-300)).min(1.0);
    step.iter_mut().for_each(|v| *v *= scale);
    (step, definite)
}

struct Health {
    covariance: [[f64; 6]; 6],
    degenerate: Vec<[f64; 6]>,
}

impl Health {
    /// [`Health::of`] for a planar solve: z, roll and pitch were not
    /// estimated (the planar scorer leaves their rows zero), so they carry
    /// no variance and are not called degenerate; the solved x, y, yaw are
    /// judged as `of` judges all six (x, y against yaw through the Schur
    /// complement).
    fn of_planar(sums: &NdtSums, ratio: f64) -> Self {
        const SOLVED: [usize; 3] = [0, 1, 5];
        let info = Matrix3::from_fn(|r, c| -sums.hessian[SOLVED[r]][SOLVED[c]]);
        let eig = SymmetricEigen::new(info);
        let top = eig.eigenvalues.max();
        let inv = eig.eigenvalues.map(|l| if top > 0.0 && l > 1e-12 * top { 1.0 / l } else { 0.0 });
        let cov = eig.eigenvectors * Matrix3::from_diagonal(&inv) * eig.eigenvectors.transpose();
        let mut covariance = [[0.0; 6]; 6];
        for r in 0..3 {
            for c in 0..3 {
                covariance[SOLVED[r]][SOLVED[c]] = cov[(r, c)];
            }
        }
        let mut degenerate = Vec::new();
        // Translation (x, y): marginal over yaw.
        let a = nalgebra::Matrix2::new(info[(0, 0)], info[(0, 1)], info[(1, 0)], info[(1, 1)]);
        let b = nalgebra::Vector2::new(info[(0, 2)], info[(1, 2)]);
        let d = info[(2, 2)];
        let marginal = if d > 0.0 { a - b * b.transpose() / d } else { a };
        let e = SymmetricEigen::new(0.5 * (marginal + marginal.transpose()));
        let best = e.eigenvalues.max();
        for k in 0..2 {
            if best.is_nan() || best <= 0.0 || e.eigenvalues[k] < ratio * best {
                let v = e.eigenvectors.column(k);
                degenerate.push([v[0], v[1], 0.0, 0.0, 0.0, 0.0]);
            }
        }
        // Yaw: its marginal information against its own scale is one
        // number; without information along it at all it is degenerate.
        let yaw = match a.try_inverse() {
            Some(ai) => d - (b.transpose() * ai * b)[(0, 0)],
            None => d,
        };
        if yaw.is_nan() || yaw <= 0.0 {
            degenerate.push([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        }
        Self { covariance, degenerate }
    }

    /// Covariance from the negated Hessian (pseudo-inverse over its positive
    /// eigenvalues), and the weak directions of the translation and the
    /// rotation, each judged on its marginal information (the Schur
    /// complement), so that metres and radians are never compared.
    fn of(sums: &NdtSums, ratio: f64) -> Self {
        let info = -matrix6(&sums.hessian);
        let eig = SymmetricEigen::new(info);
        let top = eig.eigenvalues.max();
        let inv = eig.eigenvalues.map(|l| if top > 0.0 && l > 1e-12 * top { 1.0 / l } else { 0.0 });
        let cov = eig.eigenvectors * Matrix6::from_diagonal(&inv) * eig.eigenvectors.transpose();
        let covariance = std::array::from_fn(|r| std::array::from_fn(|c| cov[(r, c)]));
        let mut degenerate = Vec::new();
        for (block, other) in [(0usize, 3usize), (3, 0)] {
            let a: Matrix3<f64> = info.fixed_view::<3, 3>(block, block).into();
            let b: Matrix3<f64> = info.fixed_view::<3, 3>(block, other).into();
            let d: Matrix3<f64> = info.fixed_view::<3, 3>(other, other).into();
            let marginal = match d.try_inverse() {
                Some(di) => a - b * di * b.transpose(),
                None => a,
            };
            let e = SymmetricEigen::new(0.5 * (marginal + marginal.transpose()));
            let best = e.eigenvalues.max();
            for k in 0..3 {
                if best.is_nan() || best <= 0.0 || e.eigenvalues[k] < ratio * best {
                    let v = e.eigenvectors.column(k);
                    let mut dir = [0.0; 6];
                    for i in 0..3 {
                        dir[block + i] = v[i];
                    }
                    degenerate.push(dir);
                }
            }
        }
        Self { covariance, degenerate }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ndt_map::NdtMapConfig;
    use crate::ndt_score::tests::{scan_of, scene};

    fn map() -> NdtMap {
        NdtMap::build(&scene(1, 120_000), &NdtMapConfig::default()).unwrap()
    }

    fn error(a: &Pose6, b: &Pose6) -> (f64, f64) {
        let t = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        let r = (0..3).map(|k| wrap_angle(a[3 + k] - b[3 + k]).abs()).fold(0.0, f64::max);
        (t, r)
    }

    #[test]
    fn recovers_a_known_offset_of_a_metre_and_ten_degrees() {
        let map = map();
        let truth: Pose6 = [0.8, -0.6, 0.05, 0.01, -0.015, 10f64.to_radians()];
        let scan = scan_of(7, 5000, &truth);
        let mut aligner = NdtAligner::new(&map, &Device::Cpu, scan.len(), NdtAlignConfig::default()).unwrap();
        let r = aligner.align(&scan, &[0.0; 6]).unwrap();
        let (et, er) = error(&r.pose, &truth);
        assert!(r.converged, "{r:?}");
        assert!(et < 0.02 && er < 0.2f64.to_radians(), "error {et} m, {} deg: {:?}", er.to_degrees(), r.pose);
        assert!(r.iterations >= 3 && r.iterations <= 90, "{}", r.iterations);
        // NVTL at 0.5 m: at most -d1 = 0.70 per point; a good fit is near half of that.
        assert!(r.nvtl > 0.3 && r.nvtl < 0.71, "{}", r.nvtl);
        assert!(r.degenerate_directions.is_empty(), "{:?}", r.degenerate_directions);
        // The covariance is the inverse of the negated Hessian.
        let prod = matrix6(&r.covariance) * (-matrix6(&r.hessian));
        assert!((prod - Matrix6::identity()).abs().max() < 1e-6);
        assert!((0..6).all(|k| r.covariance[k][k] > 0.0));
    }

    /// Planar: z, roll and pitch stay exactly at the guess's, x, y and yaw
    /// are recovered (the scan taken at the guess's height and tilt).
    #[test]
    fn a_planar_solve_moves_x_y_and_yaw_only() {
        let map = map();
        let truth: Pose6 = [0.3, -0.2, 0.0, 0.0, 0.0, 4f64.to_radians()];
        let scan = scan_of(7, 5000, &truth);
        let config = NdtAlignConfig { planar: true, yaw_search_rad: 0.0, correlative_xy_m: 0.0, correlative_yaw_rad: 0.0, ..Default::default() };
        let mut aligner = NdtAligner::new(&map, &Device::Cpu, scan.len(), config).unwrap();
        let r = aligner.align(&scan, &[0.0; 6]).unwrap();
        assert!(r.converged, "{r:?}");
        assert_eq!([r.pose[2], r.pose[3], r.pose[4]], [0.0; 3], "{:?}", r.pose);
        let (et, er) = error(&r.pose, &truth);
        assert!(et < 0.02 && er < 0.2f64.to_radians(), "error {et} m, {} deg: {:?}", er.to_degrees(), r.pose);
        // The fixed z, roll, pitch: no variance, not degenerate; x, y, yaw well constrained.
        assert!(r.degenerate_directions.is_empty(), "{:?}", r.degenerate_directions);
        assert!([0, 1, 5].iter().all(|&k| r.covariance[k][k] > 0.0) && [2, 3, 4].iter().all(|&k| r.covariance[k][k] == 0.0), "{:?}", r.covariance);
    }

    #[test]
    fn an_empty_or_tiny_scan_does_not_converge_and_does_not_panic() {
        let map = map();
        let mut aligner = NdtAligner::new(&map, &Device::Cpu, 100, NdtAlignConfig::default()).unwrap();
        let init = [1.0, 2.0, 0.0, 0.0, 0.0, 0.5];
        for scan in [vec![], vec![[1.0f32, 2.0, 0.5]; 3], vec![[f32::NAN, 0.0, 0.0]; 50]] {
            let r = aligner.align(&scan, &init).unwrap();
            assert!(!r.converged);
            assert_eq!(r.pose, init);
            assert_eq!(r.degenerate_directions.len(), 6);
        }
        // Points far from the map: nothing matches, not converged.
        let far: Vec<[f32; 3]> = (0..100).map(|i| [500.0 + i as f32, 500.0, 0.0]).collect();
        let r = aligner.align(&far, &init).unwrap();
        assert!(!r.converged && r.nvtl == 0.0, "{r:?}");
    }

    /// Two long parallel walls along x and the ground: x is unconstrained.
    #[test]
    fn a_corridor_reports_a_degenerate_direction_along_its_axis() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let corridor: Vec<[f32; 3]> = (0..80_000)
            .map(|_| {
                let x = rng.gen_range(-40.0f32..40.0);
                match rng.gen_range(0..3) {
                    0 => [x, rng.gen_range(-1.5..1.5), 0.0],
                    1 => [x, 1.5, rng.gen_range(0.0..2.5)],
                    _ => [x, -1.5, rng.gen_range(0.0..2.5)],
                }
            })
            .collect();
        let map = NdtMap::build(&corridor, &NdtMapConfig::default()).unwrap();
        let scan: Vec<[f32; 3]> = corridor.iter().step_by(20).filter(|p| p[0].abs() < 15.0).copied().collect();
        let mut aligner = NdtAligner::new(&map, &Device::Cpu, scan.len(), NdtAlignConfig::default()).unwrap();
        let r = aligner.align(&scan, &[0.0, 0.1, 0.0, 0.0, 0.0, 0.02]).unwrap();
        // y and yaw are recovered (the walls fix them).
        assert!(r.pose[1].abs() < 0.02 && r.pose[5].abs() < 0.2f64.to_radians(), "{:?}", r.pose);
        let along_x: Vec<&[f64; 6]> = r.degenerate_directions.iter().filter(|d| d[0].abs() > 0.95).collect();
        assert_eq!(along_x.len(), 1, "{:?}", r.degenerate_directions);
        assert!(r.degenerate_directions.iter().all(|d| d[1].abs() < 0.3 && d[5].abs() < 0.3), "{:?}", r.degenerate_directions);
        // Its variance dwarfs the across-corridor one.
        assert!(r.covariance[0][0] > 20.0 * r.covariance[1][1], "{:?}", r.covariance);
    }

    /// Ground only: z, roll and pitch are fixed, x, y and yaw are not.
    #[test]
    fn an_open_field_leaves_the_horizontal_pose_degenerate() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let field: Vec<[f32; 3]> = (0..60_000).map(|_| [rng.gen_range(-20.0..20.0), rng.gen_range(-20.0..20.0), rng.gen_range(-0.01..0.01)]).collect();
        let map = NdtMap::build(&field, &NdtMapConfig::default()).unwrap();
        let scan: Vec<[f32; 3]> = field.iter().step_by(15).filter(|p| p[0].hypot(p[1]) < 12.0).map(|p| [p[0], p[1], p[2] - 0.05]).collect();
        let config = NdtAlignConfig { yaw_search_rad: 0.0, correlative_xy_m: 0.0, correlative_yaw_rad: 0.0, ..Default::default() };
        let mut aligner = NdtAligner::new(&map, &Device::Cpu, scan.len(), config).unwrap();
        let r = aligner.align(&scan, &[0.0; 6]).unwrap();
        // The height is recovered (the scan was 5 cm low).
        assert!((r.pose[2] - 0.05).abs() < 0.01, "{:?}", r.pose);
        let weight = |axes: std::ops::Range<usize>| r.degenerate_directions.iter().map(|d| axes.clone().map(|k| d[k] * d[k]).sum::<f64>()).sum::<f64>();
        // Two translation directions spanning x-y, one rotation direction along yaw.
        assert_eq!(r.degenerate_directions.len(), 3, "{:?}", r.degenerate_directions);
        assert!((weight(0..2) - 2.0).abs() < 0.05 && weight(2..3) < 0.05, "{:?}", r.degenerate_directions);
        assert!(r.degenerate_directions.iter().any(|d| d[5].abs() > 0.95), "{:?}", r.degenerate_directions);
    }

    #[test]
    fn the_aligner_can_move_to_another_thread() {
        fn is_send<T: Send>() {}
        is_send::<NdtAligner>();
        is_send::<NdtResult>();
    }

    #[test]
    fn angles_wrap_to_minus_pi_pi() {
        assert!((wrap_angle(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
        assert!((wrap_angle(-3.5) - (-3.5 + std::f64::consts::TAU)).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
    }
}
