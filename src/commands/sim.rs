//! `sheepdog sim`: the control loop driving the simulated robot on the
//! campus (or a TOML scene): the waypoint patrol, the perception cycle on
//! every sweep, the safety layer with the last word, optional faults.
//! Prints a summary, writes a bird's-eye PNG (the loop's last perception
//! cycle and the safety stops drawn over it) and optionally a JSON report,
//! an MCAP recording and a pcap of the LiDAR traffic.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use serde_json::json;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::fault_score::FaultScorer;
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, PerceptionStage, RobotConfig};
use sheepdog_perception::Vec2;
use sheepdog_robot_io::capture::{RecordOptions, RunRecorder};
use sheepdog_robot_io::mcap::fox::CloudOptions;
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::{parse_faults, Scenario, ServeEndpoints, Sim};
use sheepdog_safety::OperatorStop;
use sheepdog_planning::SearchClock;

use super::run_outputs::RunOutputs;
use super::sim_mapping;
use super::sim_mission;
use super::sim_perception::{sim_config, SimPerception};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML (every field optional; without it the built-in campus runs).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Robot configuration (safety distances, social distances, ...; see `sheepdog config`).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Seed of the world: pedestrians, hot spots, sensor noise, odometry drift (default: the scenario's, 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Pace to this multiple of real time (default: as fast as possible).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Number of simulated pedestrians.
    #[arg(long)]
    pub pedestrians: Option<usize>,
    /// Replay real ETH/UCY trajectories instead (e.g. biwi_eth, students001).
    #[arg(long)]
    pub replay_peds: Option<String>,
    /// Faults to inject: kind@start+duration[:param], comma separated, e.g.
    /// `lidar-drop@120+5,camera-drop@200+10:front,link-loss@300+2,packet-loss@0+600:0.2,lidar-noise@400+60:0.05`.
    #[arg(long)]
    pub faults: Option<String>,
    /// Record the run to MCAP (Foxglove's protobuf schemas; open it in Foxglove
    /// with docs/foxglove-layout.json).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// With --record: keep every n-th sweep as a point cloud.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub cloud_every: u64,
    /// With --record or --live: thin each cloud to one return per voxel of
    /// this size, metres, coordinates to 9 mantissa bits (0: every return,
    /// exact, about 130 MB per simulated minute).
    #[arg(long, default_value_t = 0.5)]
    pub cloud_voxel: f64,
    /// With --record: also keep the raw RS-16 packets (for `sheepdog replay`
    /// through the driver; about 25 MB more per simulated minute).
    #[arg(long)]
    pub raw_packets: bool,
    /// Serve a live view (Foxglove's WebSocket protocol, the recording's
    /// channels) on ADDR; the run is paced to real time unless --speed says otherwise.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<std::net::SocketAddr>,
    #[command(flatten)]
    pub ros2: super::ros2::Ros2Args,
    /// The social-distancing result of every perception cycle as JSON lines
    /// (people, edges, crowds) to this file, `-` for stdout.
    #[arg(long, value_name = "FILE")]
    pub social: Option<PathBuf>,
    /// Also write the LiDAR's UDP traffic as a pcap capture.
    #[arg(long)]
    pub pcap: Option<PathBuf>,
    /// Print the JSON report on stdout (the summary stays on stderr).
    #[arg(long)]
    pub json: bool,
    /// Write the JSON report here (parent folders created).
    #[arg(long, short, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// Bird's-eye PNG (default: next to the --out report, else sim.png).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Perception cycle: people within this range of the robot enter the
    /// social graph, metres; 0 turns the perception off.
    #[arg(long, default_value_t = 10.0)]
    pub perception_range: f64,
    /// auto | gpu | cpu (the perception's LiDAR projection, and its networks with --detector).
    #[arg(long)]
    pub backend: Option<String>,
    /// The cameras draw pictures (people cut from the PETS footage in the
    /// shared folder) and the detector and re-id network find the people in
    /// them (default: the cameras give their boxes directly).
    #[arg(long)]
    pub detector: bool,
    #[command(flatten)]
    pub nets: super::ModelFiles,
    /// Write the loop's pose estimate and the true pose (t, x, y, yaw,
    /// true x, true y, true yaw every 0.1 s) as CSV.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Serve instead: expose the simulated Laikago (UDP 127.0.0.1:8007), the
    /// RS-16 (sending to 127.0.0.1:6699/7788) and the box cameras (sending to
    /// 127.0.0.1:7600-7603) for an outside robot computer (`sheepdog run`),
    /// at real-time pace, and write the matching robot.toml here.
    #[arg(long, value_name = "ROBOT.toml")]
    pub serve: Option<PathBuf>,
    /// Map the patrol (scan-to-map NDT with keyframes) and write the map here as PCD.
    #[arg(long, value_name = "MAP.pcd")]
    pub build_map: Option<PathBuf>,
    /// The map the NDT localiser matches against (with --localiser ndt).
    #[arg(long, value_name = "MAP.pcd")]
    pub map: Option<PathBuf>,
    /// The loop's localiser: odometry (the Laikago's, drifting) or ndt (on --map).
    #[arg(long, default_value = "odometry")]
    pub localiser: String,
    /// The crowd alone: the same seed and pedestrians, no robot in the world
    /// (no sensors, no loop); reports the crowd truth for comparison.
    #[arg(long, conflicts_with_all = ["serve", "record", "pcap", "build_map", "map", "faults"])]
    pub no_robot: bool,
    #[command(flatten)]
    pub mission: sim_mission::MissionArgs,
}

/// Poses sampled every 0.1 s, written as CSV.
#[derive(Default)]
pub struct Trajectory {
    rows: Vec<String>,
    next_t: f64,
}

impl Trajectory {
    pub fn sample(&mut self, t: f64, estimate: sheepdog_robot_io::types::Pose2) {
        self.sample_with_truth(t, estimate, None);
    }

    pub fn sample_with_truth(&mut self, t: f64, estimate: sheepdog_robot_io::types::Pose2, truth: Option<sheepdog_robot_io::types::Pose2>) {
        if t + 1e-9 < self.next_t {
            return;
        }
        self.next_t += 0.1;
        let mut row = format!("{t:.3},{:.4},{:.4},{:.5}", estimate.x, estimate.y, estimate.yaw);
        if let Some(p) = truth {
            row.push_str(&format!(",{:.4},{:.4},{:.5}", p.x, p.y, p.yaw));
        }
        self.rows.push(row);
    }

    pub fn write(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let header = if self.rows.first().is_some_and(|r| r.matches(',').count() > 3) { "t_s,x_m,y_m,yaw_rad,true_x_m,true_y_m,true_yaw_rad" } else { "t_s,x_m,y_m,yaw_rad" };
        std::fs::write(path, format!("{header}\n{}\n", self.rows.join("\n"))).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }
}

/// The scenario with the command line's overrides.
fn scenario_of(args: &Args) -> anyhow::Result<Scenario> {
    let mut scn = match &args.scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::default(),
    };
    if let Some(s) = args.seed {
        scn.seed = s;
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d >= 0.0, "--duration must be a non-negative number of seconds");
        scn.duration_s = d;
    }
    if let Some(n) = args.pedestrians {
        scn.crowd.count = n;
    }
    if let Some(r) = &args.replay_peds {
        scn.crowd.replay = Some(r.clone());
    }
    if let Some(x) = args.speed {
        anyhow::ensure!(x.is_finite() && x > 0.0, "--speed must be positive");
    }
    anyhow::ensure!(args.perception_range.is_finite() && args.perception_range >= 0.0, "--perception-range must be a non-negative number of metres");
    if args.detector {
        anyhow::ensure!(args.perception_range > 0.0, "--detector needs the perception (--perception-range above 0)");
        scn.camera.pixels = true;
    }
    scn.validate().map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    Ok(scn)
}

/// The robot configuration for a simulated run: the file's (or the
/// defaults'), with the scenario's start pose and patrol.
pub fn robot_config_for(scn: &Scenario, path: Option<&std::path::Path>) -> anyhow::Result<RobotConfig> {
    let mut cfg = match path {
        Some(p) => RobotConfig::load(p)?,
        None => RobotConfig::default(),
    };
    cfg.start_pose = scn.start;
    cfg.patrol = scn.world.patrol.clone();
    cfg.patrol_speed_mps = scn.patrol_speed_mps;
    Ok(cfg)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(!(args.json && args.social.as_deref() == Some(std::path::Path::new("-"))), "--json and --social - would both write stdout: send one of them to a file (--out FILE.json, --social FILE)");
    let scn = scenario_of(&args)?;
    if args.no_robot {
        return super::sim_no_robot::run(&args, &scn);
    }
    if let Some(robot_toml) = &args.serve {
        return serve(&args, &scn, robot_toml);
    }
    let cfg = robot_config_for(&scn, args.robot.as_deref())?;
    for out in [&args.record, &args.pcap, &args.out, &args.png, &args.trajectory, &args.build_map].into_iter().flatten() {
        super::ensure_parent(out)?;
    }
    let png = args.png.clone().unwrap_or_else(|| match &args.out {
        Some(j) => j.with_extension("png"),
        None => PathBuf::from("sim.png"),
    });
    let cameras: Vec<String> = cfg.cameras.iter().map(|c| c.name.clone()).collect();
    let faults = match &args.faults {
        Some(spec) => parse_faults(spec, &cameras)?,
        None => Vec::new(),
    };
    let mut sim = Sim::with_faults(&scn, faults)?;
    anyhow::ensure!(args.cloud_voxel.is_finite() && args.cloud_voxel >= 0.0, "--cloud-voxel must be a non-negative number of metres");
    let cloud = if args.cloud_voxel > 0.0 { CloudOptions { voxel_m: args.cloud_voxel, ..Default::default() } } else { CloudOptions::full() };
    let options = RecordOptions { cloud_every: args.cloud_every, raw_packets: args.raw_packets, cloud };
    let recorder = RunRecorder::with_options(args.record.as_deref(), args.pcap.as_deref(), options)?;
    sim.keep_packets(recorder.wants_packets());
    let rig = sim.cameras().to_vec();
    let mut outputs = RunOutputs::new(recorder, cfg.robot_from_lidar(), &rig, args.live, args.social.as_deref(), &args.ros2)?;
    // a live view or ROS 2 peer sees the run at real time unless --speed says otherwise
    let speed = args.speed.or((args.live.is_some() || args.ros2.ros2.is_some()).then_some(1.0));
    let perception = if args.perception_range > 0.0 {
        let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
        eprintln!("perception: adapter {} (backend {})", device.adapter_name(), device.backend_name());
        let mut pcfg = sim_config(args.perception_range);
        pcfg.graph = cfg.social.clone();
        let (detector, embedder) = args.nets.load_if(args.detector, &device)?;
        Some(PerceptionStage::new(&device, &rig, cfg.robot_from_lidar(), detector, embedder, pcfg)?)
    } else {
        None
    };
    let patrol = WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps);
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(patrol), perception);
    // SIGINT / SIGTERM end the run early, with the recording, the picture
    // and the report finished.
    let operator = OperatorStop::install(None)?;
    parts.operator_stop = Some(Box::new(move || operator.requested()));
    parts.teleop = outputs.teleop();
    if let Some(localiser) = sim_mapping::localiser_of(&args.localiser, args.map.as_ref(), args.backend.as_deref(), &cfg)? {
        parts.localiser = localiser;
    }
    let clock = if speed.is_some() { SearchClock::Wall } else { SearchClock::Work };
    let mission_setup = sim_mission::install(&args.mission, &mut parts, &scn, &cfg, args.backend.as_deref(), clock)?;
    let mut track = sim_mission::RobotTrack::default();
    let mut control = ControlLoop::new(parts);
    let mut map_builder = sim_mapping::map_builder_of(args.build_map.as_ref(), args.backend.as_deref(), &cfg)?;
    let mut map_error = None;

    let mut seen = SimPerception::new(args.perception_range);
    let mut scorer = FaultScorer::new(sim.faults());
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let bar = progress_bar(steps);
    let wall0 = Instant::now();
    let mut k = 0u64;
    let mut trajectory = Trajectory::default();
    let mut cues: Vec<(f64, [f64; 2])> = Vec::new();
    let mut cue_truths = Vec::new();
    drive(&mut sim, &mut control, |sim, control, obs, out| {
        k += 1;
        let truth = sim.truth();
        trajectory.sample_with_truth(obs.time_s, out.pose.pose_world_from_robot, Some(truth.pose_world));
        track.sample(obs.time_s, truth.pose_world);
        if let (Some(_), Some(record)) = (&out.cue, control.last_cue()) {
            cue_truths.push(sim_mission::cue_truth(&truth, record));
        }
        scorer.observe(&truth, &out.verdict);
        let peds: Vec<[f64; 2]> = truth.pedestrians.iter().filter(|p| p.active).map(|p| p.pos).collect();
        outputs.step(control, obs, out, Some((truth.pose_world, &peds)));
        if out.cue.is_some() {
            let p = out.pose.pose_world_from_robot;
            cues.push((obs.time_s, [p.x, p.y]));
        }
        if let Some(cycle) = &out.cycle {
            let live = cycle.graph.people.iter().map(|p| p.id).collect();
            seen.absorb(cycle, Vec2::new(truth.pose_world.x, truth.pose_world.y), &live);
        }
        if let Some(builder) = map_builder.as_mut() {
            if let Err(e) = builder.observe(obs, &sim_mapping::people_of(out.cycle.as_ref())) {
                map_error = Some(e);
                return false;
            }
        }
        if k.is_multiple_of(100) {
            bar.set_position(k);
        }
        pace(speed, obs.time_s, wall0);
        k < steps
    })?;
    if let Some(e) = map_error {
        anyhow::bail!("mapping: {e}");
    }
    bar.finish_and_clear();
    if let Some(path) = &args.trajectory {
        trajectory.write(path)?;
    }
    let loop_report = control.report();
    let mut report = sim.report(wall0.elapsed().as_secs_f64());
    let planning_map = control.global_planner().map_grid();
    let picture = super::sim_picture::compose(
        sim.picture(&[]),
        &super::sim_picture::Overlay {
            title: vec![
                format!("sheepdog sim   t = {:.1} s", report.sim_seconds),
                format!("seed {}, {} pedestrians, {} sweeps, {} safety stops, {} voice cues", report.seed, report.pedestrians, report.lidar_sweeps, loop_report.stop_positions_world.len(), cues.len()),
            ],
            grid: planning_map.as_ref(),
            route: control.global_planner().current_path(),
            stops: &loop_report.stop_positions_world,
            cues: &cues,
            perception: (args.perception_range > 0.0).then_some(&seen),
            distances_m: (cfg.social.danger_m, cfg.social.warning_m),
        },
    );
    picture.save(&png).map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))?;
    report.png = Some(png.display().to_string());
    outputs.recorder.log(report.sim_seconds, &format!("sim seed {} finished: {} sweeps, {} collisions", report.seed, report.lidar_sweeps, report.collisions));
    let ros2_report = outputs.finish(report.sim_seconds)?;
    let perception_summary = if args.perception_range > 0.0 {
        Some(seen.summary()?)
    } else {
        None
    };
    print_summary(&report, &loop_report, perception_summary.as_ref(), scorer.outcomes());
    let mission_json = match &mission_setup {
        Some(setup) => {
            let alone = sim_mission::without_robot(&scn, report.sim_seconds, setup)?;
            Some(sim_mission::finish(setup, &control, &track, &sim_mission::truth_crowds(&report.crowds), &cue_truths, (Some(report.crowds.violation_person_seconds), alone), &png)?)
        }
        None => None,
    };
    if let Some(m) = &mission_json {
        sim_mission::print_summary(m);
    }
    if let (Some(builder), Some(path)) = (map_builder.as_ref(), args.build_map.as_ref()) {
        sim_mapping::finish_map(builder, path)?;
    }
    eprintln!("  picture           {}", png.display());
    if let Some(r) = &args.record {
        eprintln!("  recording         {}", r.display());
    }
    if args.out.is_some() || args.json {
        let mut value = serde_json::to_value(&report)?;
        if let Some(obj) = value.as_object_mut() {
            let s = &loop_report.safety;
            obj.insert(
                "safety".into(),
                json!({
                    "stops": s.stops,
                    "slowdowns": s.slowdowns,
                    "interventions_by_reason": s.interventions_by_reason,
                    "max_stop_latency_ms": scorer.outcomes().iter().filter_map(|f| f.stopped_after_ms).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v)))),
                    "min_clearance_m": s.min_clearance_m,
                    "min_pedestrian_clearance_m": report.min_pedestrian_clearance_m,
                    "ticks_by_reason": s.ticks_by_reason,
                }),
            );
            obj.insert("faults".into(), serde_json::to_value(scorer.outcomes())?);
            if let Some(r) = ros2_report {
                obj.insert("ros2".into(), r);
            }
            obj.insert("loop".into(), json!({"steps": loop_report.steps, "mean_step_ms": loop_report.mean_step_ms, "mission": loop_report.mission_state, "teleop_steps": loop_report.teleop_steps}));
            obj.insert("voice".into(), json!({"cues_played": loop_report.cues.len(), "cues": loop_report.cues}));
            let l = &loop_report.localiser;
            obj.insert("localiser".into(), json!({"kind": l.kind, "backend": l.backend, "sweeps": l.sweeps, "matched": l.matched, "divergences": l.divergences, "ms_per_scan": {"median": l.ms_quantile(0.5), "p99": l.ms_quantile(0.99)}}));
            if let Some(p) = perception_summary {
                obj.insert("perception".into(), p);
            }
            if let Some(serde_json::Value::Object(m)) = mission_json {
                obj.extend(m);
            }
        }
        super::emit_report(&value, args.out.as_deref(), args.json)?;
        if let Some(j) = &args.out {
            eprintln!("  report            {}", j.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `sim --serve`: the world at real-time pace for an outside robot computer.
fn serve(args: &Args, scn: &Scenario, robot_toml: &std::path::Path) -> anyhow::Result<ExitCode> {
    let endpoints = ServeEndpoints::default();
    let cameras: Vec<String> = RobotConfig::default().cameras.iter().map(|c| c.name.clone()).collect();
    let faults = match &args.faults {
        Some(spec) => parse_faults(spec, &cameras)?,
        None => Vec::new(),
    };
    let mut sim = Sim::serve(scn, faults, &endpoints)?;
    let mut cfg = robot_config_for(scn, args.robot.as_deref())?;
    let served = RobotConfig::for_served_sim(&endpoints);
    (cfg.cameras, cfg.lidar, cfg.laikago.local, cfg.laikago.robot) = (served.cameras, served.lidar, served.laikago.local, served.laikago.robot);
    std::fs::write(robot_toml, toml::to_string_pretty(&cfg)?).map_err(|e| anyhow::anyhow!("{}: {e}", robot_toml.display()))?;
    eprintln!("sheepdog sim --serve: Laikago on {}, RS-16 to {} / {}, cameras to {}; robot config in {}", endpoints.laikago, endpoints.msop_to, endpoints.difop_to, endpoints.cameras_to.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" "), robot_toml.display());
    let speed = args.speed.unwrap_or(1.0);
    // The world starts with the robot computer's first command, as
    // `sheepdog sim` starts its world with its loop.
    let waiting = Instant::now();
    while !sim.client_heard()? {
        anyhow::ensure!(waiting.elapsed().as_secs() < 120, "sim --serve: no robot computer sent a command to {} within 120 s", endpoints.laikago);
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let wall0 = Instant::now();
    let idle = sheepdog_robot_io::types::VelocityCommand::default();
    let mut trajectory = Trajectory::default();
    while sim.truth().time_s + 1e-9 < scn.duration_s {
        sim.step(scn.step_s, &idle)?;
        let truth = sim.truth();
        trajectory.sample(truth.time_s, truth.pose_world);
        pace(Some(speed), truth.time_s, wall0);
    }
    if let Some(path) = &args.trajectory {
        trajectory.write(path)?;
    }
    let report = sim.report(wall0.elapsed().as_secs_f64());
    eprintln!("sheepdog sim --serve: {:.0} s, {} commands received, {} collisions, robot walked {:.1} m", report.sim_seconds, report.commands_sent, report.collisions, report.robot_distance_m);
    super::emit_report(&report, args.out.as_deref(), args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// Sleeps so that simulated time runs at `speed` times the wall clock.
pub fn pace(speed: Option<f64>, sim_t: f64, wall0: Instant) {
    if let Some(x) = speed {
        let ahead = sim_t / x - wall0.elapsed().as_secs_f64();
        if ahead > 0.0 {
            std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
        }
    }
}

fn print_summary(report: &sheepdog_robot_io::sim::SimReport, lr: &sheepdog_mission::LoopReport, perception: Option<&serde_json::Value>, faults: &[sheepdog_mission::fault_score::FaultOutcome]) {
    eprintln!("sheepdog sim: seed {}, {:.0} s simulated in {:.1} s ({:.1}x real time)", report.seed, report.sim_seconds, report.wall_seconds, report.realtime_factor);
    eprintln!("  pedestrians       {:>10}", report.pedestrians);
    eprintln!("  robot distance    {:>10.1} m ({})", report.robot_distance_m, lr.mission_state);
    eprintln!("  lidar             {:>10} sweeps, {} points, {} packets", report.lidar_sweeps, report.lidar_points, report.lidar_packets);
    eprintln!("  cameras           {:>10} frames, {} person boxes", report.camera_frames, report.person_boxes);
    eprintln!("  link              {:>10} commands sent, {} states received", report.commands_sent, report.states_received);
    eprintln!("  collisions        {:>10} robot-pedestrian contacts", report.collisions);
    eprintln!("  dropped packets   {:>10}", report.dropped_packets);
    let by_reason: Vec<String> = lr.safety.interventions_by_reason.iter().map(|(k, v)| format!("{k} {v}")).collect();
    eprintln!("  voice cues        {:>10} (crowds within 5 m)", lr.cues.len());
    super::sim_no_robot::print_crowds(&report.crowds);
    eprintln!("  safety            {:>10} stops, {} slowdowns ({})", lr.safety.stops, lr.safety.slowdowns, by_reason.join(", "));
    for f in faults {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0} ms"));
        eprintln!(
            "  fault {:<11} @{:.0}+{:.0} s: detected after {}, stopped {} later (standing {}), resumed {} after it cleared",
            f.kind,
            f.start_s,
            f.duration_s,
            ms(f.detected_after_ms),
            ms(f.stopped_after_ms),
            ms(f.halted_after_ms),
            ms(f.resumed_after_ms)
        );
    }
    if let Some(p) = perception {
        let t = &p["timings_ms_per_cycle"];
        eprintln!(
            "  perception        {:>10} cycles, {:.2} ms each (projection {:.2} ms), up to {} people and {} crowds at once, {} crowds seen",
            p["cycles"],
            t["total_ms"].as_f64().unwrap_or(f64::NAN),
            t["project_ms"].as_f64().unwrap_or(f64::NAN),
            p["most_people_in_graph"],
            p["most_crowds"],
            p["crowds_seen"]
        );
    }
}

fn progress_bar(steps: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(steps);
    b.set_style(indicatif::ProgressStyle::with_template("sim {bar:40} {percent}% {elapsed_precise} eta {eta}").unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
    b
}
