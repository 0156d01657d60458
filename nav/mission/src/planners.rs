//! The planning crate's planners behind the loop's traits: the lattice
//! ARA* as the [`GlobalPlanner`] on an inflated cost map of the robot's own
//! occupancy grid, and the pure-pursuit follower as the [`LocalPlanner`].
//!
//! The grid the lattice searches ([`PlanningMap`]) starts from the grid of
//! the robot's own map (a PCD it built by mapping) and is kept up to date
//! from every sweep's 2D scan at the loop's pose estimate, as log-odds
//! (Nav2's static layer plus obstacle layer). Cells within the LiDAR's
//! blind zone are never cleared by a beam: a bench below the lowest ring
//! stays in the grid while the robot is next to it. The cost map is
//! rebuilt when cells changed (at most once per `rebuild_every_s`), and the
//! path is re-planned when the target moves, the new cost map blocks the
//! path, or the robot strays from it.

use serde::{Deserialize, Serialize};
use sheepdog_localization::{scan2d, Cell, LogOddsConfig, LogOddsGrid, OccupancyGrid, Scan2d, Scan2dConfig};
use sheepdog_planning::{CostMap, CostMapConfig, LatticeConfig, LatticePlanner, PurePursuit, PurePursuitConfig};
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

use crate::stages::{stand, GlobalPlanner, GlobalPlannerReport, LocalPlanner};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlanningMapConfig {
    pub costmap: CostMapConfig,
    pub scan: Scan2dConfig,
    pub log_odds: LogOddsConfig,
    /// Beams never clear cells this close to the robot (the RS-16 does not
    /// see a bench within about 1.1 m), metres.
    pub blind_m: f64,
    /// Scan returns this close to a perceived person are the person's, not the map's, metres.
    pub people_clear_m: f64,
    /// Beams are integrated out to this range, metres.
    pub max_range_m: f64,
    /// The cost map is rebuilt at most this often, seconds.
    pub rebuild_every_s: f64,
}

impl Default for PlanningMapConfig {
    fn default() -> Self {
        Self {
            costmap: CostMapConfig { robot_radius_m: 0.4, inflation_radius_m: 1.2, ..CostMapConfig::default() },
            scan: Scan2dConfig::default(),
            log_odds: LogOddsConfig::default(),
            blind_m: 1.3,
            people_clear_m: 0.6,
            max_range_m: 12.0,
            rebuild_every_s: 1.0,
        }
    }
}

/// The occupancy grid the planners use: the robot's map, updated live.
pub struct PlanningMap {
    config: PlanningMapConfig,
    live: LogOddsGrid,
    costmap: CostMap,
    /// Bumped at every cost-map rebuild.
    version: u64,
    /// Cells that changed class since the last rebuild.
    changed: usize,
    last_rebuild_s: f64,
}

impl PlanningMap {
    pub fn new(grid: &OccupancyGrid, config: PlanningMapConfig) -> Self {
        let live = LogOddsGrid::from_grid(grid, config.log_odds);
        let costmap = CostMap::from_grid(grid, &config.costmap);
        Self { config, live, costmap, version: 0, changed: 0, last_rebuild_s: f64::NEG_INFINITY }
    }

    pub fn costmap(&self) -> &CostMap {
        &self.costmap
    }

    pub fn grid(&self) -> OccupancyGrid {
        self.live.to_grid()
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    /// One sweep (robot frame) at a pose; returns whether the cost map was rebuilt.
    pub fn observe(&mut self, sweep_robot: &[[f32; 3]], pose: Pose2, people_world: &[[f64; 2]], now_s: f64) -> bool {
        let (s, c) = pose.yaw.sin_cos();
        let near_person = |p: &[f32; 3]| {
            let (x, y) = (pose.x + c * p[0] as f64 - s * p[1] as f64, pose.y + s * p[0] as f64 + c * p[1] as f64);
            people_world.iter().any(|q| (q[0] - x).hypot(q[1] - y) < self.config.people_clear_m)
        };
        let kept: Vec<[f32; 3]> = sweep_robot.iter().filter(|p| !near_person(p)).copied().collect();
        let scan = scan2d(&kept, &self.config.scan);
        self.changed += integrate(&mut self.live, &scan, pose, self.config.blind_m, self.config.max_range_m);
        if self.changed > 0 && now_s - self.last_rebuild_s >= self.config.rebuild_every_s {
            self.rebuild(now_s);
            return true;
        }
        false
    }

    fn rebuild(&mut self, now_s: f64) {
        self.costmap = CostMap::from_grid(&self.live.to_grid(), &self.config.costmap);
        tracing::debug!(changed = self.changed, version = self.version + 1, "planning map: cost map rebuilt");
        self.version += 1;
        self.changed = 0;
        self.last_rebuild_s = now_s;
    }
}

/// Integrates a scan as log-odds: each beam clears the cells it crosses
/// beyond `blind_m` and marks its end cell; returns how many cells changed
/// class (occupied / free / unknown).
fn integrate(live: &mut LogOddsGrid, scan: &Scan2d, pose: Pose2, blind_m: f64, max_range_m: f64) -> usize {
    let cfg = live.config;
    let class = |l: f32| if l > cfg.threshold { 1 } else if l < -cfg.threshold { -1 } else { 0 };
    let step = 0.5 * live.resolution_m;
    let mut changed = 0;
    let mut add = |live: &mut LogOddsGrid, x: f64, y: f64, v: f32| {
        let c = ((x - live.origin_world[0]) / live.resolution_m).floor();
        let r = ((y - live.origin_world[1]) / live.resolution_m).floor();
        if c < 0.0 || r < 0.0 || c as usize >= live.width || r as usize >= live.height {
            return;
        }
        let i = r as usize * live.width + c as usize;
        let before = live.log_odds[i];
        let after = (before + v).clamp(cfg.min, cfg.max);
        live.log_odds[i] = after;
        if class(before) != class(after) {
            changed += 1;
        }
    };
    for (i, &range) in scan.ranges_m.iter().enumerate() {
        let hit = range.is_finite() && (range as f64) <= max_range_m;
        let r = if hit { range as f64 } else { (cfg.no_return_free_m as f64).min(max_range_m) };
        let a = pose.yaw + scan.angle_of(i) as f64;
        let (dx, dy) = (a.cos(), a.sin());
        // Cells are visited once per beam: the last cell before the end is freed, the end marked.
        let mut last = None;
        let mut t = blind_m;
        while t < r - live.resolution_m {
            let (x, y) = (pose.x + t * dx, pose.y + t * dy);
            let cell = (((x - live.origin_world[0]) / live.resolution_m).floor() as i64, ((y - live.origin_world[1]) / live.resolution_m).floor() as i64);
            if last != Some(cell) {
                add(live, x, y, cfg.miss);
                last = Some(cell);
            }
            t += step;
        }
        if hit {
            add(live, pose.x + r * dx, pose.y + r * dy, cfg.hit);
        }
    }
    changed
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatticePlannerConfig {
    pub lattice: LatticeConfig,
    pub map: PlanningMapConfig,
    /// A target that moved further than this is planned to anew, metres.
    pub target_moved_m: f64,
    /// A robot further than this from its path gets a new one, metres.
    pub stray_m: f64,
    /// After a failed plan, wait this long before trying the same target again, seconds.
    pub retry_s: f64,
    /// A path is checked against the cost map this far ahead, metres.
    pub check_ahead_m: f64,
    /// A target in an obstacle moves to the nearest free cell within this, metres.
    pub goal_snap_m: f64,
}

impl Default for LatticePlannerConfig {
    fn default() -> Self {
        Self {
            lattice: LatticeConfig { time_budget_s: 0.08, ..LatticeConfig::default() },
            map: PlanningMapConfig::default(),
            target_moved_m: 0.5,
            stray_m: 1.0,
            retry_s: 1.0,
            check_ahead_m: 15.0,
            goal_snap_m: 3.0,
        }
    }
}

/// Why the planner plans now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reason {
    NewTarget,
    Grid,
    Stray,
}

/// The lattice ARA* on the live planning map.
pub struct LatticeGlobalPlanner {
    config: LatticeConfig,
    settings: LatticePlannerConfig,
    map: PlanningMap,
    planner: LatticePlanner,
    path: Vec<[f64; 2]>,
    target: Option<[f64; 2]>,
    path_version: u64,
    now_s: f64,
    failed_at: Option<([f64; 2], f64)>,
    report: GlobalPlannerReport,
}

impl LatticeGlobalPlanner {
    pub fn new(grid: &OccupancyGrid, settings: LatticePlannerConfig) -> Self {
        Self {
            config: settings.lattice,
            settings,
            map: PlanningMap::new(grid, settings.map),
            planner: LatticePlanner::new(settings.lattice),
            path: Vec::new(),
            target: None,
            path_version: 0,
            now_s: 0.0,
            failed_at: None,
            report: GlobalPlannerReport { kind: "lattice".into(), ..Default::default() },
        }
    }

    pub fn map(&self) -> &PlanningMap {
        &self.map
    }

    /// Why the current path needs replacing, if it does.
    fn needs_plan(&self, from: Pose2, target: [f64; 2]) -> Option<Reason> {
        let moved = self.target.is_none_or(|t| (t[0] - target[0]).hypot(t[1] - target[1]) > self.settings.target_moved_m);
        if moved || self.path.is_empty() {
            return Some(Reason::NewTarget);
        }
        if self.path_version != self.map.version() && self.blocked_ahead(from) {
            return Some(Reason::Grid);
        }
        (distance_to_path(&self.path, [from.x, from.y]) > self.settings.stray_m).then_some(Reason::Stray)
    }

    /// Whether the path ahead of the robot now crosses a lethal cell.
    fn blocked_ahead(&self, from: Pose2) -> bool {
        let cm = self.map.costmap();
        let start = nearest_index(&self.path, [from.x, from.y]);
        let mut along = 0.0;
        for w in self.path[start..].windows(2) {
            along += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if along > self.settings.check_ahead_m {
                break;
            }
            // The first metre may lie in the inflation the robot already stands in.
            if along > 0.5 && cm.cost_at_world(w[1]) >= sheepdog_planning::costmap::LETHAL {
                return true;
            }
        }
        false
    }

    fn replan(&mut self, from: Pose2, target: [f64; 2], reason: Reason) {
        if let Some((t, at)) = self.failed_at {
            if (t[0] - target[0]).hypot(t[1] - target[1]) <= self.settings.target_moved_m && self.now_s - at < self.settings.retry_s {
                return;
            }
        }
        let t0 = std::time::Instant::now();
        *self.planner.config_mut() = self.config;
        // A target in an obstacle or its inflation (a waypoint by a bench, a crowd by a wall) moves to the nearest free cell.
        let cm = self.map.costmap();
        let goal = match cm.cell_of(target) {
            Some((c, r)) if cm.is_lethal(c, r) => cm.nearest_free_cell(target, self.settings.goal_snap_m).map_or(target, |(c, r)| cm.center_of(c, r)),
            _ => target,
        };
        let result = self.planner.plan(cm, [from.x, from.y, from.yaw], goal);
        self.report.plan_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        self.target = Some(target);
        self.path_version = self.map.version();
        match result {
            Ok(p) => {
                self.report.plans += 1;
                match reason {
                    Reason::Grid => self.report.replans_grid += 1,
                    Reason::Stray => self.report.replans_stray += 1,
                    Reason::NewTarget => {}
                }
                tracing::debug!(?reason, length_m = p.length_m, ms = p.planning_time_s * 1e3, "global plan");
                self.path = p.points_world();
                self.failed_at = None;
            }
            Err(e) => {
                self.report.failures += 1;
                tracing::warn!(?reason, "global plan to ({:.1}, {:.1}) m failed: {e}", target[0], target[1]);
                self.path.clear();
                self.failed_at = Some((target, self.now_s));
            }
        }
    }
}

impl GlobalPlanner for LatticeGlobalPlanner {
    fn plan(&mut self, from: Pose2, target_world: [f64; 2]) -> Vec<[f64; 2]> {
        if let Some(reason) = self.needs_plan(from, target_world) {
            self.replan(from, target_world, reason);
        }
        self.path.clone()
    }

    fn observe(&mut self, sweep_robot: Option<&[[f32; 3]]>, pose: Pose2, people_world: &[[f64; 2]], now_s: f64) {
        self.now_s = now_s;
        if let Some(sweep) = sweep_robot {
            if self.map.observe(sweep, pose, people_world, now_s) {
                self.report.cost_map_rebuilds += 1;
            }
        }
    }

    fn current_path(&self) -> &[[f64; 2]] {
        &self.path
    }

    fn map_version(&self) -> Option<u64> {
        Some(self.map.version())
    }

    fn map_grid(&self) -> Option<OccupancyGrid> {
        Some(self.map.grid())
    }

    fn report(&self) -> GlobalPlannerReport {
        self.report.clone()
    }
}

fn nearest_index(path: &[[f64; 2]], p: [f64; 2]) -> usize {
    (0..path.len()).min_by(|&a, &b| (path[a][0] - p[0]).hypot(path[a][1] - p[1]).total_cmp(&(path[b][0] - p[0]).hypot(path[b][1] - p[1]))).unwrap_or(0)
}

/// Distance from a point to a polyline (infinite for an empty one).
pub fn distance_to_path(path: &[[f64; 2]], p: [f64; 2]) -> f64 {
    if let [only] = path {
        return (only[0] - p[0]).hypot(only[1] - p[1]);
    }
    path.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = ux * ux + uy * uy;
            let t = if len2 > 0.0 { (((p[0] - a[0]) * ux + (p[1] - a[1]) * uy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            (a[0] + t * ux - p[0]).hypot(a[1] + t * uy - p[1])
        })
        .fold(f64::INFINITY, f64::min)
}

/// The pure-pursuit follower as the loop's local planner; the speed the
/// mission asks for caps its forward speed.
pub struct PurePursuitLocal {
    follower: PurePursuit,
    progress: Option<usize>,
    /// The path the progress hint belongs to (its first and last points and length).
    path_key: Option<([f64; 2], [f64; 2], usize)>,
}

impl PurePursuitLocal {
    pub fn new(config: PurePursuitConfig) -> Self {
        Self { follower: PurePursuit::new(config), progress: None, path_key: None }
    }
}

impl Default for PurePursuitLocal {
    fn default() -> Self {
        Self::new(PurePursuitConfig::default())
    }
}

impl LocalPlanner for PurePursuitLocal {
    fn command(&mut self, pose: Pose2, path: &[[f64; 2]], speed_mps: f64, now: f64) -> VelocityCommand {
        let (Some(&first), Some(&last)) = (path.first(), path.last()) else { return stand(now) };
        let key = Some((first, last, path.len()));
        if key != self.path_key {
            (self.path_key, self.progress) = (key, None);
        }
        let mut f = self.follower;
        f.config.max_forward_m_s = speed_mps.clamp(0.0, self.follower.config.max_forward_m_s);
        let c = f.command_from([pose.x, pose.y, pose.yaw], path, self.progress);
        self.progress = Some(c.segment);
        if c.done {
            return stand(now);
        }
        VelocityCommand { stamp: now, forward: c.forward_m_s, side: c.side_m_s, yaw_rate: c.yaw_rate_rad_s, mode: RobotMode::Walk, body_height: 0.0 }
    }
}

/// The occupancy grid of a map cloud (a PCD the robot built), as the planners want it.
pub fn grid_of_map(points_world: &[[f32; 3]]) -> sheepdog_localization::Result<OccupancyGrid> {
    sheepdog_localization::occupancy_from_map(points_world, &sheepdog_localization::OccupancyConfig::default())
}

/// Free cells of a grid (a check for tests and logs).
pub fn free_cells(grid: &OccupancyGrid) -> usize {
    grid.cells.iter().filter(|&&c| c == Cell::Free).count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_planning::test_maps::free_rect;

    /// A 20 m x 10 m room, walls all round, free inside.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 100, Cell::Occupied);
        free_rect(&mut g, 0.5, 0.5, 19.5, 9.5, Cell::Free);
        g
    }

    /// A ring of robot-frame points at `r` around the robot, 0.5 m high (a bench-high obstacle at every bearing).
    fn ring(r: f32) -> Vec<[f32; 3]> {
        (0..720).map(|i| (i as f32 * 0.5f32).to_radians()).map(|a| [r * a.cos(), r * a.sin(), 0.5]).collect()
    }

    #[test]
    fn a_new_obstacle_rebuilds_the_cost_map_and_blocks_the_path_so_it_is_replanned() {
        let grid = room();
        let mut gp = LatticeGlobalPlanner::new(&grid, LatticePlannerConfig::default());
        let from = Pose2 { x: 2.0, y: 5.0, yaw: 0.0 };
        let path = gp.plan(from, [18.0, 5.0]);
        assert!(path.len() > 10 && distance_to_path(&path, [10.0, 5.0]) < 0.3, "straight across the empty room");
        // A wall across the room at x = 10 m from y = 0.5 to 7 m, seen from the robot's position: points on it.
        let wall: Vec<[f32; 3]> = (0..130).map(|k| [8.0, -4.5 + 0.05 * k as f32, 0.5]).collect();
        for k in 0..10 {
            gp.observe(Some(&wall), from, &[], 0.1 * k as f64);
        }
        gp.observe(Some(&wall), from, &[], 2.0);
        assert!(gp.map().version() >= 1, "the cost map was rebuilt");
        assert!(gp.map().costmap().cost_at_world([10.0, 3.0]) >= sheepdog_planning::costmap::LETHAL);
        let path = gp.plan(from, [18.0, 5.0]);
        assert_eq!(gp.report().replans_grid, 1);
        // The new path goes round the wall's end (y > 7 m) and never through it.
        assert!(path.iter().any(|p| (p[0] - 10.0).abs() < 0.5 && p[1] > 7.0), "round the end");
        assert!(path.iter().all(|p| gp.map().costmap().cost_at_world(*p) < sheepdog_planning::costmap::LETHAL || (p[0] - 2.0).abs() < 0.5));
    }

    #[test]
    fn cells_in_the_blind_zone_are_never_cleared_by_beams() {
        let mut g = room();
        // A bench-sized obstacle 0.8 m ahead of the robot, in the map.
        free_rect(&mut g, 2.7, 4.8, 2.9, 5.2, Cell::Occupied);
        let mut map = PlanningMap::new(&g, PlanningMapConfig::default());
        let pose = Pose2 { x: 2.0, y: 5.0, yaw: 0.0 };
        // The sweep sees only a ring 6 m out: every beam passes over the bench.
        for k in 0..50 {
            map.observe(&ring(6.0), pose, &[], 0.1 * k as f64);
        }
        assert_eq!(map.grid().at_world([2.8, 5.0]), Cell::Occupied, "the bench within the blind zone stays");
        // The same bench seen from 3 m away, with beams passing over it, is cleared (the map was wrong).
        let mut far = PlanningMap::new(&g, PlanningMapConfig::default());
        for k in 0..50 {
            far.observe(&ring(6.0), Pose2 { x: 0.8, y: 5.0, yaw: 0.0 }, &[], 0.1 * k as f64);
        }
        assert_ne!(far.grid().at_world([2.8, 5.0]), Cell::Occupied);
    }

    #[test]
    fn returns_on_people_stay_out_of_the_grid() {
        let mut map = PlanningMap::new(&room(), PlanningMapConfig::default());
        let pose = Pose2 { x: 5.0, y: 5.0, yaw: 0.0 };
        let person: Vec<[f32; 3]> = (0..20).map(|k| [3.05, -0.1 + 0.01 * k as f32, 1.0]).collect();
        for k in 0..20 {
            map.observe(&person, pose, &[[8.0, 5.0]], 0.1 * k as f64);
        }
        assert_eq!(map.grid().at_world([8.05, 5.0]), Cell::Free);
        for k in 0..20 {
            map.observe(&person, pose, &[], 0.1 * k as f64);
        }
        assert_eq!(map.grid().at_world([8.05, 5.0]), Cell::Occupied);
    }

    #[test]
    fn pure_pursuit_follows_the_path_at_the_missions_speed_and_stands_at_its_end() {
        let mut lp = PurePursuitLocal::default();
        let path = [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]];
        let c = lp.command(Pose2::default(), &path, 0.5, 1.0);
        assert!((c.forward - 0.5).abs() < 1e-9 && c.yaw_rate.abs() < 1e-9 && c.stamp == 1.0, "{c:?}");
        let end = lp.command(Pose2 { x: 10.0, y: 0.0, yaw: 0.0 }, &path, 0.5, 2.0);
        assert_eq!((end.forward, end.side, end.yaw_rate), (0.0, 0.0, 0.0));
        assert_eq!(lp.command(Pose2::default(), &[], 0.5, 3.0).forward, 0.0);
    }
}

#[cfg(test)]
mod loop_tests {
    use super::*;
    use sheepdog_planning::test_maps::free_rect;

    /// The lattice planner and pure pursuit drive a kinematic robot (100 Hz,
    /// the commands integrated exactly) across a room with a wall in the
    /// way: it arrives and never comes within its radius of the wall.
    #[test]
    fn the_planners_in_the_loop_drive_round_an_obstacle_without_contact() {
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 100, Cell::Occupied);
        free_rect(&mut g, 0.5, 0.5, 19.5, 9.5, Cell::Free);
        free_rect(&mut g, 9.8, 0.0, 10.2, 6.5, Cell::Occupied);
        let mut gp = LatticeGlobalPlanner::new(&g, LatticePlannerConfig::default());
        let mut lp = PurePursuitLocal::default();
        let (mut pose, goal, dt) = (Pose2 { x: 3.0, y: 3.0, yaw: 0.0 }, [17.0, 3.0], 0.01);
        let mut min_clearance = f64::INFINITY;
        for k in 0..12_000 {
            let now = k as f64 * dt;
            gp.observe(None, pose, &[], now);
            let path = gp.plan(pose, goal);
            let c = lp.command(pose, &path, 0.6, now);
            let (s, co) = pose.yaw.sin_cos();
            pose = Pose2 { x: pose.x + (c.forward * co - c.side * s) * dt, y: pose.y + (c.forward * s + c.side * co) * dt, yaw: pose.yaw + c.yaw_rate * dt };
            // Distance to the wall's box (x 9.8..10.2, y up to 6.5).
            let dx = (pose.x - pose.x.clamp(9.8, 10.2)).abs();
            let dy = (pose.y - pose.y.clamp(0.0, 6.5)).abs();
            min_clearance = min_clearance.min(dx.hypot(dy));
            if (pose.x - goal[0]).hypot(pose.y - goal[1]) < 0.3 {
                break;
            }
        }
        assert!((pose.x - goal[0]).hypot(pose.y - goal[1]) < 0.3, "arrived: {pose:?}");
        assert!(min_clearance > 0.4, "kept clear of the wall: {min_clearance} m");
        assert_eq!(gp.report().failures, 0);
    }
}
