//! Correlative 2D scan matching (Olson 2009; Cartographer's fast
//! correlative matcher): a likelihood field over the map's obstacles
//! (`exp(-d^2 / 2 sigma^2)` of the distance to the nearest obstacle point)
//! and an exhaustive search over x, y and yaw in a window, made fast by
//! branch and bound over max-pooled copies of the field: a coarse cell's
//! value bounds every finer translation inside it, so whole blocks of the
//! window are discarded without being scored.
//!
//! It gives NDT a start inside its basin when the prior is metres and tens
//! of degrees off (the aligner's coarse stage), and the localiser its
//! hypotheses when it is lost (global re-initialisation).

use std::collections::BinaryHeap;

use serde::Serialize;

use crate::error::{LocalizationError, Result};

/// The likelihood field and its max-pooled pyramid.
#[derive(Debug, Clone)]
pub struct CorrelativeGrid {
    pub resolution_m: f64,
    /// World position of cell (0, 0)'s lower-left corner.
    pub origin_world: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// Level `l` holds, per cell, the largest field value over the cells
    /// `[c, c + 2^l) x [r, r + 2^l)` (level 0: the field itself).
    levels: Vec<Vec<f32>>,
}

/// The search window around a centre pose and its steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SearchWindow {
    /// Half-widths: metres in x and y, radians in yaw.
    pub half_xy_m: f64,
    pub half_yaw_rad: f64,
    /// Yaw step (radians); translation steps are the grid's cells.
    pub yaw_step_rad: f64,
}

/// A pose hypothesis (world x, y, yaw) and its score: the mean field value
/// over the scan's points (1: every point on an obstacle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    pub pose: [f64; 3],
    pub score: f64,
}

impl CorrelativeGrid {
    /// The field of obstacle points (world x, y) on cells of
    /// `resolution_m`, blurred by `sigma_m`, with `levels` pyramid levels.
    pub fn from_points(points_world: &[[f64; 2]], resolution_m: f64, sigma_m: f64, levels: usize) -> Result<Self> {
        if !(resolution_m.is_finite() && resolution_m > 0.0 && sigma_m.is_finite() && sigma_m > 0.0) {
            return Err(LocalizationError::Input(format!("correlative grid: resolution {resolution_m} m and sigma {sigma_m} m must be finite and > 0")));
        }
        let finite: Vec<[f64; 2]> = points_world.iter().filter(|p| p[0].is_finite() && p[1].is_finite()).copied().collect();
        if finite.is_empty() {
            return Err(LocalizationError::Input("correlative grid: no obstacle points".into()));
        }
        let reach = 3.0 * sigma_m;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &finite {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let origin = [lo[0] - reach - resolution_m, lo[1] - reach - resolution_m];
        let width = ((hi[0] + reach + resolution_m - origin[0]) / resolution_m).ceil() as usize + 1;
        let height = ((hi[1] + reach + resolution_m - origin[1]) / resolution_m).ceil() as usize + 1;
        if width.saturating_mul(height) > 100_000_000 {
            return Err(LocalizationError::Input(format!("correlative grid of {width} x {height} cells at {resolution_m} m is too large")));
        }
        let mut field = vec![0f32; width * height];
        let k = (reach / resolution_m).ceil() as i64;
        for p in &finite {
            let c = ((p[0] - origin[0]) / resolution_m).floor() as i64;
            let r = ((p[1] - origin[1]) / resolution_m).floor() as i64;
            for dr in -k..=k {
                for dc in -k..=k {
                    let (cc, rr) = (c + dc, r + dr);
                    if cc < 0 || rr < 0 || cc as usize >= width || rr as usize >= height {
                        continue;
                    }
                    let centre = [origin[0] + (cc as f64 + 0.5) * resolution_m, origin[1] + (rr as f64 + 0.5) * resolution_m];
                    let d2 = (centre[0] - p[0]).powi(2) + (centre[1] - p[1]).powi(2);
                    let v = (-d2 / (2.0 * sigma_m * sigma_m)).exp() as f32;
                    let cell = &mut field[rr as usize * width + cc as usize];
                    *cell = cell.max(v);
                }
            }
        }
        let mut pyramid = vec![field];
        for l in 1..levels.max(1) {
            let prev = &pyramid[l - 1];
            let half = 1usize << (l - 1);
            // The max over [c, c + 2^l) is the previous level's at c and c + 2^(l-1).
            let at = |cc: usize, rr: usize| if cc < width && rr < height { prev[rr * width + cc] } else { 0.0 };
            let next: Vec<f32> = (0..width * height).map(|i| (i % width, i / width)).map(|(c, r)| at(c, r).max(at(c + half, r)).max(at(c, r + half)).max(at(c + half, r + half))).collect();
            pyramid.push(next);
        }
        Ok(Self { resolution_m, origin_world: origin, width, height, levels: pyramid })
    }

    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// The field (level 0) at a world point; 0 outside.
    pub fn value_at(&self, world: [f64; 2]) -> f32 {
        let c = ((world[0] - self.origin_world[0]) / self.resolution_m).floor();
        let r = ((world[1] - self.origin_world[1]) / self.resolution_m).floor();
        self.cell(0, c as i64, r as i64)
    }

    fn cell(&self, level: usize, c: i64, r: i64) -> f32 {
        if c < 0 || r < 0 || c as usize >= self.width || r as usize >= self.height {
            return 0.0;
        }
        self.levels[level][r as usize * self.width + c as usize]
    }

    /// The best `keep` poses (distinct: at least `min_separation_m` apart
    /// or differing in yaw by more than two steps) for robot-frame scan
    /// points (x, y) within `window` around `centre` (world x, y, yaw),
    /// best first. Exact within the window's discretisation.
    pub fn search(&self, points_robot: &[[f32; 2]], centre: [f64; 3], window: &SearchWindow, keep: usize) -> Vec<Candidate> {
        let points: Vec<[f64; 2]> = points_robot.iter().filter(|p| p[0].is_finite() && p[1].is_finite()).map(|p| [p[0] as f64, p[1] as f64]).collect();
        if points.is_empty() || keep == 0 || !(window.yaw_step_rad > 0.0) {
            return Vec::new();
        }
        let res = self.resolution_m;
        let half_cells = (window.half_xy_m / res).round().max(0.0) as i64;
        let yaw_steps = (window.half_yaw_rad / window.yaw_step_rad).round().clamp(0.0, 3600.0) as i64;
        let top = self.levels.len() - 1;
        let block = 1i64 << top;
        let mut found: Vec<Candidate> = Vec::new();
        // Per yaw: the scan rotated, in cells relative to the centre's cell.
        let mut queue: BinaryHeap<Node> = BinaryHeap::new();
        let rotated: Vec<(f64, Vec<[i64; 2]>)> = (-yaw_steps..=yaw_steps)
            .map(|k| {
                let yaw = centre[2] + k as f64 * window.yaw_step_rad;
                let (s, c) = yaw.sin_cos();
                let cells = points
                    .iter()
                    .map(|p| {
                        let x = centre[0] + c * p[0] - s * p[1];
                        let y = centre[1] + s * p[0] + c * p[1];
                        [((x - self.origin_world[0]) / res).floor() as i64, ((y - self.origin_world[1]) / res).floor() as i64]
                    })
                    .collect();
                (yaw, cells)
            })
            .collect();
        for (yi, (_, cells)) in rotated.iter().enumerate() {
            let mut dy = -half_cells;
            while dy <= half_cells {
                let mut dx = -half_cells;
                while dx <= half_cells {
                    queue.push(Node { bound: self.score_cells(top, cells, dx, dy), dx, dy, level: top, yaw: yi });
                    dx += block;
                }
                dy += block;
            }
        }
        let n = points.len() as f32;
        // Best-first over the bounds: children of a block at level l are
        // the four blocks of level l - 1 inside it.
        while let Some(Node { bound, dx, dy, level, yaw: yi }) = queue.pop() {
            let floor = if found.len() >= keep { found[keep - 1].score as f32 } else { 0.0 };
            if bound / n <= floor {
                break;
            }
            let cells = &rotated[yi].1;
            if level == 0 {
                if dx.abs() > half_cells || dy.abs() > half_cells {
                    continue;
                }
                let pose = [centre[0] + dx as f64 * res, centre[1] + dy as f64 * res, rotated[yi].0];
                insert(&mut found, Candidate { pose, score: (bound / n) as f64 }, keep, 2.0 * res.max(0.25), 2.5 * window.yaw_step_rad);
                continue;
            }
            let half = 1i64 << (level - 1);
            for (ox, oy) in [(0, 0), (half, 0), (0, half), (half, half)] {
                let (cx, cy) = (dx + ox, dy + oy);
                if cx > half_cells || cy > half_cells {
                    continue;
                }
                queue.push(Node { bound: self.score_cells(level - 1, cells, cx, cy), dx: cx, dy: cy, level: level - 1, yaw: yi });
            }
        }
        found
    }

    /// Sum over the scan's cells shifted by (dx, dy) of the level's values.
    fn score_cells(&self, level: usize, cells: &[[i64; 2]], dx: i64, dy: i64) -> f32 {
        cells.iter().map(|c| self.cell(level, c[0] + dx, c[1] + dy)).sum()
    }
}

/// A block of translations at one pyramid level and yaw, by its bound.
struct Node {
    bound: f32,
    dx: i64,
    dy: i64,
    level: usize,
    yaw: usize,
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}

impl Eq for Node {}

impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Node {
    /// By bound; at equal bounds the finer level first (it ends the search sooner).
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.bound.total_cmp(&other.bound).then(other.level.cmp(&self.level))
    }
}

/// Pyramid depth: blocks of 2^(levels-1) cells at the top.
pub const DEFAULT_LEVELS: usize = 5;

/// Keeps `found` sorted, best first, at most `keep` long, one candidate per
/// neighbourhood (the better one stays).
fn insert(found: &mut Vec<Candidate>, c: Candidate, keep: usize, sep_m: f64, sep_yaw: f64) {
    let near = |a: &Candidate| (a.pose[0] - c.pose[0]).hypot(a.pose[1] - c.pose[1]) < sep_m && wrap(a.pose[2] - c.pose[2]).abs() < sep_yaw;
    if let Some(i) = found.iter().position(near) {
        if found[i].score >= c.score {
            return;
        }
        found.remove(i);
    }
    let pos = found.partition_point(|a| a.score >= c.score);
    found.insert(pos, c);
    found.truncate(keep);
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// An irregular room: walls, a few pillars, a diagonal wall.
    fn room() -> Vec<[f64; 2]> {
        let mut pts = Vec::new();
        let mut seg = |a: [f64; 2], b: [f64; 2]| {
            let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.05) as usize;
            for i in 0..=n {
                let s = i as f64 / n.max(1) as f64;
                pts.push([a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]);
            }
        };
        seg([-10.0, -6.0], [12.0, -6.0]);
        seg([12.0, -6.0], [12.0, 8.0]);
        seg([12.0, 8.0], [-10.0, 8.0]);
        seg([-10.0, 8.0], [-10.0, -6.0]);
        seg([-4.0, 2.0], [1.0, 6.0]);
        seg([5.0, -3.0], [8.0, -3.0]);
        for c in [[3.0, 2.0], [-6.0, -2.0], [9.0, 5.0]] {
            for k in 0..24 {
                let a = k as f64 / 24.0 * std::f64::consts::TAU;
                pts.push([c[0] + 0.3 * a.cos(), c[1] + 0.3 * a.sin()]);
            }
        }
        pts
    }

    /// The room's points seen from `pose` (no occlusion; a subsample, with noise), robot frame.
    fn scan_from(pose: [f64; 3], seed: u64) -> Vec<[f32; 2]> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let (s, c) = pose[2].sin_cos();
        let mut out = Vec::new();
        for p in room() {
            if !rng.gen_bool(0.3) {
                continue;
            }
            let (dx, dy) = (p[0] - pose[0], p[1] - pose[1]);
            out.push([(c * dx + s * dy + rng.gen_range(-0.02..0.02)) as f32, (-s * dx + c * dy + rng.gen_range(-0.02..0.02)) as f32]);
        }
        out
    }

    /// The search's best score against a brute-force scan of every pose of the window.
    #[test]
    fn branch_and_bound_finds_a_known_offset_and_matches_brute_force() {
        let grid = CorrelativeGrid::from_points(&room(), 0.1, 0.15, DEFAULT_LEVELS).unwrap();
        let truth = [1.3, -0.8, 0.35];
        let scan = scan_from(truth, 4);
        // The prior 1.7 m and 20 degrees off.
        let centre = [truth[0] - 1.2, truth[1] + 1.2, truth[2] - 20f64.to_radians()];
        let window = SearchWindow { half_xy_m: 2.5, half_yaw_rad: 30f64.to_radians(), yaw_step_rad: 1f64.to_radians() };
        let found = grid.search(&scan, centre, &window, 3);
        assert!(!found.is_empty());
        let best = found[0];
        assert!((best.pose[0] - truth[0]).abs() < 0.15 && (best.pose[1] - truth[1]).abs() < 0.15, "{best:?}");
        assert!(wrap(best.pose[2] - truth[2]).abs() < 1.5f64.to_radians(), "{best:?}");
        // Sorted best first and distinct.
        assert!(found.windows(2).all(|w| w[0].score >= w[1].score), "{found:?}");
        // Brute force over the same discretisation finds no better pose.
        let n = scan.len() as f64;
        let mut brute = 0.0f64;
        for k in -30..=30 {
            let yaw = centre[2] + k as f64 * window.yaw_step_rad;
            let (s, c) = yaw.sin_cos();
            for dy in -25..=25 {
                for dx in -25..=25 {
                    let (x0, y0) = (centre[0] + dx as f64 * 0.1, centre[1] + dy as f64 * 0.1);
                    let total: f64 = scan.iter().map(|p| grid.value_at([x0 + c * p[0] as f64 - s * p[1] as f64, y0 + s * p[0] as f64 + c * p[1] as f64]) as f64).sum();
                    brute = brute.max(total / n);
                }
            }
        }
        // The search snaps points to cells relative to the centre's cell: the
        // same poses, the same cells (up to rounding at cell borders).
        assert!((best.score - brute).abs() < 0.02, "search {} brute {brute}", best.score);
    }

    #[test]
    fn an_empty_scan_or_window_finds_nothing_and_bad_grids_are_errors() {
        let grid = CorrelativeGrid::from_points(&room(), 0.2, 0.2, 3).unwrap();
        let w = SearchWindow { half_xy_m: 1.0, half_yaw_rad: 0.1, yaw_step_rad: 0.05 };
        assert!(grid.search(&[], [0.0; 3], &w, 3).is_empty());
        assert!(grid.search(&scan_from([0.0; 3], 1), [0.0; 3], &SearchWindow { yaw_step_rad: 0.0, ..w }, 3).is_empty());
        assert!(CorrelativeGrid::from_points(&[], 0.1, 0.1, 3).is_err());
        assert!(CorrelativeGrid::from_points(&room(), 0.0, 0.1, 3).is_err());
    }
}
