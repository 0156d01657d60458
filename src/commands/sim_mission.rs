//! `sheepdog sim --planner lattice` and `--mission crowds`: the planners
//! and the mission put into the loop, on the robot's own map.
//!
//! The map: `--planning-map` names a map the robot built: a PCD from
//! `sheepdog sim --build-map`, or a map_server YAML + PGM. A YAML that
//! does not exist yet is built here first, once, by a mapping walk (the
//! waypoint patrol with dead reckoning, an empty campus, another seed,
//! every sweep's 2D scan into a log-odds grid at the robot's own pose
//! estimate) and written to that path, so the next run reads it (the cache). Its occupancy grid is what the
//! lattice planner searches (updated live from the sweeps) and what the
//! patrol graph and routing are made from; the simulator's own world is
//! never read.

use std::path::{Path, PathBuf};

use image::Rgb;
use sheepdog_viz::{LegendEntry, Mark};
use serde_json::json;
use sheepdog_localization::{read_map_server, read_pcd, scan2d_from_lidar, write_map_server, Cell, LogOddsConfig, LogOddsGrid, OccupancyGrid, Scan2dConfig};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::mission::{CrowdMission, CrowdMissionConfig, MissionMap, MissionRecord};
use sheepdog_mission::mission_report::{mission_report_with, CueTruth, ReportConfig, TruthCrowd};
use sheepdog_mission::planners::{grid_of_map, LatticeGlobalPlanner, LatticePlannerConfig, PurePursuitLocal};
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, RobotConfig};
use sheepdog_planning::{CostMap, HeatMap, RoutingConfig, SearchClock};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::{Scenario, Sim};

#[derive(clap::Args, Clone)]
pub struct MissionArgs {
    /// The mission: waypoints (the scenario's patrol loop) or crowds (patrol
    /// graph and heat map, routing over detected crowds, approach, cue).
    #[arg(long, default_value = "waypoints")]
    pub mission: String,
    /// The global planner: straight (a segment to the target) or lattice
    /// (ARA* on the robot's own map, pure pursuit following it). `--mission
    /// crowds` always plans with the lattice.
    #[arg(long, default_value = "straight")]
    pub planner: String,
    /// The robot's own map the planners use: a PCD it built (`--build-map`)
    /// or a map_server YAML (+ PGM); a missing YAML is built by a mapping
    /// walk and written here.
    #[arg(long, value_name = "MAP.pcd", default_value = "out/planning-map.yaml")]
    pub planning_map: PathBuf,
    /// The crowd heat map, read at the start and written at the end (missing
    /// or damaged: a warning and a fresh map).
    #[arg(long, value_name = "HEAT.json")]
    pub heat_map: Option<PathBuf>,
}

impl MissionArgs {
    fn wants_lattice(&self) -> anyhow::Result<bool> {
        anyhow::ensure!(matches!(self.mission.as_str(), "waypoints" | "crowds"), "--mission {}: expected waypoints or crowds", self.mission);
        anyhow::ensure!(matches!(self.planner.as_str(), "straight" | "lattice"), "--planner {}: expected straight or lattice", self.planner);
        Ok(self.planner == "lattice" || self.mission == "crowds")
    }
}

/// What the run needs at its end.
pub struct MissionSetup {
    pub grid: OccupancyGrid,
    heat_path: Option<PathBuf>,
    crowds: bool,
}

/// Puts the planners (and the crowd mission) into the loop's parts. Their
/// anytime searches count their budgets by `clock`: work when the run is
/// stepped as fast as the machine allows (so that a seed replays exactly
/// under any load), wall-clock time when it is paced to real time.
pub fn install(args: &MissionArgs, parts: &mut LoopParts, scn: &Scenario, cfg: &RobotConfig, backend: Option<&str>, clock: SearchClock) -> anyhow::Result<Option<MissionSetup>> {
    if !args.wants_lattice()? {
        return Ok(None);
    }
    let grid = planning_grid(&args.planning_map, scn, cfg, backend)?;
    let mut settings = LatticePlannerConfig::default();
    settings.lattice.clock = clock;
    parts.global_planner = Box::new(LatticeGlobalPlanner::new(&grid, settings));
    parts.local_planner = Box::new(PurePursuitLocal::default());
    let crowds = args.mission == "crowds";
    if crowds {
        // The mission's own patrol speed (0.8 m/s, the safety layer's
        // forward cap), not the scenario's: `sim` sets `cfg.patrol_speed_mps`
        // to the scenario's 0.6 m/s, which is the waypoint patrol's (and the
        // mapping walk's) cruise speed; at 0.6 m/s a 26 m spoke from the
        // plaza to a square took 43 s instead of 33 s.
        let config = CrowdMissionConfig::default();
        let config = CrowdMissionConfig { patrol_speed_mps: config.patrol_speed_mps.min(cfg.safety.max_forward_mps), routing: RoutingConfig { clock, ..config.routing }, ..config };
        let map = MissionMap::new(&CostMap::from_grid(&grid, &settings.map.costmap), &config);
        eprintln!("mission: patrol graph of {} nodes ({} junctions), {} edges", map.graph.nodes.len(), map.graph.count(sheepdog_planning::NodeKind::Junction), map.graph.edges.len());
        let heat = heat_map_for(args.heat_map.as_deref(), &map, &config)?;
        parts.mission = Box::new(CrowdMission::new(map, heat, config));
    }
    Ok(Some(MissionSetup { grid, heat_path: args.heat_map.clone(), crowds }))
}

/// The heat map from its file; a missing or damaged one is a warning and a fresh map.
fn heat_map_for(path: Option<&Path>, map: &MissionMap, config: &CrowdMissionConfig) -> anyhow::Result<HeatMap> {
    if let Some(p) = path {
        match HeatMap::load_for(p, &map.graph) {
            Ok(mut h) => {
                h.restart_clock(0.0);
                eprintln!("mission: heat map {}", p.display());
                return Ok(h);
            }
            Err(e) => tracing::warn!("{e}; starting a fresh heat map"),
        }
    }
    Ok(CrowdMission::fresh_heat(&map.graph, config)?)
}

/// The occupancy grid of the robot's own map: a PCD it built
/// (`sim --build-map`), or a map_server YAML + PGM pair, read; a missing
/// YAML is built once by a mapping walk and written there (the cache).
pub fn planning_grid(path: &Path, scn: &Scenario, cfg: &RobotConfig, backend: Option<&str>) -> anyhow::Result<OccupancyGrid> {
    let _ = backend;
    let is_pcd = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("pcd"));
    let grid = if is_pcd {
        let cloud = read_pcd(path)?;
        grid_of_map(&cloud.points)?
    } else {
        if !path.exists() {
            mapping_walk(path, scn, cfg)?;
        }
        read_map_server(path)?
    };
    anyhow::ensure!(grid.width > 0 && grid.height > 0, "{}: the map has no cells", path.display());
    eprintln!("planning map: {} (grid {} x {} cells of {} m, {} free)", path.display(), grid.width, grid.height, grid.resolution_m, sheepdog_mission::planners::free_cells(&grid));
    Ok(grid)
}

/// The mapping walk: one full loop of the scenario's patrol (back at its
/// first waypoint after the last; at most three times the loop's length at
/// the patrol speed) with the loop's own pose estimate on an empty campus
/// (another seed); every sweep's 2D scan goes into a log-odds grid at that
/// estimate; the grid is written as a map_server pair. A walk cut off by a
/// fixed duration left the last arms of the loop unmapped.
fn mapping_walk(path: &Path, scn: &Scenario, cfg: &RobotConfig) -> anyhow::Result<()> {
    let mut walk = scn.clone();
    walk.seed = scn.seed.wrapping_add(1000);
    walk.crowd.count = 0;
    walk.crowd.replay = None;
    let closed: Vec<[f64; 2]> = cfg.patrol.iter().chain(cfg.patrol.first()).copied().collect();
    let length: f64 = closed.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let cap_s = 3.0 * length / cfg.patrol_speed_mps.max(0.1) + 60.0;
    eprintln!("planning map: {} missing; mapping walk of one patrol loop ({length:.0} m, at most {cap_s:.0} s, seed {}) first", path.display(), walk.seed);
    let mut sim = Sim::new(&walk)?;
    let rig = sim.cameras().to_vec();
    let patrol = WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps);
    let reach_m = patrol.reach_radius_m;
    let parts = LoopParts::standard(cfg, &rig, Box::new(patrol), None);
    let mut control = ControlLoop::new(parts);
    // The grid spans the patrol with 30 m (the scan's range) around it.
    let (mut lo, mut hi) = ([cfg.start_pose.x, cfg.start_pose.y], [cfg.start_pose.x, cfg.start_pose.y]);
    for p in &cfg.patrol {
        (lo, hi) = ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])]);
    }
    let (res, pad) = (0.1, 30.0);
    let (w, h) = (((hi[0] - lo[0] + 2.0 * pad) / res).ceil() as usize, ((hi[1] - lo[1] + 2.0 * pad) / res).ceil() as usize);
    let mut live = LogOddsGrid::from_grid(&OccupancyGrid::new(res, [lo[0] - pad, lo[1] - pad], w, h, Cell::Unknown), LogOddsConfig::default());
    let scan_cfg = Scan2dConfig::default();
    let robot_from_lidar = cfg.robot_from_lidar();
    // Waypoints passed so far (as the patrol counts them: within its reach, at the pose estimate).
    let mut passed = 0usize;
    drive(&mut sim, &mut control, |sim, _, obs, out| {
        let p = out.pose.pose_world_from_robot;
        if let Some(sweep) = obs.sweeps.last() {
            let points: Vec<[f32; 3]> = sweep.points.iter().map(|p| [p.x, p.y, p.z]).collect();
            let scan = scan2d_from_lidar(&points, &robot_from_lidar, &scan_cfg);
            live.update(&scan, [p.x, p.y, p.yaw]);
        }
        let next = closed[passed.min(closed.len() - 1)];
        if out.pose.healthy && (next[0] - p.x).hypot(next[1] - p.y) < reach_m {
            passed += 1;
        }
        passed < closed.len() && sim.truth().time_s < cap_s
    })?;
    eprintln!("planning map: walked {passed} of {} waypoints of the loop in {:.0} s", closed.len(), sim.truth().time_s);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    }
    write_map_server(&live.to_grid(), path)?;
    eprintln!("planning map: {} written (+ .pgm)", path.display());
    Ok(())
}

/// The violation person-seconds of the same seed's crowd with no robot in
/// the world, over the seconds the run simulated (what `sim --no-robot`
/// reports), for the crowd mission's ratio; None for other runs.
pub fn without_robot(scn: &Scenario, seconds: f64, setup: &MissionSetup) -> anyhow::Result<Option<f64>> {
    if !setup.crowds {
        return Ok(None);
    }
    let mut alone = scn.clone();
    alone.duration_s = seconds;
    let mut world = sheepdog_robot_io::sim::CrowdOnly::new(&alone)?;
    world.run(|_| {})?;
    Ok(Some(world.report(0.0).crowds.violation_person_seconds))
}

/// The robot's true position once a second, for the report.
#[derive(Default)]
pub struct RobotTrack {
    pub samples: Vec<(f64, [f64; 2])>,
}

impl RobotTrack {
    pub fn sample(&mut self, t: f64, p: sheepdog_robot_io::types::Pose2) {
        if self.samples.last().is_none_or(|(t0, _)| t - t0 >= 1.0 - 1e-9) {
            self.samples.push((t, [p.x, p.y]));
        }
    }
}

/// After the run: the heat map saved, the mission picture, the report's
/// `mission` and `planner` objects.
pub fn finish(setup: &MissionSetup, control: &ControlLoop, track: &RobotTrack, truth: &[TruthCrowd], cues: &[CueTruth], violation: (Option<f64>, Option<f64>), png: &Path) -> anyhow::Result<serde_json::Value> {
    let record = control.mission().record();
    let planner = control.global_planner().report();
    let mut out = json!({"planner": planner_summary(&planner)});
    let picture = png.with_file_name(format!("{}-mission.png", png.file_stem().and_then(|s| s.to_str()).unwrap_or("sim")));
    draw(setup, control, record.as_ref(), &picture)?;
    out["planner"]["png"] = json!(picture.display().to_string());
    if let (true, Some(record)) = (setup.crowds, record.as_ref()) {
        if let (Some(path), Some(heat)) = (&setup.heat_path, &record.heat) {
            heat.save(path)?;
        }
        let report = mission_report_with(truth, &track.samples, record, violation.0, violation.1, cues, &ReportConfig::default());
        out["mission"] = serde_json::to_value(&report)?;
        out["mission"]["decisions"] = json!(record.decisions.len());
        out["mission"]["cues"] = serde_json::to_value(cues)?;
        out["mission"]["decision_log"] = serde_json::to_value(&record.decisions)?;
    }
    Ok(out)
}

fn planner_summary(p: &sheepdog_mission::stages::GlobalPlannerReport) -> serde_json::Value {
    let mut ms = p.plan_ms.clone();
    ms.sort_by(f64::total_cmp);
    let q = |f: f64| ms.get(((ms.len().saturating_sub(1)) as f64 * f).round() as usize).copied();
    json!({"kind": p.kind, "plans": p.plans, "replans_grid": p.replans_grid, "replans_stray": p.replans_stray, "failures": p.failures, "cost_map_rebuilds": p.cost_map_rebuilds, "plan_ms": {"median": q(0.5), "p99": q(0.99), "max": ms.last()}})
}

/// The robot's grid with the patrol graph, the heat, the last route, the
/// planned path and the cues, with a title, a legend and a scale bar.
fn draw(setup: &MissionSetup, control: &ControlLoop, record: Option<&MissionRecord>, path: &Path) -> anyhow::Result<()> {
    let grid = &setup.grid;
    let empty = sheepdog_planning::PatrolGraph::from_parts(Vec::new(), Vec::new())?;
    let graph = record.and_then(|r| r.graph.as_ref()).unwrap_or(&empty);
    let mut img = sheepdog_planning::draw(grid, graph);
    let mut entries = sheepdog_planning::grid_legend(graph);
    let (route, cue, planned) = (Rgb([150, 0, 200]), Rgb([0, 160, 160]), Rgb([0, 170, 0]));
    if let Some(r) = record {
        if let (Some(g), Some(h)) = (&r.graph, &r.heat) {
            sheepdog_planning::draw_heat(&mut img, grid, g, h, r.duration_s);
            // The nodes again, smaller, so that their kind shows inside the heat.
            for n in &g.nodes {
                let colour = match n.kind {
                    sheepdog_planning::NodeKind::Junction => sheepdog_planning::patrol_graph::JUNCTION,
                    sheepdog_planning::NodeKind::End => sheepdog_planning::patrol_graph::END,
                    sheepdog_planning::NodeKind::Corner => sheepdog_planning::patrol_graph::CORNER,
                };
                let r_px = (0.2 / grid.resolution_m) as f32;
                sheepdog_viz::shapes::outlined_disc(&mut img, sheepdog_planning::grid_px(grid, n.position_world), r_px.max(2.0), colour, 1.0, Rgb([25, 25, 25]));
            }
            entries.push(LegendEntry::new(Mark::Disc(Rgb([255, 110, 0])), "crowd heat (larger: more)"));
        }
        sheepdog_planning::draw_path(&mut img, grid, &r.last_route_world, route);
        for c in &r.cues {
            sheepdog_planning::draw_marker(&mut img, grid, c.robot_world, 0.4, cue);
            if let Some(w) = c.crowd_world {
                sheepdog_planning::draw_path(&mut img, grid, &[c.robot_world, w], cue);
            }
        }
        if !r.last_route_world.is_empty() {
            entries.push(LegendEntry::new(Mark::Line(route, 3.0), "last route over the crowds"));
        }
        entries.push(LegendEntry::new(Mark::Disc(cue), format!("voice cue, line to its crowd ({})", r.cues.len())));
    }
    sheepdog_planning::draw_path(&mut img, grid, control.global_planner().current_path(), planned);
    entries.push(LegendEntry::new(Mark::Line(planned, 3.0), "planned path"));
    let head = "the robot's map: patrol graph, heat, route";
    let sub = format!("mission at t = {:.1} s", record.map_or(0.0, |r| r.duration_s));
    sheepdog_planning::annotate(&mut img, grid, &[head, &sub], &entries);
    img.save(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The planner's and the mission's lines of the summary.
pub fn print_summary(m: &serde_json::Value) {
    let p = &m["planner"];
    eprintln!("  planner           {:>10} plans ({} re-plans on a changed grid, {} on straying, {} failed), median {} ms; picture {}", p["plans"], p["replans_grid"], p["replans_stray"], p["failures"], p["plan_ms"]["median"], p["png"]);
    if let Some(r) = m.get("mission") {
        let s = &r["state_seconds"];
        eprintln!("  mission           {:>10} crowds detected, {} cues, coverage {}, state seconds patrol {} route {} approach {} cue {}", r["detections"], r["cues_played"], r["coverage_fraction"], s["patrol"], s["route"], s["approach"], s["cue"]);
    }
}

/// The simulator's crowd episodes as the mission report takes them.
pub fn truth_crowds(c: &sheepdog_robot_io::sim::CrowdTruthReport) -> Vec<TruthCrowd> {
    c.episodes
        .iter()
        .map(|e| TruthCrowd {
            start_s: e.start_s,
            end_s: e.end_s,
            // A crowd the cue broke up stood, left alone, until its planned end.
            stood_until_s: if e.dispersed_after_cue { e.planned_end_s.max(e.end_s) } else { e.end_s },
            centre_world: e.centroid_world,
            size: e.size,
            dispersed_after_cue: e.dispersed_after_cue,
            cued_at_s: e.cued_at_s,
            group: e.group,
        })
        .collect()
}

/// A cue as the simulator's truth sees it at the moment it is given: the
/// robot's true position, the nearest standing group and its nearest
/// member's true distance.
pub fn cue_truth(truth: &sheepdog_robot_io::sim::Truth<'_>, cue: &sheepdog_mission::voice::CueRecord) -> CueTruth {
    let robot = [truth.pose_world.x, truth.pose_world.y];
    let nearest = truth
        .groups
        .iter()
        .filter(|g| g.is_standing())
        .filter_map(|g| {
            let d = g.members.iter().filter_map(|&m| truth.pedestrians.get(m)).map(|p| (p.pos[0] - robot[0]).hypot(p.pos[1] - robot[1])).reduce(f64::min)?;
            Some((g, d))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    CueTruth {
        t_s: cue.t_s,
        crowd_id: cue.crowd_id,
        measured_m: cue.distance_m,
        robot_world: robot,
        true_nearest_m: nearest.map(|(_, d)| d),
        group: nearest.map(|(g, _)| g.id),
        episode_start_s: nearest.and_then(|(g, _)| g.standing_since_s),
    }
}
