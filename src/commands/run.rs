//! `sheepdog run`: the control loop on the real robot's interfaces, with
//! the addresses of `robot.toml`: the Laikago link, the RS-16 on UDP, the
//! cameras. Refuses to start, naming what is silent, when a sensor or the
//! link does not answer within the configured timeout. Stops cleanly on
//! SIGINT / SIGTERM or when the stop file appears: zero velocity, then exit.
//! The live RS-16's sweeps (its UDP packets through the driver) drive the
//! perception, one cycle per sweep; cameras that give pictures (image
//! folders, videos, V4L2) go through the detector and re-id network, box
//! cameras (`sim --serve`) give their boxes.
//! Optionally serves the Foxglove live view and the ROS 2 topics, as `sim`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use serde_json::json;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, PerceptionStage, RobotConfig};
use sheepdog_perception::perception::PerceptionConfig;
use sheepdog_robot_io::capture::{RecordOptions, RunRecorder};
use sheepdog_robot_io::real::RealRobot;
use sheepdog_robot_io::robot::Robot;
use sheepdog_safety::OperatorStop;

#[derive(clap::Args)]
pub struct Args {
    /// The robot configuration (addresses, rig, limits); see `sheepdog config --print-defaults`.
    #[arg(long)]
    pub robot: PathBuf,
    /// Stop after this many seconds (default: until SIGINT or the stop file).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Stop when this file appears.
    #[arg(long)]
    pub stop_file: Option<PathBuf>,
    /// The loop's period, seconds.
    #[arg(long, default_value_t = 0.01)]
    pub step: f64,
    /// People within this range enter the social graph, metres; 0 turns the perception off.
    #[arg(long, default_value_t = 10.0)]
    pub perception_range: f64,
    /// The perception's backend and, for cameras that give pictures, its detector and re-id network.
    #[command(flatten)]
    pub nets: super::PerceptionModels,
    /// Print the JSON report on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the JSON report here (parent folders created).
    #[arg(long, short, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// Write the loop's pose estimate (t, x, y, yaw every 0.1 s) as CSV.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Serve a live view (Foxglove's WebSocket protocol: point clouds,
    /// images, boxes, the social scene, frames) on ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<std::net::SocketAddr>,
    #[command(flatten)]
    pub ros2: super::ros2::Ros2Args,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = RobotConfig::load(&args.robot)?;
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be a positive number of seconds");
    }
    anyhow::ensure!(args.perception_range.is_finite() && args.perception_range >= 0.0, "--perception-range must be a non-negative number of metres");
    let setup = cfg.real_robot_setup(args.step).map_err(|e| anyhow::anyhow!("{}: {e}", args.robot.display()))?;
    let operator = OperatorStop::install(args.stop_file.clone())?;
    let mut robot = RealRobot::open(&setup)?;
    robot.wait_ready(Duration::from_secs_f64(cfg.startup_timeout_s))?;
    eprintln!("sheepdog run: link, LiDAR and {} cameras answering", cfg.cameras.len());
    let rig = robot.cameras().to_vec();
    let perception = if args.perception_range > 0.0 {
        let device = Device::new(BackendKind::resolve(args.nets.backend.as_deref())?)?;
        eprintln!("perception: adapter {} (backend {})", device.adapter_name(), device.backend_name());
        let pcfg = PerceptionConfig { graph: cfg.social.clone(), working_range_m: args.perception_range, ..PerceptionConfig::default() };
        // Pictures need the networks; a rig of box cameras does without them.
        let (detector, embedder) = args.nets.files.load_if(setup.cameras.iter().any(|(_, s)| s.gives_pictures()), &device)?;
        Some(PerceptionStage::new(&device, &rig, cfg.robot_from_lidar(), detector, embedder, pcfg)?)
    } else {
        None
    };
    let patrol = WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps);
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(patrol), perception);
    parts.operator_stop = Some(Box::new(move || operator.requested()));
    let recorder = RunRecorder::with_options(None, None, RecordOptions::default())?;
    let mut outputs = super::run_outputs::RunOutputs::new(recorder, cfg.robot_from_lidar(), &rig, args.live, None, &args.ros2)?;
    parts.teleop = outputs.teleop();
    let mut control = ControlLoop::new(parts);
    let t0 = robot.time_s();
    let mut trajectory = super::sim::Trajectory::default();
    drive(&mut robot, &mut control, |robot, control, obs, out| {
        // The robot clock starts with the first command, as a served world does.
        trajectory.sample(obs.time_s, out.pose.pose_world_from_robot);
        outputs.step(control, obs, out, None);
        args.duration.is_none_or(|d| robot.time_s() - t0 < d)
    })?;
    let report = control.report();
    outputs.finish(robot.time_s() - t0)?;
    let stats = robot.link_stats();
    eprintln!(
        "sheepdog run: {:.1} s, {} steps, {} perception cycles; {} commands sent, {} states received, {} packets dropped; safety {} stops, {} slowdowns; {}",
        robot.time_s() - t0,
        report.steps,
        report.perception_cycles,
        stats.commands_sent,
        stats.states_received,
        stats.dropped_packets,
        report.safety.stops,
        report.safety.slowdowns,
        report.mission_state
    );
    if let Some(path) = &args.trajectory {
        trajectory.write(path)?;
    }
    if args.out.is_some() || args.json {
        let value = json!({ "seconds": robot.time_s() - t0, "link": stats, "loop": report });
        super::emit_report(&value, args.out.as_deref(), args.json)?;
    }
    Ok(ExitCode::SUCCESS)
}
