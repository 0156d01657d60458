//! `sheepdog replay FILE.mcap --out NEW.mcap`: a recording through the one
//! control loop. robot-io's `ReplayRobot` stands in for the robot (the
//! recorded packets through the RS-16 driver, the recorded frames, the
//! recorded odometry as the localiser's prior); the loop is assembled as
//! `sim` assembles it and runs unchanged; what it computed is recorded with
//! the simulator's channels and summed up against the recorded truth.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, PerceptionStage, RobotConfig};
use sheepdog_perception::perception::PerceptionConfig;
use sheepdog_robot_io::capture::{RecordOptions, RunRecorder};
use sheepdog_robot_io::mcap::fox::CloudOptions;
use sheepdog_robot_io::replay::ReplayRobot;
use sheepdog_robot_io::robot::Robot;

use super::replay::LoopArgs;
use super::run_outputs::RunOutputs;
use super::sim_perception::sim_config;

/// Localisation against the recorded truth, step by step.
#[derive(Default)]
struct PoseErrors {
    sum: f64,
    max: f64,
    n: u64,
}

impl PoseErrors {
    fn add(&mut self, e: f64) {
        self.sum += e;
        self.max = self.max.max(e);
        self.n += 1;
    }
}

/// The perception stage for the recording's rig: a simulator's box cameras
/// need no detector (the simulator's perception settings); real pictures
/// get the detector and re-id network of `nets`.
fn perception_of(args: &LoopArgs, robot: &ReplayRobot<std::io::BufReader<std::fs::File>>, cfg: &RobotConfig, robot_from_lidar: nalgebra::Isometry3<f64>) -> anyhow::Result<Option<PerceptionStage>> {
    if args.perception_range == 0.0 {
        return Ok(None);
    }
    let device = Device::new(BackendKind::resolve(args.nets.backend.as_deref())?)?;
    eprintln!("perception: adapter {} (backend {})", device.adapter_name(), device.backend_name());
    let rig = robot.rig();
    let (pcfg, detector, embedder) = if robot.box_cameras() {
        let mut pcfg = sim_config(args.perception_range);
        pcfg.graph = cfg.social.clone();
        (pcfg, None, None)
    } else {
        eprintln!("perception: camera pictures recorded");
        let (detector, embedder) = args.nets.files.load(&device)?;
        let pcfg = PerceptionConfig { graph: cfg.social.clone(), working_range_m: args.perception_range, ..PerceptionConfig::default() };
        (pcfg, Some(detector), Some(embedder))
    };
    Ok(Some(PerceptionStage::new(&device, rig, robot_from_lidar, detector, embedder, pcfg)?))
}

pub fn run(file: &Path, args: &LoopArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.perception_range.is_finite() && args.perception_range >= 0.0, "--perception-range must be a non-negative number of metres");
    anyhow::ensure!(args.cloud_voxel.is_finite() && args.cloud_voxel >= 0.0, "--cloud-voxel must be a non-negative number of metres");
    anyhow::ensure!(args.step <= 0.1, "--step must be at most 0.1 s");
    for out in [&args.out, &args.trajectory].into_iter().flatten() {
        super::ensure_parent(out)?;
    }
    let mut cfg = match &args.robot {
        Some(p) => RobotConfig::load(p)?,
        None => RobotConfig::default(),
    };
    let mut robot = ReplayRobot::open(file, args.step, &cfg.camera_rig())?;
    if let Some(p) = robot.initial_pose() {
        cfg.start_pose = p;
    }
    let rig = robot.rig().to_vec();
    let robot_from_lidar = robot.robot_from_lidar().unwrap_or_else(|| cfg.robot_from_lidar());
    eprintln!(
        "{}: {} cameras ({}), start pose ({:.2}, {:.2}, {:.3} rad)",
        file.display(),
        rig.len(),
        if robot.box_cameras() { "the simulator's box cameras" } else { "pictures" },
        cfg.start_pose.x,
        cfg.start_pose.y,
        cfg.start_pose.yaw
    );
    let cloud = if args.cloud_voxel > 0.0 { CloudOptions { voxel_m: args.cloud_voxel, ..Default::default() } } else { CloudOptions::full() };
    let recorder = RunRecorder::with_options(args.out.as_deref(), None, RecordOptions { cloud_every: 1, raw_packets: args.raw_packets, cloud })?;
    // No live view or ROS 2 topics for a replay: its outputs are the new recording and the JSON lines.
    let no_ros2 = super::ros2::Ros2Args { ros2: None, ros2_domain: 0, ros2_teleop: false };
    let mut outputs = RunOutputs::new(recorder, robot_from_lidar, &rig, None, args.social.as_deref(), &no_ros2)?;
    let perception = perception_of(args, &robot, &cfg, robot_from_lidar)?;
    // The mission and planners run as live; their commands go nowhere.
    let patrol = WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps);
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(patrol), perception);
    parts.robot_from_lidar = robot_from_lidar;
    let mut control = ControlLoop::new(parts);

    let wall0 = Instant::now();
    let t0 = robot.time_s();
    let mut errors = PoseErrors::default();
    let (mut cycles, mut people, mut most_people, mut crowds) = (0u64, 0u64, 0usize, 0u64);
    let mut trajectory = super::sim::Trajectory::default();
    drive(&mut robot, &mut control, |robot, control, obs, out| {
        let truth = robot.truth();
        let est = out.pose.pose_world_from_robot;
        trajectory.sample_with_truth(obs.time_s - t0, est, truth.map(|t| t.0));
        if let Some((p, _)) = truth {
            errors.add((est.x - p.x).hypot(est.y - p.y));
        }
        if let Some(c) = &out.cycle {
            cycles += 1;
            people += c.graph.people.len() as u64;
            most_people = most_people.max(c.graph.people.len());
            crowds += c.crowds.len() as u64;
        }
        outputs.step(control, obs, out, truth);
        super::sim::pace(args.speed, obs.time_s - t0, wall0);
        !robot.finished()
    })?;
    let wall = wall0.elapsed().as_secs_f64();
    outputs.recorder.log(robot.time_s(), &format!("replayed {}: {} perception cycles", file.display(), cycles));
    outputs.finish(robot.time_s() - t0)?;
    if let Some(path) = &args.trajectory {
        trajectory.write(path)?;
    }
    let st = &robot.stats;
    let report = control.report();
    eprintln!(
        "replayed {:.1} s of recording in {wall:.1} s through the control loop: {} steps, {} sweeps from {} packets, {} frames, {} recorded states; {} commands kept ({} asking for motion), {} voice cues",
        robot.time_s() - t0,
        st.steps,
        st.sweeps,
        st.packets,
        st.frames,
        st.states,
        st.commands,
        st.moving_commands,
        st.cues
    );
    eprintln!(
        "perception: {} cycles, {:.1} people per cycle (at most {most_people}), {:.2} crowds per cycle; safety {} stops; mission {}",
        cycles,
        people as f64 / cycles.max(1) as f64,
        crowds as f64 / cycles.max(1) as f64,
        report.safety.stops,
        report.mission_state
    );
    if errors.n > 0 {
        eprintln!("localisation against the recorded truth: mean {:.3} m, max {:.3} m over {} steps", errors.sum / errors.n as f64, errors.max, errors.n);
    }
    if st.bad_images > 0 {
        eprintln!("note: {} recorded images did not decode (skipped)", st.bad_images);
    }
    if let Some(out) = &args.out {
        eprintln!("wrote {}", out.display());
    }
    for d in robot.damaged() {
        eprintln!("damaged: {d}");
    }
    if !robot.recording_finished() {
        eprintln!("incomplete: the recording has no footer (its writer was killed?); read up to its last complete chunk");
    }
    Ok(if robot.damaged().is_empty() && robot.recording_finished() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
