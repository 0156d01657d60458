//! A state-lattice planner in the SBPL style: states are (cell, one of 16
//! headings) on the cost map; the quadruped's motion primitives (straight
//! and arcs forward, a short step back, turns in place, side steps) cost
//! their duration at its speed limits, stretched by the cost map under them;
//! ARA* searches with a decreasing inflation epsilon, reusing the search
//! between iterations, under a heuristic from a 2D Dijkstra from the goal
//! divided by the top speed, and returns the best path found in its budget
//! with the epsilon that bounds its suboptimality.
//!
//! The 16 headings are the directions of the grid vectors (1,0), (2,1),
//! (1,1), (1,2), ... so that straight primitives end exactly on cells.

use std::collections::BinaryHeap;
use std::hash::Hasher;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::costmap::{dist2, CostMap, MinKey, LETHAL, MAX_INFLATED};
use crate::PlanningError;
use crate::search_budget::SearchClock;

/// The 16 heading directions as grid vectors, counter-clockwise from +x.
const DIRS: [(i32, i32); 16] = [(1, 0), (2, 1), (1, 1), (1, 2), (0, 1), (-1, 2), (-1, 1), (-2, 1), (-1, 0), (-2, -1), (-1, -1), (-1, -2), (0, -1), (1, -2), (1, -1), (2, -1)];
/// The worst ratio of a 16-connected grid path (steps (1,0), (1,1), (2,1))
/// to the straight line: 1 / cos(atan(1/2) / 2), between (1,0) and (2,1).
const GRID16_OVER_EUCLID: f64 = 1.027_485_523_474_079;

/// The heuristic grid's 16 steps.
/// A heuristic-grid step: (dcol, drow, length in cells, the cells a knight's step passes).
type Step = (i64, i64, f64, [(i64, i64); 2]);

fn grid16_steps() -> Vec<Step> {
    let mut steps = Vec::new();
    for dc in -2i64..=2 {
        for dr in -2i64..=2 {
            let (ac, ar) = (dc.abs(), dr.abs());
            if (ac, ar) == (0, 0) || ac + ar > 3 || (ac == 2 && ar != 1) || (ar == 2 && ac != 1) {
                continue;
            }
            let len = ((dc * dc + dr * dr) as f64).sqrt();
            let via = match (ac, ar) {
                (2, 1) => [(dc.signum(), 0), (dc.signum(), dr)],
                (1, 2) => [(0, dr.signum()), (dc, dr.signum())],
                _ => [(dc, dr), (dc, dr)],
            };
            steps.push((dc, dr, len, via));
        }
    }
    steps
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatticeConfig {
    pub max_forward_m_s: f64,
    pub max_backward_m_s: f64,
    pub max_side_m_s: f64,
    pub max_yaw_rate_rad_s: f64,
    /// Length of the long straight and arc primitives, metres.
    pub primitive_length_m: f64,
    /// A primitive over cells of cost c takes (1 + cost_weight c / MAX_INFLATED) times its duration.
    pub cost_weight: f64,
    /// The goal is reached within this distance, metres.
    pub goal_tolerance_m: f64,
    /// A start or goal inside the inflation moves to the nearest free cell within this, metres.
    pub snap_m: f64,
    pub initial_epsilon: f64,
    pub epsilon_step: f64,
    /// Wall-clock budget (with `clock` Wall); the first solution is always waited for (bounded by `max_expansions`).
    pub time_budget_s: f64,
    /// What the budget counts: `time_budget_s` of wall-clock time, or `work_budget_expansions` expansions.
    pub clock: SearchClock,
    /// Expansions budget (with `clock` Work): about what `time_budget_s` allows on the robot's computer.
    pub work_budget_expansions: usize,
    pub max_expansions: usize,
    /// The heuristic's Dijkstra runs on cells this many times coarser
    /// (coarser: faster to build, looser, less exact at epsilon 1).
    pub heuristic_coarsening: usize,
}

impl Default for LatticeConfig {
    fn default() -> Self {
        Self {
            max_forward_m_s: 0.8,
            max_backward_m_s: 0.3,
            max_side_m_s: 0.3,
            max_yaw_rate_rad_s: 1.0,
            primitive_length_m: 1.0,
            cost_weight: 2.0,
            goal_tolerance_m: 0.3,
            snap_m: 0.6,
            initial_epsilon: 2.5,
            epsilon_step: 0.3,
            time_budget_s: 0.05,
            clock: SearchClock::Wall,
            // bench route: about 20,000 expansions fit in 50 ms beside the heuristic on the 2-core machine
            work_budget_expansions: 20_000,
            max_expansions: 2_000_000,
            heuristic_coarsening: 2,
        }
    }
}

impl LatticeConfig {
    /// The same settings with the budget counted by `clock`.
    pub fn with_clock(self, clock: SearchClock) -> Self {
        Self { clock, ..self }
    }
}

/// What a primitive does (the path records it for the follower and the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Motion {
    Forward,
    Arc,
    Backward,
    TurnInPlace,
    SideStep,
}

/// One finished ARA* iteration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AraIteration {
    pub epsilon: f64,
    /// Cost of the path this iteration found.
    pub cost: f64,
    /// Since the call began (heuristic included), seconds.
    pub elapsed_s: f64,
    /// Expansions so far (all iterations).
    pub expansions: usize,
}

/// A planned path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatticePath {
    /// The smoothed path: poses (x, y, yaw) in the world every half cell,
    /// start to goal, yaw along the path (the start pose first).
    pub poses_world: Vec<[f64; 3]>,
    /// The lattice path as searched: the primitives' poses, start to goal.
    pub lattice_poses_world: Vec<[f64; 3]>,
    /// The primitives, in order.
    pub motions: Vec<Motion>,
    /// Sum of primitive costs (seconds stretched by the cost map).
    pub cost: f64,
    /// Length of the smoothed path, metres.
    pub length_m: f64,
    /// Length of the lattice path, metres.
    pub lattice_length_m: f64,
    /// The path costs at most epsilon times the optimum on the lattice (1: optimal).
    pub epsilon: f64,
    pub expansions: usize,
    pub planning_time_s: f64,
    /// The finished iterations, epsilon decreasing; the last one gave the path.
    pub iterations: Vec<AraIteration>,
}

impl LatticePath {
    /// The positions alone, for a path follower.
    pub fn points_world(&self) -> Vec<[f64; 2]> {
        self.poses_world.iter().map(|p| [p[0], p[1]]).collect()
    }
}

#[derive(Debug, Clone)]
struct Primitive {
    end_heading: u8,
    dcol: i32,
    drow: i32,
    motion: Motion,
    duration_s: f64,
    length_m: f64,
    /// Poses relative to the start cell's centre (metres, yaw), the start excluded, the end included.
    samples: Vec<[f64; 3]>,
    /// Cells swept (offsets from the start cell), each once.
    cells: Vec<(i32, i32)>,
}

fn heading_angle(h: usize) -> f64 {
    let (x, y) = DIRS[h % 16];
    (y as f64).atan2(x as f64)
}

fn wrap(a: f64) -> f64 {
    let a = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if a <= -std::f64::consts::PI {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

/// The heading index nearest to a yaw.
fn nearest_heading(yaw: f64) -> usize {
    (0..16).min_by(|&a, &b| wrap(heading_angle(a) - yaw).abs().total_cmp(&wrap(heading_angle(b) - yaw).abs())).unwrap_or(0)
}

/// The primitives from each of the 16 headings.
fn build_primitives(res: f64, c: &LatticeConfig) -> Vec<Vec<Primitive>> {
    (0..16)
        .map(|h| {
            let (vx, vy) = DIRS[h];
            let vlen = ((vx * vx + vy * vy) as f64).sqrt() * res;
            let k = ((c.primitive_length_m / vlen).round() as i32).max(1);
            let th = heading_angle(h);
            let straight = |k: i32, motion, speed: f64, sign: f64| {
                let (dx, dy) = (vx * k * sign as i32, vy * k * sign as i32);
                let n = ((k as f64 * vlen) / (0.5 * res)).ceil() as usize;
                let samples = (1..=n).map(|i| [dx as f64 * res * i as f64 / n as f64, dy as f64 * res * i as f64 / n as f64, th]).collect();
                make(h, dx, dy, motion, k as f64 * vlen / speed, k as f64 * vlen, samples, res)
            };
            let mut prims = vec![straight(k, Motion::Forward, c.max_forward_m_s, 1.0), straight(1, Motion::Forward, c.max_forward_m_s, 1.0), straight(1, Motion::Backward, c.max_backward_m_s, -1.0)];
            for turn in [1usize, 15] {
                let h1 = (h + turn) % 16;
                let dth = wrap(heading_angle(h1) - th);
                prims.push(make(h1, 0, 0, Motion::TurnInPlace, dth.abs() / c.max_yaw_rate_rad_s, 0.0, (1..=4).map(|i| [0.0, 0.0, wrap(th + dth * i as f64 / 4.0)]).collect(), res));
                prims.push(arc(h, h1, res, c));
            }
            for side in [4usize, 12] {
                let (sx, sy) = DIRS[(h + side) % 16];
                let len = ((sx * sx + sy * sy) as f64).sqrt() * res;
                let samples = (1..=4).map(|i| [sx as f64 * res * i as f64 / 4.0, sy as f64 * res * i as f64 / 4.0, th]).collect();
                prims.push(make(h, sx, sy, Motion::SideStep, len / c.max_side_m_s, len, samples, res));
            }
            prims
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn make(end_heading: usize, dcol: i32, drow: i32, motion: Motion, duration_s: f64, length_m: f64, samples: Vec<[f64; 3]>, res: f64) -> Primitive {
    let mut cells: Vec<(i32, i32)> = Vec::new();
    for s in &samples {
        // Offsets from the start cell's centre to the cell under each sample.
        let cell = ((s[0] / res + 0.5).floor() as i32, (s[1] / res + 0.5).floor() as i32);
        if !cells.contains(&cell) {
            cells.push(cell);
        }
    }
    Primitive { end_heading: end_heading as u8, dcol, drow, motion, duration_s, length_m, samples, cells }
}

/// An arc from heading `h0` to the next heading `h1`, about the primitive
/// length long, ending on the cell whose chord is nearest the bisector (as a
/// circular arc's is): a cubic Hermite curve with the end tangents.
fn arc(h0: usize, h1: usize, res: f64, c: &LatticeConfig) -> Primitive {
    let (t0, t1) = (heading_angle(h0), heading_angle(h1));
    let bis = t0 + wrap(t1 - t0) / 2.0;
    let lc = c.primitive_length_m / res;
    let reach = (lc * 1.4).ceil() as i32;
    let mut best = (f64::INFINITY, (1, 0));
    for ex in -reach..=reach {
        for ey in -reach..=reach {
            let len = ((ex * ex + ey * ey) as f64).sqrt();
            if len < 0.7 * lc || len > 1.4 * lc {
                continue;
            }
            let score = wrap((ey as f64).atan2(ex as f64) - bis).abs() * 10.0 + (len - lc).abs() / lc;
            if score < best.0 {
                best = (score, (ex, ey));
            }
        }
    }
    let (ex, ey) = best.1;
    let (px, py) = (ex as f64 * res, ey as f64 * res);
    let m = px.hypot(py);
    let (m0, m1) = ([m * t0.cos(), m * t0.sin()], [m * t1.cos(), m * t1.sin()]);
    let point = |s: f64| {
        let (h10, h01, h11) = (s * s * s - 2.0 * s * s + s, -2.0 * s * s * s + 3.0 * s * s, s * s * s - s * s);
        [h10 * m0[0] + h01 * px + h11 * m1[0], h10 * m0[1] + h01 * py + h11 * m1[1]]
    };
    let fine: Vec<[f64; 2]> = (0..=64).map(|i| point(i as f64 / 64.0)).collect();
    let length: f64 = fine.windows(2).map(|w| dist2(w[0], w[1])).sum();
    let n = (length / (0.5 * res)).ceil() as usize;
    let samples = (1..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            let (a, b) = (point(s), point((s + 1e-4).min(1.0)));
            let yaw = if i == n { t1 } else { (b[1] - a[1]).atan2(b[0] - a[0]) };
            [a[0], a[1], yaw]
        })
        .collect();
    let duration = (length / c.max_forward_m_s).max(wrap(t1 - t0).abs() / c.max_yaw_rate_rad_s);
    make(h1, ex, ey, Motion::Arc, duration, length, samples, res)
}

/// An OPEN entry: smallest f first, among equal f the deepest (largest g),
/// which walks a plateau of equal keys straight to its end.
#[derive(Clone, Copy, PartialEq)]
struct OpenKey {
    f: f64,
    g: f64,
    id: u32,
}

impl Eq for OpenKey {}
impl Ord for OpenKey {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.f.total_cmp(&self.f).then_with(|| self.g.total_cmp(&o.g)).then_with(|| o.id.cmp(&self.id))
    }
}
impl PartialOrd for OpenKey {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

/// A fast 64-bit mixer (the cost map's fingerprint).
#[derive(Default)]
struct Mixer(u64);

impl Hasher for Mixer {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        self.0 ^= self.0 >> 32;
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Flag {
    /// Seen, consistent, in no list.
    Idle,
    Open,
    Closed,
    Incons,
}

struct Node {
    col: u32,
    row: u32,
    heading: u8,
    g: f64,
    h: f64,
    parent: u32,
    prim: u8,
    flag: Flag,
}

/// The heuristic: 16-connected grid distances from the goal on a coarsened
/// map, divided by the top speed, lowered for the grid's worst angle and for
/// where the start and goal lie in their coarse cells. It is a lower bound
/// up to what the coarse cells cost at the path's corners (a path bending
/// round a corner inside a coarse cell can be up to half a coarse diagonal
/// shorter than through its centre): on the 75 m campus route, 0.2 m cells
/// find the lattice optimum at epsilon 1, 0.3 m cells a path 0.8 % dearer.
struct Heuristic {
    factor: usize,
    cw: usize,
    dist_m: Vec<f64>,
    /// Every cell not settled is at least this far.
    frontier_m: f64,
    slack_m: f64,
    speed: f64,
    goal_cell: (usize, usize),
    fingerprint: u64,
    /// The coarse map the distances ran on (kept for the next goal on the same map).
    open: Vec<bool>,
}

/// Optimistic coarsening: a coarse cell is open if any of its cells is traversable.
fn coarse_open(costmap: &CostMap, f: usize) -> Vec<bool> {
    let cw = costmap.width.div_ceil(f);
    let mut open = vec![false; cw * costmap.height.div_ceil(f)];
    for (i, &c) in costmap.costs().iter().enumerate() {
        if c < LETHAL {
            open[(i / costmap.width / f) * cw + (i % costmap.width) / f] = true;
        }
    }
    open
}

impl Heuristic {
    /// `open`: the coarse map of a previous build on the same map, if any.
    fn build(costmap: &CostMap, goal_cell: (usize, usize), start_cell: (usize, usize), config: &LatticeConfig, fingerprint: u64, open: Option<Vec<bool>>) -> Self {
        let f = config.heuristic_coarsening.max(1);
        let (cw, ch) = (costmap.width.div_ceil(f), costmap.height.div_ceil(f));
        let open = open.filter(|o| o.len() == cw * ch).unwrap_or_else(|| coarse_open(costmap, f));
        let cres = costmap.resolution_m * f as f64;
        let goal = (goal_cell.1 / f) * cw + goal_cell.0 / f;
        let start = (start_cell.1 / f) * cw + start_cell.0 / f;
        let mut dist = vec![f64::INFINITY; cw * ch];
        dist[goal] = 0.0;
        let mut heap = BinaryHeap::from([MinKey(0.0, goal as u32)]);
        let mut frontier = f64::INFINITY;
        let steps = grid16_steps();
        let mut stop_after = f64::INFINITY;
        while let Some(MinKey(d, i)) = heap.pop() {
            let i = i as usize;
            if d > dist[i] {
                continue;
            }
            if d > stop_after {
                frontier = d;
                break;
            }
            if i == start {
                // Enough of the map for the search around the best path and its detours.
                stop_after = d * 1.2 + 10.0;
            }
            let (c, r) = ((i % cw) as i64, (i / cw) as i64);
            let is_open = |c: i64, r: i64| c >= 0 && r >= 0 && c < cw as i64 && r < ch as i64 && open[r as usize * cw + c as usize];
            for &(dc, dr, len, via) in &steps {
                let (nc, nr) = (c + dc, r + dr);
                if !is_open(nc, nr) || !via.iter().all(|&(vc, vr)| is_open(c + vc, r + vr)) {
                    continue;
                }
                let j = nr as usize * cw + nc as usize;
                let nd = d + len * cres;
                if nd < dist[j] {
                    dist[j] = nd;
                    heap.push(MinKey(nd, j as u32));
                }
            }
        }
        // A state and the goal lie anywhere in their coarse cells (half a diagonal each from the
        // centres the distances run between), and the goal counts as reached within the tolerance.
        let slack_m = std::f64::consts::SQRT_2 * cres + config.goal_tolerance_m;
        Self { factor: f, cw, dist_m: dist, frontier_m: frontier, slack_m, speed: config.max_forward_m_s, goal_cell, fingerprint, open }
    }

    /// The search from this start cell lies within the settled part.
    fn covers(&self, start: (usize, usize)) -> bool {
        self.dist_m[(start.1 / self.factor) * self.cw + start.0 / self.factor] <= self.frontier_m
    }

    /// Lower bound on the time to the goal from a cell; infinite if the goal cannot be reached from it.
    fn at(&self, col: usize, row: usize) -> f64 {
        let d = self.dist_m[(row / self.factor) * self.cw + col / self.factor];
        if d.is_infinite() && self.frontier_m.is_infinite() {
            return f64::INFINITY;
        }
        (d.min(self.frontier_m) / GRID16_OVER_EUCLID - self.slack_m).max(0.0) / self.speed
    }
}

/// The lattice planner; keeps its primitives and the heuristic of the last
/// goal so that re-planning to the same goal on the same map skips it.
pub struct LatticePlanner {
    config: LatticeConfig,
    /// The resolution and configuration the primitives were built for.
    built_for: Option<(f64, LatticeConfig)>,
    primitives: Vec<Vec<Primitive>>,
    heuristic: Option<Heuristic>,
}

impl LatticePlanner {
    pub fn new(config: LatticeConfig) -> Self {
        Self { config, built_for: None, primitives: Vec::new(), heuristic: None }
    }

    pub fn config(&self) -> &LatticeConfig {
        &self.config
    }

    /// To change the budget (a re-plan gets less) or the speed limits between calls.
    pub fn config_mut(&mut self) -> &mut LatticeConfig {
        &mut self.config
    }

    /// A path from a pose (x, y, yaw) to within the goal tolerance of a
    /// world point; `NoPath` when the goal cannot be reached (enclosed, or
    /// no lattice path within `max_expansions`).
    pub fn plan(&mut self, costmap: &CostMap, start_world: [f64; 3], goal_world: [f64; 2]) -> Result<LatticePath, PlanningError> {
        let t0 = Instant::now();
        let no_path = PlanningError::NoPath { from_x: start_world[0], from_y: start_world[1], to_x: goal_world[0], to_y: goal_world[1] };
        if costmap.resolution_m.is_nan() || costmap.resolution_m <= 0.0 || [start_world[0], start_world[1], start_world[2], goal_world[0], goal_world[1]].iter().any(|v| !v.is_finite()) {
            return Err(PlanningError::Invalid(format!("lattice: start {start_world:?} or goal {goal_world:?} not finite, or resolution {} not positive", costmap.resolution_m)));
        }
        let start = costmap.snap("lattice start", [start_world[0], start_world[1]], self.config.snap_m)?;
        let goal_cell = costmap.snap("lattice goal", goal_world, self.config.snap_m)?;
        // A goal in the inflation (a crowd by a wall) is approached at the nearest free cell.
        let goal_point = match costmap.cell_of(goal_world) {
            Some((c, r)) if !costmap.is_lethal(c, r) => goal_world,
            _ => costmap.center_of(goal_cell.0, goal_cell.1),
        };
        if self.built_for != Some((costmap.resolution_m, self.config)) {
            self.primitives = build_primitives(costmap.resolution_m, &self.config);
            self.built_for = Some((costmap.resolution_m, self.config));
            self.heuristic = None;
        }
        let fingerprint = fingerprint(costmap);
        if !self.heuristic.as_ref().is_some_and(|h| h.goal_cell == goal_cell && h.fingerprint == fingerprint && h.covers(start)) {
            let open = self.heuristic.take().filter(|h| h.fingerprint == fingerprint).map(|h| h.open);
            self.heuristic = Some(Heuristic::build(costmap, goal_cell, start, &self.config, fingerprint, open));
        }
        let heuristic = self.heuristic.as_ref().ok_or_else(|| PlanningError::Invalid("lattice: no heuristic".into()))?;
        if heuristic.at(start.0, start.1).is_infinite() {
            return Err(no_path);
        }
        let mut search = AraStar::new(costmap, &self.primitives, heuristic, &self.config, goal_point);
        let (goal_node, epsilon) = search.run(start, nearest_heading(start_world[2]), t0).ok_or(no_path)?;
        let mut path = search.extract(goal_node, start_world, goal_world);
        path.poses_world = smooth(costmap, &path.lattice_poses_world, start_world);
        path.length_m = polyline_length(&path.poses_world);
        (path.epsilon, path.expansions, path.planning_time_s) = (epsilon, search.expansions, t0.elapsed().as_secs_f64());
        path.iterations = std::mem::take(&mut search.iterations);
        tracing::debug!(length_m = path.length_m, epsilon, expansions = search.expansions, ms = path.planning_time_s * 1e3, "lattice path");
        Ok(path)
    }

    /// A path from a pose through waypoints in order (each reached within
    /// the goal tolerance), one lattice search per leg, each leg starting
    /// where the last ended; `epsilon` is the largest of the legs', the
    /// times and expansions their sums. An unreachable waypoint is an error
    /// naming it.
    pub fn plan_through(&mut self, costmap: &CostMap, start_world: [f64; 3], waypoints_world: &[[f64; 2]]) -> Result<LatticePath, PlanningError> {
        let mut out: Option<LatticePath> = None;
        let mut from = start_world;
        for (k, &wp) in waypoints_world.iter().enumerate() {
            let leg = self.plan(costmap, from, wp).map_err(|e| match e {
                PlanningError::NoPath { .. } => PlanningError::NoPath { from_x: from[0], from_y: from[1], to_x: wp[0], to_y: wp[1] },
                other => PlanningError::Invalid(format!("waypoint {k} ({:.2}, {:.2}) m: {other}", wp[0], wp[1])),
            })?;
            from = *leg.poses_world.last().unwrap_or(&from);
            out = Some(match out {
                None => leg,
                Some(mut acc) => {
                    acc.poses_world.extend_from_slice(leg.poses_world.get(1..).unwrap_or(&[]));
                    acc.lattice_poses_world.extend_from_slice(leg.lattice_poses_world.get(1..).unwrap_or(&[]));
                    acc.motions.extend(leg.motions);
                    acc.cost += leg.cost;
                    acc.length_m += leg.length_m;
                    acc.lattice_length_m += leg.lattice_length_m;
                    acc.epsilon = acc.epsilon.max(leg.epsilon);
                    acc.expansions += leg.expansions;
                    acc.planning_time_s += leg.planning_time_s;
                    acc.iterations.extend(leg.iterations);
                    acc
                }
            });
        }
        out.ok_or_else(|| PlanningError::Invalid("lattice: no waypoints".into()))
    }
}

/// A cheap fingerprint of the map's costs, to notice that it changed.
fn fingerprint(costmap: &CostMap) -> u64 {
    let mut h = Mixer(costmap.width as u64 ^ ((costmap.height as u64) << 32));
    for chunk in costmap.costs().chunks(8) {
        let mut v = [0u8; 8];
        v[..chunk.len()].copy_from_slice(chunk);
        h.write_u64(u64::from_le_bytes(v) ^ h.0.rotate_left(17));
    }
    h.finish()
}

struct AraStar<'a> {
    costmap: &'a CostMap,
    primitives: &'a [Vec<Primitive>],
    heuristic: &'a Heuristic,
    config: &'a LatticeConfig,
    goal: [f64; 2],
    nodes: Vec<Node>,
    /// Per heading and primitive, the swept cells as offsets in the row-major cost array.
    linear: Vec<Vec<Vec<isize>>>,
    /// Cells this far from the map's edge sweep only cells on the map.
    margin: i64,
    /// Per cell, the index into `slots` of its 16 heading slots (`u32::MAX`: none yet).
    cell_slots: Vec<u32>,
    /// Per touched cell, the node of each heading (`u32::MAX`: none yet).
    slots: Vec<[u32; 16]>,
    open: BinaryHeap<OpenKey>,
    epsilon: f64,
    best_goal: Option<u32>,
    expansions: usize,
    iterations: Vec<AraIteration>,
}

impl<'a> AraStar<'a> {
    fn new(costmap: &'a CostMap, primitives: &'a [Vec<Primitive>], heuristic: &'a Heuristic, config: &'a LatticeConfig, goal: [f64; 2]) -> Self {
        let w = costmap.width as isize;
        let linear = primitives.iter().map(|ps| ps.iter().map(|p| p.cells.iter().map(|&(dc, dr)| dr as isize * w + dc as isize).collect()).collect()).collect();
        let margin = primitives.iter().flatten().flat_map(|p| p.cells.iter()).map(|&(dc, dr)| dc.abs().max(dr.abs()) as i64).max().unwrap_or(0) + 1;
        Self { costmap, primitives, heuristic, config, goal, linear, margin, nodes: Vec::new(), cell_slots: vec![u32::MAX; costmap.width * costmap.height], slots: Vec::new(), open: BinaryHeap::new(), epsilon: config.initial_epsilon.max(1.0), best_goal: None, expansions: 0, iterations: Vec::new() }
    }

    fn is_goal(&self, col: u32, row: u32) -> bool {
        dist2(self.costmap.center_of(col as usize, row as usize), self.goal) <= self.config.goal_tolerance_m
    }

    fn node_for(&mut self, col: u32, row: u32, heading: u8) -> u32 {
        let cell = row as usize * self.costmap.width + col as usize;
        if self.cell_slots[cell] == u32::MAX {
            self.cell_slots[cell] = self.slots.len() as u32;
            self.slots.push([u32::MAX; 16]);
        }
        let (block, k) = (self.cell_slots[cell] as usize, heading as usize & 15);
        if self.slots[block][k] == u32::MAX {
            let h = if self.is_goal(col, row) { 0.0 } else { self.heuristic.at(col as usize, row as usize) };
            self.slots[block][k] = self.nodes.len() as u32;
            self.nodes.push(Node { col, row, heading, g: f64::INFINITY, h, parent: u32::MAX, prim: 0, flag: Flag::Open });
        }
        self.slots[block][k]
    }

    fn key(&self, id: u32) -> OpenKey {
        let n = &self.nodes[id as usize];
        OpenKey { f: n.g + self.epsilon * n.h, g: n.g, id }
    }

    /// ARA*: weighted A* iterations with decreasing epsilon; the last
    /// solution and its epsilon.
    fn run(&mut self, start: (usize, usize), heading: usize, t0: Instant) -> Option<(u32, f64)> {
        let s = self.node_for(start.0 as u32, start.1 as u32, heading as u8);
        self.nodes[s as usize].g = 0.0;
        if self.is_goal(start.0 as u32, start.1 as u32) {
            return Some((s, 1.0));
        }
        self.open.push(self.key(s));
        let mut solution = None;
        loop {
            let done = self.improve_path(t0, solution.is_some());
            if let Some(goal) = self.best_goal.filter(|_| done) {
                solution = Some((goal, self.epsilon));
                self.iterations.push(AraIteration { epsilon: self.epsilon, cost: self.nodes[goal as usize].g, elapsed_s: t0.elapsed().as_secs_f64(), expansions: self.expansions });
            }
            let out_of_time = self.out_of_budget(t0);
            if !done || self.epsilon <= 1.0 || out_of_time || self.best_goal.is_none() {
                return solution;
            }
            // Rounded so that the reported epsilons read as the schedule (2.5, 2.2, ..., 1).
            self.epsilon = (((self.epsilon - self.config.epsilon_step.max(0.05)) * 1e6).round() / 1e6).max(1.0);
            self.reopen();
        }
    }

    /// ARA*'s move to the next iteration: INCONS joins OPEN, CLOSED is
    /// emptied, OPEN is re-keyed for the new epsilon.
    fn reopen(&mut self) {
        for n in self.nodes.iter_mut() {
            n.flag = match n.flag {
                Flag::Incons => Flag::Open,
                Flag::Closed => Flag::Idle,
                f => f,
            };
        }
        self.open = (0..self.nodes.len() as u32).filter(|&i| self.nodes[i as usize].flag == Flag::Open && self.nodes[i as usize].g.is_finite()).map(|i| self.key(i)).collect();
    }

    /// Whether the refinement budget is spent (wall-clock time since `t0`, or expansions).
    fn out_of_budget(&self, t0: Instant) -> bool {
        match self.config.clock {
            SearchClock::Wall => t0.elapsed().as_secs_f64() > self.config.time_budget_s,
            SearchClock::Work => self.expansions >= self.config.work_budget_expansions,
        }
    }

    /// One weighted A* pass; false if stopped by the budget before it finished.
    fn improve_path(&mut self, t0: Instant, have_solution: bool) -> bool {
        while let Some(&OpenKey { f, id, .. }) = self.open.peek() {
            if let Some(goal) = self.best_goal {
                if self.nodes[goal as usize].g <= f {
                    return true;
                }
            }
            self.open.pop();
            let n = &self.nodes[id as usize];
            if n.flag != Flag::Open || f > n.g + self.epsilon * n.h + 1e-9 {
                continue;
            }
            self.nodes[id as usize].flag = Flag::Closed;
            self.expansions += 1;
            if self.expansions >= self.config.max_expansions || (have_solution && self.expansions.is_multiple_of(64) && self.out_of_budget(t0)) {
                return false;
            }
            self.expand(id);
        }
        self.best_goal.is_some()
    }

    fn expand(&mut self, id: u32) {
        let (col, row, heading, g) = {
            let n = &self.nodes[id as usize];
            (n.col as i64, n.row as i64, n.heading as usize, n.g)
        };
        for (k, p) in self.primitives[heading].iter().enumerate() {
            let inside = col >= self.margin && row >= self.margin && col + self.margin < self.costmap.width as i64 && row + self.margin < self.costmap.height as i64;
            let cost = if inside { primitive_cost_inside(self.costmap.costs(), &self.linear[heading][k], (row * self.costmap.width as i64 + col) as usize, p, self.config.cost_weight) } else { primitive_cost(self.costmap, p, col, row, self.config.cost_weight) };
            let Some(cost) = cost else { continue };
            let (nc, nr) = ((col + p.dcol as i64) as u32, (row + p.drow as i64) as u32);
            let succ = self.node_for(nc, nr, p.end_heading);
            if self.nodes[succ as usize].h.is_infinite() {
                continue;
            }
            let ng = g + cost;
            let s = &mut self.nodes[succ as usize];
            if ng < s.g - 1e-12 {
                (s.g, s.parent, s.prim) = (ng, id, k as u8);
                match s.flag {
                    // Closed in this iteration: INCONS, for the next one.
                    Flag::Closed => s.flag = Flag::Incons,
                    Flag::Incons => {}
                    Flag::Open | Flag::Idle => {
                        s.flag = Flag::Open;
                        self.open.push(OpenKey { f: ng + self.epsilon * s.h, g: ng, id: succ });
                    }
                }
                if s.h == 0.0 && self.is_goal(nc, nr) && self.best_goal.is_none_or(|b| ng < self.nodes[b as usize].g) {
                    self.best_goal = Some(succ);
                }
            }
        }
    }

    /// The poses from the start to the goal node.
    fn extract(&self, goal: u32, start_world: [f64; 3], goal_world: [f64; 2]) -> LatticePath {
        let mut chain = Vec::new();
        let mut at = goal;
        while self.nodes[at as usize].parent != u32::MAX {
            chain.push(at);
            at = self.nodes[at as usize].parent;
        }
        chain.reverse();
        let mut poses = vec![start_world];
        let mut motions = Vec::with_capacity(chain.len());
        let (mut length, cost) = (0.0, self.nodes[goal as usize].g);
        let s0 = &self.nodes[at as usize];
        let base0 = self.costmap.center_of(s0.col as usize, s0.row as usize);
        if dist2(base0, [start_world[0], start_world[1]]) > 1e-9 {
            poses.push([base0[0], base0[1], start_world[2]]);
        }
        for &id in &chain {
            let n = &self.nodes[id as usize];
            let parent = &self.nodes[n.parent as usize];
            let p = &self.primitives[parent.heading as usize][n.prim as usize];
            let base = self.costmap.center_of(parent.col as usize, parent.row as usize);
            poses.extend(p.samples.iter().map(|s| [base[0] + s[0], base[1] + s[1], s[2]]));
            motions.push(p.motion);
            length += p.length_m;
        }
        let last = *poses.last().unwrap_or(&start_world);
        if self.costmap.cost_at_world(goal_world) < LETHAL && dist2([last[0], last[1]], goal_world) > 1e-9 && segment_free(self.costmap, [last[0], last[1]], goal_world) {
            let d = dist2([last[0], last[1]], goal_world);
            let n = (d / (0.5 * self.costmap.resolution_m)).ceil().max(1.0) as usize;
            poses.extend((1..=n).map(|i| {
                let s = i as f64 / n as f64;
                [last[0] + s * (goal_world[0] - last[0]), last[1] + s * (goal_world[1] - last[1]), last[2]]
            }));
            length += d;
        }
        LatticePath { poses_world: Vec::new(), lattice_poses_world: poses, motions, cost, length_m: length, lattice_length_m: length, epsilon: self.epsilon, expansions: self.expansions, planning_time_s: 0.0, iterations: Vec::new() }
    }
}

/// The primitive's cost from cell (col, row), or `None` if it sweeps a lethal cell.
fn primitive_cost(costmap: &CostMap, p: &Primitive, col: i64, row: i64, weight: f64) -> Option<f64> {
    let mut sum = 0u32;
    for &(dc, dr) in &p.cells {
        let (c, r) = (col + dc as i64, row + dr as i64);
        if c < 0 || r < 0 {
            return None;
        }
        let cost = costmap.cost(c as usize, r as usize);
        if cost >= LETHAL {
            return None;
        }
        sum += cost as u32;
    }
    let mean = sum as f64 / p.cells.len().max(1) as f64;
    Some(p.duration_s * (1.0 + weight * mean / MAX_INFLATED as f64))
}

/// As [`primitive_cost`] from a cell far enough from the map's edge that
/// every swept cell is on the map.
fn primitive_cost_inside(costs: &[u8], offsets: &[isize], base: usize, p: &Primitive, weight: f64) -> Option<f64> {
    let mut sum = 0u32;
    for &off in offsets {
        let cost = costs[(base as isize + off) as usize];
        if cost >= LETHAL {
            return None;
        }
        sum += cost as u32;
    }
    let mean = sum as f64 / offsets.len().max(1) as f64;
    Some(p.duration_s * (1.0 + weight * mean / MAX_INFLATED as f64))
}

/// A straight segment crosses no lethal cell (sampled every half cell).
fn segment_free(costmap: &CostMap, a: [f64; 2], b: [f64; 2]) -> bool {
    let n = (dist2(a, b) / (0.5 * costmap.resolution_m)).ceil().max(1.0) as usize;
    (0..=n).all(|i| {
        let s = i as f64 / n as f64;
        costmap.cost_at_world([a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]) < LETHAL
    })
}

fn polyline_length(poses: &[[f64; 3]]) -> f64 {
    poses.windows(2).map(|w| dist2([w[0][0], w[0][1]], [w[1][0], w[1][1]])).sum()
}

/// The smoother tries shortcut ends this many poses apart.
const SHORTCUT_STRIDE: usize = 4;

/// The longest straight shortcut the smoother takes, metres.
const MAX_SHORTCUT_M: f64 = 15.0;

/// Shortcuts the lattice path (the weighted search's zig-zags): from each
/// kept pose, straight to the furthest later pose whose segment crosses no
/// lethal cell and no cell costlier than the lattice path it replaces; then
/// resampled every half cell with the yaw along the segments.
fn smooth(costmap: &CostMap, poses: &[[f64; 3]], start_world: [f64; 3]) -> Vec<[f64; 3]> {
    let pts: Vec<[f64; 2]> = poses.iter().map(|p| [p[0], p[1]]).collect();
    if pts.len() < 2 {
        return poses.to_vec();
    }
    let costs: Vec<u8> = pts.iter().map(|&p| costmap.cost_at_world(p)).collect();
    let mut keep = vec![0usize];
    let mut i = 0;
    while i + 1 < pts.len() {
        let (mut j, mut best, mut max_cost) = (i + 1, i + 1, costs[i].max(costs[i + 1]));
        while j < pts.len() && dist2(pts[i], pts[j]) <= MAX_SHORTCUT_M {
            // Never through the lethal zone, even from a start the robot was found in.
            if segment_max_cost(costmap, pts[i], pts[j]) <= max_cost.min(MAX_INFLATED) {
                best = j;
            } else if dist2(pts[i], pts[j]) > 2.0 {
                break; // past a blocked view; further poses rarely come back into sight
            }
            // Candidates every few poses (about every two cells), and the last one.
            if j + 1 == pts.len() {
                break;
            }
            let next = (j + SHORTCUT_STRIDE).min(pts.len() - 1);
            max_cost = costs[j + 1..=next].iter().fold(max_cost, |m, &c| m.max(c));
            j = next;
        }
        keep.push(best);
        i = best;
    }
    let res = costmap.resolution_m;
    let mut out = vec![start_world];
    for w in keep.windows(2) {
        let (a, b) = (pts[w[0]], pts[w[1]]);
        let d = dist2(a, b);
        if d < 1e-9 {
            continue;
        }
        let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
        let n = (d / (0.5 * res)).ceil() as usize;
        out.extend((1..=n).map(|k| {
            let s = k as f64 / n as f64;
            [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), yaw]
        }));
    }
    out
}

/// The highest cost along a straight segment (sampled every half cell); lethal if any sample is.
fn segment_max_cost(costmap: &CostMap, a: [f64; 2], b: [f64; 2]) -> u8 {
    let n = (dist2(a, b) / (0.5 * costmap.resolution_m)).ceil().max(1.0) as usize;
    (0..=n).map(|i| {
        let s = i as f64 / n as f64;
        costmap.cost_at_world([a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])])
    }).max().unwrap_or(LETHAL)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::CostMapConfig;
    use crate::test_maps::{campus_like_grid, free_rect};
    use sheepdog_localization::{Cell, OccupancyGrid};

    fn open_room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 200, Cell::Occupied);
        free_rect(&mut g, 0.1, 0.1, 19.9, 19.9, Cell::Free);
        g
    }

    /// No occupied cell has its centre within the robot radius of any pose.
    fn assert_footprints_free(grid: &OccupancyGrid, path: &LatticePath, radius: f64) {
        let reach = (radius / grid.resolution_m).ceil() as i64 + 1;
        for p in &path.poses_world {
            let (c0, r0) = grid.cell_of([p[0], p[1]]).expect("pose on the map");
            for r in (r0 as i64 - reach).max(0)..=(r0 as i64 + reach).min(grid.height as i64 - 1) {
                for c in (c0 as i64 - reach).max(0)..=(c0 as i64 + reach).min(grid.width as i64 - 1) {
                    if grid.get(c as usize, r as usize) == Cell::Occupied {
                        let d = dist2(grid.center_of(c as usize, r as usize), [p[0], p[1]]);
                        assert!(d > radius, "pose {p:?} is {d:.3} m from occupied cell ({c}, {r})");
                    }
                }
            }
        }
    }

    fn assert_reaches(path: &LatticePath, start: [f64; 3], goal: [f64; 2], tol: f64) {
        let (first, last) = (path.poses_world[0], *path.poses_world.last().unwrap());
        assert_eq!(first, start);
        assert!(dist2([last[0], last[1]], goal) <= tol + 1e-9, "ends at {last:?}, goal {goal:?}");
        // Consecutive poses are close: no jumps.
        for w in path.poses_world.windows(2) {
            assert!(dist2([w[0][0], w[0][1]], [w[1][0], w[1][1]]) < 0.2, "jump {:?} -> {:?}", w[0], w[1]);
        }
    }

    #[test]
    fn primitives_end_on_their_cells_and_headings() {
        let res = 0.1;
        let prims = build_primitives(res, &LatticeConfig::default());
        for (h, ps) in prims.iter().enumerate() {
            assert_eq!(ps.len(), 9);
            for p in ps {
                let end = *p.samples.last().unwrap();
                assert!((end[0] - p.dcol as f64 * res).abs() < 1e-9 && (end[1] - p.drow as f64 * res).abs() < 1e-9, "heading {h}: {:?} ends at {end:?}", p.motion);
                let want = if p.motion == Motion::TurnInPlace || p.motion == Motion::Arc { heading_angle(p.end_heading as usize) } else { heading_angle(h) };
                assert!(wrap(end[2] - want).abs() < 1e-9, "heading {h} {:?}: yaw {} vs {want}", p.motion, end[2]);
                assert!(p.duration_s > 0.0);
                if p.motion == Motion::Arc {
                    // The arc's length is near the primitive length and its start tangent is the start heading.
                    assert!((0.6..1.5).contains(&p.length_m), "{}", p.length_m);
                    assert!(wrap(p.samples[0][2] - heading_angle(h)).abs() < 0.3);
                }
            }
        }
    }

    #[test]
    fn open_room_path_is_near_the_straight_line() {
        let cm = CostMap::from_grid(&open_room(), &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig { time_budget_s: 1.0, ..Default::default() });
        for (start, goal) in [([2.0, 2.0, 0.0], [17.0, 12.0]), ([3.0, 15.0, -1.0], [16.0, 4.0]), ([10.0, 2.0, 1.2], [10.0, 17.5])] {
            let path = planner.plan(&cm, start, goal).unwrap();
            assert_reaches(&path, start, goal, 0.3);
            let straight = dist2([start[0], start[1]], goal);
            assert!(path.length_m <= straight * 1.1, "{} m vs straight {straight} m", path.length_m);
            assert_eq!(path.epsilon, 1.0, "an easy search runs down to epsilon 1");
            let walked: f64 = path.poses_world.windows(2).map(|w| dist2([w[0][0], w[0][1]], [w[1][0], w[1][1]])).sum();
            assert!((walked - path.length_m).abs() < 0.35, "{walked} vs {}", path.length_m);
        }
    }

    #[test]
    fn path_goes_through_the_door_and_every_footprint_is_free() {
        // A wall across x = 10 m with a 1.5 m door at y 15..16.5.
        let mut g = open_room();
        free_rect(&mut g, 9.9, 0.0, 10.1, 20.0, Cell::Occupied);
        free_rect(&mut g, 9.8, 15.0, 10.2, 16.5, Cell::Free);
        let cm = CostMap::from_grid(&g, &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig::default());
        let (start, goal) = ([5.0, 5.0, 0.0], [15.0, 5.0]);
        let path = planner.plan(&cm, start, goal).unwrap();
        assert_reaches(&path, start, goal, 0.3);
        assert_footprints_free(&g, &path, 0.35);
        assert!(path.poses_world.iter().any(|p| (p[0] - 10.0).abs() < 0.2 && p[1] > 15.0 && p[1] < 16.5), "passes the door");
        assert!(path.length_m > 2.0 * 5.0f64.hypot(10.0) * 0.98);
    }

    #[test]
    fn ara_star_at_epsilon_one_is_optimal_on_the_lattice() {
        // Against a uniform-cost search (zero heuristic) over the same lattice, on a room with a door.
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 80, 60, Cell::Occupied);
        free_rect(&mut g, 0.1, 0.1, 7.9, 5.9, Cell::Free);
        free_rect(&mut g, 3.9, 0.0, 4.1, 6.0, Cell::Occupied);
        free_rect(&mut g, 3.8, 3.5, 4.2, 5.0, Cell::Free);
        let cm = CostMap::from_grid(&g, &CostMapConfig::default());
        let config = LatticeConfig { time_budget_s: 30.0, ..Default::default() };
        let prims = build_primitives(0.1, &config);
        for (start, goal) in [((15usize, 15usize, 0usize), [6.05, 1.55]), ((20, 45, 12), [6.55, 4.55]), ((10, 10, 4), [3.05, 5.05])] {
            let goal_cell = cm.cell_of(goal).unwrap();
            let h = Heuristic::build(&cm, goal_cell, (start.0, start.1), &config, 0, None);
            let mut ara = AraStar::new(&cm, &prims, &h, &config, goal);
            let (node, eps) = ara.run((start.0, start.1), start.2, Instant::now()).unwrap();
            assert_eq!(eps, 1.0);
            let ara_cost = ara.nodes[node as usize].g;
            let zero = Heuristic { speed: f64::INFINITY, ..Heuristic::build(&cm, goal_cell, (start.0, start.1), &config, 0, None) };
            let ucs_config = LatticeConfig { initial_epsilon: 1.0, ..config };
            let mut ucs = AraStar::new(&cm, &prims, &zero, &ucs_config, goal);
            let (node, _) = ucs.run((start.0, start.1), start.2, Instant::now()).unwrap();
            let best = ucs.nodes[node as usize].g;
            assert!((ara_cost - best).abs() < 1e-9, "ARA* {ara_cost} vs uniform cost {best}");
            assert!(ara.expansions < ucs.expansions, "the heuristic saves work: {} vs {}", ara.expansions, ucs.expansions);
        }
    }

    #[test]
    fn a_path_through_waypoints_visits_them_in_order() {
        let grid = campus_like_grid();
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig::default());
        let wps = [[10.0, 30.0], [30.0, 40.0], [50.0, 45.0]];
        let path = planner.plan_through(&cm, [15.0, 10.0, 0.0], &wps).unwrap();
        assert_footprints_free(&grid, &path, 0.35);
        let mut from = 0;
        for wp in wps {
            let k = path.poses_world[from..].iter().position(|p| dist2([p[0], p[1]], wp) <= 0.3 + 1e-9).expect("waypoint reached") + from;
            from = k;
        }
        assert!(dist2([path.poses_world[from][0], path.poses_world[from][1]], wps[2]) <= 0.3 + 1e-9);
        assert!(matches!(planner.plan_through(&cm, [15.0, 10.0, 0.0], &[[10.0, 30.0], [30.0, 30.0]]), Err(PlanningError::Invalid(_))), "a waypoint inside a building");
        // From a start inside the inflation by a wall, the smoother still keeps out of the lethal zone.
        // Once out of it (the way out is straight to the nearest free cell), never back in.
        let mut hug = planner.plan(&cm, [20.0, 8.7, 0.0], [30.0, 11.0]).unwrap();
        let out = hug.poses_world.iter().position(|p| cm.cost_at_world([p[0], p[1]]) < LETHAL).unwrap();
        assert!(out <= 8, "out of the lethal zone within 0.4 m: {out}");
        hug.poses_world.drain(..out);
        assert_footprints_free(&grid, &hug, 0.35);
        assert!(hug.poses_world.iter().all(|p| cm.cost_at_world([p[0], p[1]]) < LETHAL));
    }

    #[test]
    fn a_changed_map_is_noticed_and_the_path_goes_round_the_new_obstacle() {
        let mut g = campus_like_grid();
        let mut planner = LatticePlanner::new(LatticeConfig::default());
        let (start, goal) = ([15.0, 10.0, 0.0], [55.0, 10.0]);
        let before = planner.plan(&CostMap::from_grid(&g, &CostMapConfig::default()), start, goal).unwrap();
        assert!(before.length_m < 41.0);
        // The corridor at x = 30 m is blocked: the way round is up to y = 40 m and back.
        free_rect(&mut g, 29.0, 8.0, 31.0, 12.0, Cell::Occupied);
        let after = planner.plan(&CostMap::from_grid(&g, &CostMapConfig::default()), start, goal).unwrap();
        assert_footprints_free(&g, &after, 0.35);
        assert!(after.length_m > 90.0, "{} m", after.length_m);
    }

    #[test]
    fn an_enclosed_goal_is_a_clean_error() {
        let mut g = open_room();
        // A closed box around (15, 15).
        free_rect(&mut g, 13.0, 13.0, 17.0, 17.0, Cell::Occupied);
        free_rect(&mut g, 13.2, 13.2, 16.8, 16.8, Cell::Free);
        free_rect(&mut g, 2.0, 8.0, 6.0, 12.0, Cell::Occupied);
        let cm = CostMap::from_grid(&g, &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig::default());
        let t0 = Instant::now();
        assert!(matches!(planner.plan(&cm, [3.0, 3.0, 0.0], [15.0, 15.0]), Err(PlanningError::NoPath { .. })));
        assert!(t0.elapsed().as_secs_f64() < 0.5);
        assert!(matches!(planner.plan(&cm, [3.0, 3.0, 0.0], [25.0, 15.0]), Err(PlanningError::OutsideGrid { what: "lattice goal", .. })));
        assert!(matches!(planner.plan(&cm, [4.0, 10.0, 0.0], [3.0, 3.0]), Err(PlanningError::Blocked { what: "lattice start", .. })));
    }

    /// With the budget counted in expansions the answer does not depend
    /// on the machine: a planner that is slowed down (a sleep between
    /// plans stands in for load, which a wall-clock budget would see) gives
    /// the same path, bit for bit, and stops at the budget.
    #[test]
    fn a_work_budget_makes_the_path_independent_of_the_machine() {
        let grid = campus_like_grid();
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let config = LatticeConfig { clock: SearchClock::Work, work_budget_expansions: 3_000, time_budget_s: 0.0, ..Default::default() };
        let (start, goal) = ([15.0, 10.0, 0.0], [60.0, 40.0]);
        let first = LatticePlanner::new(config).plan(&cm, start, goal).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let second = LatticePlanner::new(config).plan(&cm, start, goal).unwrap();
        assert_eq!((first.poses_world.clone(), first.expansions, first.epsilon), (second.poses_world.clone(), second.expansions, second.epsilon));
        assert_reaches(&first, start, goal, 0.3);
        // A zero wall-clock budget would have stopped at the first solution;
        // the work budget refines until 3,000 expansions (checked every 64)
        // or epsilon 1, whichever comes first.
        let first_solution = first.iterations[0].expansions;
        assert!(first.iterations.len() > 1, "{:?}", first.iterations);
        assert!(first.epsilon <= 1.0 || first.expansions >= 3_000, "{} expansions at epsilon {}", first.expansions, first.epsilon);
        assert!(first.expansions <= first_solution.max(3_000 + 64), "{} expansions, first solution at {first_solution}", first.expansions);
        let wall = LatticePlanner::new(LatticeConfig { time_budget_s: 0.0, ..config }.with_clock(SearchClock::Wall)).plan(&cm, start, goal).unwrap();
        assert_eq!(wall.iterations.len(), 1, "a spent wall-clock budget stops at the first solution");
    }

    #[test]
    fn campus_paths_of_10_40_and_75_m_timed() {
        let grid = campus_like_grid();
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let budget = std::env::var("LATTICE_BUDGET_S").ok().and_then(|v| v.parse().ok()).unwrap_or(LatticeConfig::default().time_budget_s);
        let mut planner = LatticePlanner::new(LatticeConfig { time_budget_s: budget, ..Default::default() });
        let start = [15.0, 10.0, 0.0];
        let mut report = Vec::new();
        for (goal, nominal) in [([25.0, 10.0], 10.0), ([55.0, 10.0], 40.0), ([60.0, 40.0], 75.0)] {
            planner.heuristic = None; // cold: heuristic included
            let path = planner.plan(&cm, start, goal).unwrap();
            assert_reaches(&path, start, goal, 0.3);
            assert_footprints_free(&grid, &path, 0.35);
            let grid_len = crate::costmap::grid_path_length(&cm, [start[0], start[1]], goal, 0.5).unwrap();
            assert!(path.length_m >= nominal * 0.97 && path.length_m <= grid_len * 1.1, "{} m for a {nominal} m route (grid {grid_len})", path.length_m);
            let its: Vec<String> = path.iterations.iter().map(|i| format!("eps {} at {:.1} ms cost {:.1} ({} exp)", i.epsilon, i.elapsed_s * 1e3, i.cost, i.expansions)).collect();
            // The budget holds (with room for a loaded machine: the check runs every 64 expansions).
            assert!(path.planning_time_s < budget + 0.1, "{} s", path.planning_time_s);
            assert!(path.iterations[0].elapsed_s < 0.1, "first solution after {} s", path.iterations[0].elapsed_s);
            report.push(format!("{nominal} m: {:.1} ms (length {:.1} m smoothed, {:.1} m lattice, epsilon {}, {} expansions) [{}]", path.planning_time_s * 1e3, path.length_m, path.lattice_length_m, path.epsilon, path.expansions, its.join(", ")));
        }
        // Re-plan to the same goal from a little further along with a 10 ms budget: the heuristic is reused.
        planner.config_mut().time_budget_s = 0.01;
        planner.plan(&cm, [15.5, 10.0, 0.0], [60.0, 40.0]).unwrap();
        let t0 = Instant::now();
        let re = planner.plan(&cm, [17.0, 10.2, 0.1], [60.0, 40.0]).unwrap();
        let replan_ms = t0.elapsed().as_secs_f64() * 1e3;
        assert_footprints_free(&grid, &re, 0.35);
        assert!(replan_ms < 60.0, "{replan_ms} ms");
        report.push(format!("re-plan 73 m (10 ms budget): {replan_ms:.1} ms (epsilon {}, first solution at {:.1} ms)", re.epsilon, re.iterations[0].elapsed_s * 1e3));
        eprintln!("lattice on the campus-like grid: {}", report.join("; "));
    }

    /// The figures for the record, best of five cold runs each (the
    /// machine is shared): time to the first path, to epsilon 1.3 and to the
    /// lattice optimum. `cargo test -p sheepdog-planning -- --ignored --nocapture lattice_figures`
    #[test]
    #[ignore]
    fn lattice_figures() {
        let cm = CostMap::from_grid(&campus_like_grid(), &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig { time_budget_s: 10.0, ..Default::default() });
        for (goal, nominal) in [([25.0, 10.0], 10.0), ([55.0, 10.0], 40.0), ([60.0, 40.0], 75.0)] {
            let mut best = [f64::INFINITY; 3];
            let mut costs = [0.0; 3];
            let mut cold = f64::INFINITY;
            for _ in 0..5 {
                // Cold (a new map: the coarse grid too), then a new goal on the known map.
                planner.heuristic = None;
                let p = planner.plan(&cm, [15.0, 10.0, 0.0], goal).unwrap();
                cold = cold.min(p.iterations[0].elapsed_s * 1e3);
                planner.plan(&cm, [15.0, 10.0, 0.0], [100.0, 10.0]).unwrap();
                let p = planner.plan(&cm, [15.0, 10.0, 0.0], goal).unwrap();
                let at = |eps: f64| p.iterations.iter().find(|i| i.epsilon <= eps + 1e-9).copied().unwrap();
                for (k, it) in [p.iterations[0], at(1.3), at(1.0)].into_iter().enumerate() {
                    best[k] = best[k].min(it.elapsed_s * 1e3);
                    costs[k] = it.cost;
                }
            }
            eprintln!("{nominal} m: first path {:.1} ms on a known map, {cold:.1} ms on a new one (cost {:.1}), epsilon 1.3 {:.1} ms (cost {:.1}), optimal {:.1} ms (cost {:.1})", best[0], costs[0], best[1], costs[1], best[2], costs[2]);
        }
        planner.config_mut().time_budget_s = 0.01;
        let mut best = f64::INFINITY;
        for k in 0..5 {
            let t0 = Instant::now();
            planner.plan(&cm, [16.0 + 0.2 * k as f64, 10.1, 0.05], [60.0, 40.0]).unwrap();
            best = best.min(t0.elapsed().as_secs_f64() * 1e3);
        }
        eprintln!("re-plan 74 m with a 10 ms budget: {best:.1} ms");
    }
}
