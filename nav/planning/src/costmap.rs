//! The inflated cost map the planners search: an exact Euclidean distance
//! transform to the occupied cells, lethal where the robot's disc would
//! touch an obstacle, an exponential decay out to the inflation radius (as
//! Nav2's inflation layer); and grid distances between world points
//! (8-connected Dijkstra and A*, no corner cutting) for routing's edge
//! energies and the lattice planner's heuristic.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};
use sheepdog_localization::{Cell, OccupancyGrid};

use crate::PlanningError;

/// The robot's centre here would put its disc into an obstacle.
pub const LETHAL: u8 = 254;
/// The highest cost of a traversable cell (at the edge of the lethal zone).
pub const MAX_INFLATED: u8 = 252;

/// What unknown cells mean to the planners.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum UnknownCells {
    /// As occupied: lethal, and inflated like walls.
    Obstacle,
    /// As free.
    Free,
    /// Traversable at this cost (0..=MAX_INFLATED); not inflated.
    Penalty(u8),
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CostMapConfig {
    /// The robot's footprint as a disc, metres (the Laikago's half-diagonal).
    pub robot_radius_m: f64,
    /// Beyond this clearance a cell costs nothing, metres.
    pub inflation_radius_m: f64,
    /// Exponential decay of the cost with clearance past the robot radius, 1/m.
    pub decay_per_m: f64,
    pub unknown: UnknownCells,
}

impl Default for CostMapConfig {
    fn default() -> Self {
        Self { robot_radius_m: 0.35, inflation_radius_m: 1.0, decay_per_m: 3.0, unknown: UnknownCells::Obstacle }
    }
}

/// Per-cell costs (0 free ..= [`MAX_INFLATED`], [`LETHAL`]) and clearances
/// on the occupancy grid's cells and frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMap {
    pub resolution_m: f64,
    pub origin_world: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// Row-major from the lowest y, as the occupancy grid.
    cost: Vec<u8>,
    /// Distance from each cell centre to the nearest obstacle cell centre, metres.
    clearance_m: Vec<f32>,
}

impl CostMap {
    pub fn from_grid(grid: &OccupancyGrid, config: &CostMapConfig) -> Self {
        let is_source = |c: Cell| c == Cell::Occupied || (c == Cell::Unknown && config.unknown == UnknownCells::Obstacle);
        // A grid whose cell list does not match its size (a damaged file) reads as unknown where short.
        let cells: Vec<Cell> = (0..grid.width * grid.height).map(|i| grid.cells.get(i).copied().unwrap_or(Cell::Unknown)).collect();
        if cells.len() != grid.cells.len() {
            tracing::warn!(cells = grid.cells.len(), width = grid.width, height = grid.height, "occupancy grid: cell count does not match its size");
        }
        let sources: Vec<bool> = cells.iter().map(|&c| is_source(c)).collect();
        let clearance_m: Vec<f32> = squared_edt(&sources, grid.width, grid.height).into_iter().map(|d2| (d2.sqrt() * grid.resolution_m) as f32).collect();
        // A pose anywhere inside a cell may be half a diagonal from its centre.
        let lethal_below_m = config.robot_radius_m + grid.resolution_m * std::f64::consts::FRAC_1_SQRT_2;
        let cost = cells
            .iter()
            .zip(&clearance_m)
            .map(|(&cell, &d)| {
                let inflated = inflation_cost(d as f64, lethal_below_m, config);
                match (cell, config.unknown) {
                    (Cell::Unknown, UnknownCells::Penalty(p)) => inflated.max(p.min(MAX_INFLATED)),
                    _ => inflated,
                }
            })
            .collect();
        Self { resolution_m: grid.resolution_m, origin_world: grid.origin_world, width: grid.width, height: grid.height, cost, clearance_m }
    }

    /// The cell (col, row) holding a world point, if inside the map.
    pub fn cell_of(&self, world: [f64; 2]) -> Option<(usize, usize)> {
        let c = ((world[0] - self.origin_world[0]) / self.resolution_m).floor();
        let r = ((world[1] - self.origin_world[1]) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height).then_some((c as usize, r as usize))
    }

    pub fn center_of(&self, col: usize, row: usize) -> [f64; 2] {
        [self.origin_world[0] + (col as f64 + 0.5) * self.resolution_m, self.origin_world[1] + (row as f64 + 0.5) * self.resolution_m]
    }

    /// Cost of a cell; outside the map is lethal.
    pub fn cost(&self, col: usize, row: usize) -> u8 {
        if col < self.width && row < self.height {
            self.cost[row * self.width + col]
        } else {
            LETHAL
        }
    }

    /// Cost at a world point; outside the map is lethal.
    pub fn cost_at_world(&self, world: [f64; 2]) -> u8 {
        self.cell_of(world).map_or(LETHAL, |(c, r)| self.cost(c, r))
    }

    pub fn is_lethal(&self, col: usize, row: usize) -> bool {
        self.cost(col, row) >= LETHAL
    }

    /// Distance from the cell's centre to the nearest obstacle cell's centre
    /// (infinite on a map without obstacles).
    pub fn clearance_m(&self, col: usize, row: usize) -> f64 {
        self.clearance_m[row * self.width + col] as f64
    }

    /// Row-major costs, for planners that index cells directly.
    pub fn costs(&self) -> &[u8] {
        &self.cost
    }

    /// A map with cells `factor` times larger, each as cheap as its cheapest
    /// cell (so a passage stays open): for fast approximate grid distances
    /// (routing's edge lengths), not for collision checks.
    pub fn coarsened(&self, factor: usize) -> CostMap {
        let f = factor.max(1);
        let (w, h) = (self.width.div_ceil(f), self.height.div_ceil(f));
        let (mut cost, mut clearance_m) = (vec![LETHAL; w * h], vec![0.0f32; w * h]);
        for r in 0..self.height {
            for c in 0..self.width {
                let (i, k) = (r * self.width + c, (r / f) * w + c / f);
                cost[k] = cost[k].min(self.cost[i]);
                clearance_m[k] = clearance_m[k].max(self.clearance_m[i]);
            }
        }
        CostMap { resolution_m: self.resolution_m * f as f64, origin_world: self.origin_world, width: w, height: h, cost, clearance_m }
    }

    /// The traversable cell nearest to a world point, searching out to
    /// `max_radius_m` (a crowd by a wall, a robot pose inside the inflation).
    pub fn nearest_free_cell(&self, world: [f64; 2], max_radius_m: f64) -> Option<(usize, usize)> {
        let fx = (world[0] - self.origin_world[0]) / self.resolution_m - 0.5;
        let fy = (world[1] - self.origin_world[1]) / self.resolution_m - 0.5;
        let reach = (max_radius_m / self.resolution_m).ceil() as i64 + 1;
        let (cx, cy) = (fx.round() as i64, fy.round() as i64);
        let mut best: Option<(f64, (usize, usize))> = None;
        for r in (cy - reach).max(0)..=(cy + reach).min(self.height as i64 - 1) {
            for c in (cx - reach).max(0)..=(cx + reach).min(self.width as i64 - 1) {
                let d = ((c as f64 - fx).powi(2) + (r as f64 - fy).powi(2)).sqrt() * self.resolution_m;
                if d <= max_radius_m && !self.is_lethal(c as usize, r as usize) && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, (c as usize, r as usize)));
                }
            }
        }
        best.map(|(_, cell)| cell)
    }

    /// The traversable cell for a world point: its own cell, or the nearest
    /// within `snap_m`; errors name the point's role.
    pub fn snap(&self, what: &'static str, world: [f64; 2], snap_m: f64) -> Result<(usize, usize), PlanningError> {
        match self.cell_of(world) {
            None => Err(PlanningError::OutsideGrid { what, x: world[0], y: world[1] }),
            Some((c, r)) if !self.is_lethal(c, r) => Ok((c, r)),
            Some(_) => self.nearest_free_cell(world, snap_m).ok_or(PlanningError::Blocked { what, x: world[0], y: world[1] }),
        }
    }
}

fn inflation_cost(clearance_m: f64, lethal_below_m: f64, config: &CostMapConfig) -> u8 {
    if clearance_m < lethal_below_m {
        LETHAL
    } else if clearance_m >= config.inflation_radius_m {
        0
    } else {
        (MAX_INFLATED as f64 * (-config.decay_per_m * (clearance_m - lethal_below_m)).exp()).round() as u8
    }
}

/// Exact squared Euclidean distance transform (Felzenszwalb and
/// Huttenlocher), in cells squared, to the `true` cells; infinite when there
/// are none.
pub fn squared_edt(sources: &[bool], width: usize, height: usize) -> Vec<f64> {
    let mut d: Vec<f64> = sources.iter().map(|&s| if s { 0.0 } else { f64::INFINITY }).collect();
    let n = width.max(height);
    let (mut f, mut out, mut v, mut z) = (vec![0.0; n], vec![0.0; n], vec![0usize; n], vec![0.0; n + 1]);
    for c in 0..width {
        for r in 0..height {
            f[r] = d[r * width + c];
        }
        edt_1d(&f[..height], &mut out[..height], &mut v, &mut z);
        for r in 0..height {
            d[r * width + c] = out[r];
        }
    }
    for r in 0..height {
        f[..width].copy_from_slice(&d[r * width..(r + 1) * width]);
        edt_1d(&f[..width], &mut out[..width], &mut v, &mut z);
        d[r * width..(r + 1) * width].copy_from_slice(&out[..width]);
    }
    d
}

/// The 1D lower envelope of parabolas; infinite samples contribute none.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k: isize = -1;
    for q in 0..n {
        if !f[q].is_finite() {
            continue;
        }
        loop {
            if k < 0 {
                k = 0;
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            let p = v[k as usize];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k as usize] {
                k -= 1;
            } else {
                k += 1;
                v[k as usize] = q;
                z[k as usize] = s;
                z[k as usize + 1] = f64::INFINITY;
                break;
            }
        }
    }
    if k < 0 {
        out.iter_mut().for_each(|o| *o = f64::INFINITY);
        return;
    }
    let mut j = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[j + 1] < q as f64 {
            j += 1;
        }
        let p = v[j];
        *o = (q as f64 - p as f64).powi(2) + f[p];
    }
}

/// A heap entry ordered by smallest key first.
#[derive(Clone, Copy, PartialEq)]
pub(crate) struct MinKey(pub f64, pub u32);

impl Eq for MinKey {}
impl Ord for MinKey {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}
impl PartialOrd for MinKey {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The 8 neighbours of a cell on a traversable grid with their step
/// lengths in cells; diagonals only where both orthogonal cells are
/// traversable (no cutting wall corners).
#[inline]
pub(crate) fn for_each_neighbour(free: impl Fn(usize) -> bool, width: usize, height: usize, i: usize, mut f: impl FnMut(usize, f64)) {
    let (c, r) = (i % width, i / width);
    let (w, e, s, n) = (c > 0 && free(i - 1), c + 1 < width && free(i + 1), r > 0 && free(i - width), r + 1 < height && free(i + width));
    if w {
        f(i - 1, 1.0);
    }
    if e {
        f(i + 1, 1.0);
    }
    if s {
        f(i - width, 1.0);
    }
    if n {
        f(i + width, 1.0);
    }
    let d = std::f64::consts::SQRT_2;
    if s && w && free(i - width - 1) {
        f(i - width - 1, d);
    }
    if s && e && free(i - width + 1) {
        f(i - width + 1, d);
    }
    if n && w && free(i + width - 1) {
        f(i + width - 1, d);
    }
    if n && e && free(i + width + 1) {
        f(i + width + 1, d);
    }
}

/// Shortest 8-connected path lengths over the traversable cells from a set
/// of source cells, metres; infinite where unreached.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    pub resolution_m: f64,
    pub origin_world: [f64; 2],
    pub width: usize,
    pub height: usize,
    dist_m: Vec<f64>,
}

impl DistanceField {
    /// Dijkstra from `sources` (cells, with their starting lengths, metres)
    /// over the non-lethal cells of the cost map. With `stop_at`, stops once
    /// every one of those cells is settled (cells further away stay infinite).
    pub fn compute(costmap: &CostMap, sources: &[((usize, usize), f64)], stop_at: Option<&[(usize, usize)]>) -> Self {
        let (w, h) = (costmap.width, costmap.height);
        let costs = costmap.costs();
        let free = |i: usize| costs[i] < LETHAL;
        let mut dist = vec![f64::INFINITY; w * h];
        let mut heap = BinaryHeap::new();
        for &((c, r), d0) in sources {
            if c < w && r < h && free(r * w + c) && d0 < dist[r * w + c] {
                dist[r * w + c] = d0;
                heap.push(MinKey(d0, (r * w + c) as u32));
            }
        }
        let mut pending: Vec<usize> = stop_at.map(|t| t.iter().filter(|&&(c, r)| c < w && r < h).map(|&(c, r)| r * w + c).collect()).unwrap_or_default();
        let res = costmap.resolution_m;
        while let Some(MinKey(d, i)) = heap.pop() {
            let i = i as usize;
            if d > dist[i] {
                continue;
            }
            if stop_at.is_some() {
                pending.retain(|&t| t != i);
                if pending.is_empty() {
                    break;
                }
            }
            for_each_neighbour(free, w, h, i, |j, step| {
                let nd = d + step * res;
                if nd < dist[j] {
                    dist[j] = nd;
                    heap.push(MinKey(nd, j as u32));
                }
            });
        }
        Self { resolution_m: res, origin_world: costmap.origin_world, width: w, height: h, dist_m: dist }
    }

    /// Path length to a cell, metres (infinite if unreached or outside).
    pub fn at(&self, col: usize, row: usize) -> f64 {
        if col < self.width && row < self.height {
            self.dist_m[row * self.width + col]
        } else {
            f64::INFINITY
        }
    }
}

/// Length of the shortest 8-connected path between two world points on the
/// cost map's traversable cells, metres (A*, octile heuristic). Points in
/// the inflation are first moved to the nearest traversable cell within
/// `snap_m` (the move is added to the length).
pub fn grid_path_length(costmap: &CostMap, from_world: [f64; 2], to_world: [f64; 2], snap_m: f64) -> Result<f64, PlanningError> {
    let (w, h) = (costmap.width, costmap.height);
    let a = costmap.snap("path start", from_world, snap_m)?;
    let b = costmap.snap("path goal", to_world, snap_m)?;
    let extra = dist2(from_world, costmap.center_of(a.0, a.1)) + dist2(to_world, costmap.center_of(b.0, b.1));
    let res = costmap.resolution_m;
    let octile = |i: usize| {
        let (dx, dy) = ((i % w).abs_diff(b.0) as f64, (i / w).abs_diff(b.1) as f64);
        (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)) * res
    };
    let costs = costmap.costs();
    let free = |i: usize| costs[i] < LETHAL;
    let (start, goal) = (a.1 * w + a.0, b.1 * w + b.0);
    let mut g = vec![f64::INFINITY; w * h];
    g[start] = 0.0;
    let mut heap = BinaryHeap::from([MinKey(octile(start), start as u32)]);
    while let Some(MinKey(f, i)) = heap.pop() {
        let i = i as usize;
        if i == goal {
            return Ok(g[goal] + extra);
        }
        if f > g[i] + octile(i) + 1e-9 {
            continue;
        }
        let gi = g[i];
        for_each_neighbour(free, w, h, i, |j, step| {
            let ng = gi + step * res;
            if ng < g[j] {
                g[j] = ng;
                heap.push(MinKey(ng + octile(j), j as u32));
            }
        });
    }
    Err(PlanningError::NoPath { from_x: from_world[0], from_y: from_world[1], to_x: to_world[0], to_y: to_world[1] })
}

/// Grid path lengths from one world point to many, metres (one Dijkstra
/// that stops when all targets are settled); `f64::INFINITY` for a target
/// that cannot be reached or is off the map.
pub fn path_lengths_from(costmap: &CostMap, from_world: [f64; 2], targets_world: &[[f64; 2]], snap_m: f64) -> Result<Vec<f64>, PlanningError> {
    let a = costmap.snap("path start", from_world, snap_m)?;
    let d0 = dist2(from_world, costmap.center_of(a.0, a.1));
    let cells: Vec<Option<(usize, usize)>> = targets_world.iter().map(|&t| costmap.snap("path target", t, snap_m).ok()).collect();
    let stop: Vec<(usize, usize)> = cells.iter().flatten().copied().collect();
    let field = DistanceField::compute(costmap, &[(a, d0)], Some(&stop));
    Ok(cells.iter().zip(targets_world).map(|(cell, &t)| cell.map_or(f64::INFINITY, |(c, r)| field.at(c, r) + dist2(t, costmap.center_of(c, r)))).collect())
}

pub(crate) fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10 m x 4 m room at 0.1 m with walls all round and, when `door` is
    /// given, a wall across at x = 5 m with a 1.2 m door whose centre is at
    /// that y.
    fn room(door: Option<f64>) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 100, 40, Cell::Free);
        for c in 0..100 {
            g.set(c, 0, Cell::Occupied);
            g.set(c, 39, Cell::Occupied);
        }
        for r in 0..40 {
            g.set(0, r, Cell::Occupied);
            g.set(99, r, Cell::Occupied);
        }
        if let Some(y) = door {
            for r in 0..40 {
                let cy = (r as f64 + 0.5) * 0.1;
                if (cy - y).abs() > 0.6 {
                    g.set(50, r, Cell::Occupied);
                }
            }
        }
        g
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 23, 17, Cell::Free);
        for &(c, r) in &[(3, 4), (20, 1), (11, 11), (11, 12), (0, 16)] {
            g.set(c, r, Cell::Occupied);
        }
        let src: Vec<bool> = g.cells.iter().map(|&c| c == Cell::Occupied).collect();
        let d = squared_edt(&src, 23, 17);
        for r in 0..17 {
            for c in 0..23 {
                let want = [(3, 4), (20, 1), (11, 11), (11, 12), (0, 16)].iter().map(|&(oc, or): &(i32, i32)| ((c as i32 - oc).pow(2) + (r as i32 - or).pow(2)) as f64).fold(f64::INFINITY, f64::min);
                assert_eq!(d[r * 23 + c], want, "cell ({c}, {r})");
            }
        }
        assert!(squared_edt(&[false; 6], 3, 2).iter().all(|d| d.is_infinite()));
    }

    #[test]
    fn inflation_is_lethal_near_walls_and_decays_to_zero() {
        let cm = CostMap::from_grid(&room(None), &CostMapConfig::default());
        // Row r's centre is (r - 0 + 0.5) * 0.1 - 0.05 = r * 0.1 m from the bottom wall's centre line.
        assert_eq!(cm.cost(50, 0), LETHAL);
        assert_eq!(cm.cost(50, 4), LETHAL, "0.4 m clearance < 0.35 + half a diagonal");
        assert!((cm.clearance_m(50, 5) - 0.5).abs() < 1e-6);
        assert_eq!(cm.cost(50, 5), 199, "252 exp(-3 (0.5 - 0.4207))");
        let c = |r| cm.cost(50, r);
        for r in 5..10 {
            assert!(c(r) > c(r + 1), "decreasing with clearance: row {r} {} vs {}", c(r), c(r + 1));
        }
        let want = (MAX_INFLATED as f64 * (-3.0f64 * (0.7 - 0.35 - 0.1 * std::f64::consts::FRAC_1_SQRT_2)).exp()).round() as u8;
        assert_eq!(c(7), want);
        assert_eq!(c(10), 0, "1.0 m clearance is past the inflation radius");
        assert_eq!(c(20), 0);
        assert_eq!(cm.cost(500, 5), LETHAL, "off the map");
    }

    #[test]
    fn unknown_cells_follow_the_configuration() {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 30, 30, Cell::Free);
        g.set(15, 15, Cell::Unknown);
        let as_obstacle = CostMap::from_grid(&g, &CostMapConfig::default());
        assert_eq!(as_obstacle.cost(15, 15), LETHAL);
        assert_eq!(as_obstacle.cost(15, 18), LETHAL);
        assert!(as_obstacle.cost(15, 22) > 0);
        let free = CostMap::from_grid(&g, &CostMapConfig { unknown: UnknownCells::Free, ..Default::default() });
        assert!(free.costs().iter().all(|&c| c == 0));
        let pen = CostMap::from_grid(&g, &CostMapConfig { unknown: UnknownCells::Penalty(100), ..Default::default() });
        assert_eq!(pen.cost(15, 15), 100);
        assert_eq!(pen.cost(15, 16), 0);
    }

    #[test]
    fn a_grid_with_too_few_cells_reads_as_unknown_where_short() {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 10, 10, Cell::Free);
        g.cells.truncate(50);
        let cm = CostMap::from_grid(&g, &CostMapConfig { unknown: UnknownCells::Penalty(7), ..Default::default() });
        assert_eq!((cm.cost(3, 2), cm.cost(3, 7)), (0, 7));
    }

    #[test]
    fn corridor_path_is_the_straight_distance() {
        let cm = CostMap::from_grid(&room(None), &CostMapConfig::default());
        let len = grid_path_length(&cm, [1.05, 2.05], [8.95, 2.05], 0.5).unwrap();
        assert!((len - 7.9).abs() < 1e-9, "{len}");
        // A diagonal in the open: octile length.
        let len = grid_path_length(&cm, [2.05, 1.05], [4.05, 3.05], 0.5).unwrap();
        assert!((len - 20.0 * std::f64::consts::SQRT_2 * 0.1).abs() < 1e-9, "{len}");
    }

    #[test]
    fn a_wall_with_a_door_makes_the_path_go_through_it() {
        // Door centred at y = 3.2 m: from (2, 1) to (8, 1) the path climbs to the door and back.
        let cm = CostMap::from_grid(&room(Some(3.2)), &CostMapConfig::default());
        let len = grid_path_length(&cm, [2.05, 1.05], [8.05, 1.05], 0.5).unwrap();
        let straight = 6.0;
        assert!(len > straight + 1.0, "detour through the door: {len}");
        // Lower bound: straight lines to the lowest traversable cell of the door (row 30, y = 3.05 m);
        // upper: via the door's centre, at most the 8-connected factor (8.3 %) longer.
        let (low, high) = (2.0 * 3.0f64.hypot(2.0), 2.0 * 3.0f64.hypot(2.15) * 1.09);
        assert!(len >= low && len <= high, "{len} not in [{low}, {high}]");
        // The Dijkstra from the start agrees with A*.
        let many = path_lengths_from(&cm, [2.05, 1.05], &[[8.05, 1.05], [3.05, 1.05]], 0.5).unwrap();
        assert!((many[0] - len).abs() < 1e-9 && (many[1] - 1.0).abs() < 1e-9, "{many:?}");
        // Closing the door: no path, and a clean error.
        let cm = CostMap::from_grid(&room(Some(-5.0)), &CostMapConfig::default());
        assert!(matches!(grid_path_length(&cm, [2.05, 1.05], [8.05, 1.05], 0.5), Err(PlanningError::NoPath { .. })));
        assert!(path_lengths_from(&cm, [2.05, 1.05], &[[8.05, 1.05]], 0.5).unwrap()[0].is_infinite());
    }

    #[test]
    fn points_in_the_inflation_snap_and_points_off_the_map_are_errors() {
        let cm = CostMap::from_grid(&room(None), &CostMapConfig::default());
        // 0.2 m from the bottom wall: lethal, snapped up to the first free row (row 5, centre 0.55 m).
        let len = grid_path_length(&cm, [3.05, 0.25], [3.05, 2.05], 0.5).unwrap();
        assert!((len - 1.8).abs() < 1e-9, "{len}");
        assert!(matches!(grid_path_length(&cm, [3.05, 0.25], [3.05, 2.05], 0.1), Err(PlanningError::Blocked { what: "path start", .. })));
        assert!(matches!(grid_path_length(&cm, [30.0, 2.0], [3.05, 2.05], 0.5), Err(PlanningError::OutsideGrid { what: "path start", .. })));
    }
}
