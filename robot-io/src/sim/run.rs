//! A simulated run: the world steps at a fixed 10 ms; the robot patrols
//! waypoints through the real Laikago link, the simulated RS-16's MSOP
//! packets go over loopback UDP into the real decoder, the cameras give
//! truth boxes. Deterministic for a seed: one thread, sockets drained after
//! every step, all randomness from one seeded ChaCha stream.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::camera::{self, SimCameraConfig};
use super::lidar::{SimLidar, SimLidarConfig};
use super::peds::{Crowd, CrowdConfig, PED_RADIUS_M};
use super::robot::{SimLaikago, SimRobotConfig};
use super::world::{World, WorldSpec};
use crate::error::{Result, RobotIoError};
use crate::laikago::{LaikagoLink, LinkConfig};
use crate::packets::DropCounter;
use crate::rs16::{DifopPacket, Rs16Decoder, PACKET_LEN};
use crate::types::{default_camera_rig, CameraFrame, LidarSweep, Pose2, RobotMode, RobotState, VelocityCommand};

/// Everything a run needs; every field has a default, so the built-in
/// scenario needs no file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Scenario {
    pub seed: u64,
    pub duration_s: f64,
    pub step_s: f64,
    /// A scene file to load instead of the built-in campus.
    pub world_file: Option<PathBuf>,
    pub world: WorldSpec,
    pub crowd: CrowdConfig,
    pub lidar: SimLidarConfig,
    pub camera: SimCameraConfig,
    pub robot: SimRobotConfig,
    pub link: LinkConfig,
    /// Patrol cruise speed, m/s.
    pub patrol_speed_mps: f64,
    /// Start pose of the robot.
    pub start: Pose2,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            seed: 1,
            duration_s: 600.0,
            step_s: 0.01,
            world_file: None,
            world: WorldSpec::default(),
            crowd: CrowdConfig::default(),
            lidar: SimLidarConfig::default(),
            camera: SimCameraConfig::default(),
            robot: SimRobotConfig::default(),
            link: LinkConfig::default(),
            patrol_speed_mps: 0.6,
            start: Pose2 { x: 0.0, y: -2.0, yaw: std::f64::consts::FRAC_PI_2 },
        }
    }
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotIoError::file(path, e))?;
        let mut s: Scenario = toml::from_str(&text).map_err(|source| RobotIoError::Toml { path: path.to_path_buf(), source })?;
        if let Some(wf) = &s.world_file {
            let wf = if wf.is_relative() { path.parent().unwrap_or(Path::new(".")).join(wf) } else { wf.clone() };
            s.world = WorldSpec::load(&wf)?;
        }
        s.validate().map_err(|w| RobotIoError::malformed(path, w))?;
        Ok(s)
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.step_s > 0.0 && self.step_s <= 0.1) {
            return Err(format!("step_s {} must be in (0, 0.1]", self.step_s));
        }
        if !(self.duration_s >= 0.0 && self.duration_s.is_finite()) {
            return Err("duration_s must be finite and non-negative".into());
        }
        if self.world.patrol.is_empty() {
            return Err("the world needs at least one patrol waypoint".into());
        }
        if self.world.path_points.is_empty() {
            return Err("the world needs at least one path point (pedestrian goals)".into());
        }
        if !(self.camera.rate_hz > 0.0 && self.camera.rate_hz.is_finite()) {
            return Err(format!("camera.rate_hz {} must be positive", self.camera.rate_hz));
        }
        Ok(())
    }
}

/// What a run emits along the way (for recording).
#[derive(Clone, Copy)]
pub enum SimEvent<'a> {
    /// A UDP payload as it went over loopback (port 6699/7788/8007/8080).
    Packet { t: f64, port: u16, bytes: &'a [u8] },
    Sweep { t: f64, sweep: &'a LidarSweep, pose_world: Pose2 },
    Camera { t: f64, frame: &'a CameraFrame },
    State { t: f64, state: &'a RobotState, pose_world: Pose2, pedestrians: &'a [[f64; 2]] },
}

#[derive(Default)]
pub struct RunOptions<'a> {
    /// Pace to this multiple of real time (None: as fast as possible).
    pub speed: Option<f64>,
    /// Write the bird's-eye PNG here.
    pub png: Option<PathBuf>,
    pub observer: Option<&'a mut dyn FnMut(SimEvent<'_>)>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// The run's summary (the JSON report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimReport {
    pub seed: u64,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub pedestrians: usize,
    pub robot_distance_m: f64,
    pub waypoints_reached: u64,
    pub lidar_sweeps: u64,
    pub lidar_points: u64,
    pub lidar_packets: u64,
    pub camera_frames: u64,
    pub person_boxes: u64,
    pub collisions: u64,
    pub obstacle_contacts: u64,
    pub dropped_packets: u64,
    pub commands_sent: u64,
    pub states_received: u64,
    pub png: Option<String>,
}

/// Waypoint patrol with a crude safety stop: turn toward the next waypoint,
/// drive when roughly facing it, stop if someone stands close in front.
fn patrol_command(pose: Pose2, target: [f64; 2], speed: f64, peds: &[[f64; 2]], t: f64) -> VelocityCommand {
    let (dx, dy) = (target[0] - pose.x, target[1] - pose.y);
    let bearing = dy.atan2(dx);
    let err = (bearing - pose.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let mut forward = if err.abs() < 0.8 { speed * err.cos() } else { 0.0 };
    let (s, c) = pose.yaw.sin_cos();
    for p in peds {
        let (px, py) = (p[0] - pose.x, p[1] - pose.y);
        let ahead = c * px + s * py;
        let lateral = -s * px + c * py;
        if ahead > 0.0 && ahead < 1.5 && lateral.abs() < 0.7 {
            forward = 0.0;
        }
    }
    VelocityCommand { stamp: t, forward, side: 0.0, yaw_rate: 1.5 * err, mode: RobotMode::Walk, body_height: 0.0 }
}

/// Runs a scenario to its end.
pub fn run(scn: &Scenario, mut opts: RunOptions<'_>) -> Result<SimReport> {
    scn.validate().map_err(RobotIoError::Config)?;
    let wall0 = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(scn.seed);
    let world = World::new(scn.world.clone());
    let mut crowd = Crowd::new(scn.crowd.clone(), &world, &mut rng)?;
    let rig = default_camera_rig();

    // Robot link <-> simulated Laikago on loopback.
    let mut robot = SimLaikago::bind(scn.robot, scn.start)?;
    let mut link = LaikagoLink::bind("127.0.0.1:0".parse().map_err(|_| RobotIoError::Config("loopback".into()))?, robot.local_addr()?, scn.link)?;
    // LiDAR: the simulated sensor sends to the driver's socket.
    let lidar_rx = UdpSocket::bind("127.0.0.1:0")?;
    lidar_rx.set_nonblocking(true)?;
    // A large receive buffer is not settable portably from std; draining
    // after every 10 ms step keeps the queue at a few packets.
    let lidar_tx = UdpSocket::bind("127.0.0.1:0")?;
    let lidar_addr = lidar_rx.local_addr()?;
    let mut sim_lidar = SimLidar::new(scn.lidar);
    let mut decoder = Rs16Decoder::default();
    let mut lidar_drops = DropCounter::new("rs16");
    let mut expected_index: Option<u32> = None;

    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let ped_every = ((0.04 / scn.step_s).round() as u64).max(1);
    let cam_every = ((1.0 / scn.camera.rate_hz.max(0.1) / scn.step_s).round() as u64).max(1);
    let mut report = SimReport {
        seed: scn.seed,
        sim_seconds: 0.0,
        wall_seconds: 0.0,
        realtime_factor: 0.0,
        pedestrians: crowd.peds.len(),
        robot_distance_m: 0.0,
        waypoints_reached: 0,
        lidar_sweeps: 0,
        lidar_points: 0,
        lidar_packets: 0,
        camera_frames: 0,
        person_boxes: 0,
        collisions: 0,
        obstacle_contacts: 0,
        dropped_packets: 0,
        commands_sent: 0,
        states_received: 0,
        png: None,
    };
    let mut packets: Vec<[u8; PACKET_LEN]> = Vec::new();
    let mut sweeps = Vec::new();
    let mut buf = vec![0u8; 2048];
    let mut wp = 0usize;
    let mut in_contact = vec![false; crowd.peds.len()];
    let mut robot_path = vec![[scn.start.x, scn.start.y]];
    let mut ped_paths: Vec<Vec<[f64; 2]>> = vec![Vec::new(); crowd.peds.len()];
    let mut last_pose = scn.start;
    let mut ped_pos: Vec<[f64; 2]> = Vec::new();
    let bar = if opts.progress { Some(progress_bar(steps)) } else { None };

    for k in 1..=steps {
        let t = k as f64 * scn.step_s;
        if k % ped_every == 0 {
            crowd.step(t, scn.step_s * ped_every as f64, &world, ([robot.pose_world.x, robot.pose_world.y], robot.config.radius_m), &mut rng);
        }
        ped_pos.clear();
        ped_pos.extend(crowd.peds.iter().filter(|p| p.active).map(|p| p.pos));

        robot.step(t, scn.step_s, &world)?;
        link.receive(t)?;
        // Planner side: world pose from odometry and the known start pose.
        let pose = match &link.last_state {
            Some(s) => {
                let o = s.pose_odom_from_robot;
                let (sn, cs) = scn.start.yaw.sin_cos();
                Pose2 { x: scn.start.x + cs * o.x - sn * o.y, y: scn.start.y + sn * o.x + cs * o.y, yaw: scn.start.yaw + o.yaw }
            }
            None => scn.start,
        };
        let target = scn.world.patrol[wp % scn.world.patrol.len()];
        if (target[0] - pose.x).hypot(target[1] - pose.y) < 1.0 {
            wp += 1;
            report.waypoints_reached += 1;
        }
        let target = scn.world.patrol[wp % scn.world.patrol.len()];
        link.command(patrol_command(pose, target, scn.patrol_speed_mps, &ped_pos, t), t);
        link.tick(t)?;

        // LiDAR: fire, send over loopback, decode what arrives.
        packets.clear();
        sim_lidar.emit(t, robot.pose_world, &world, &crowd.peds, &mut rng, &mut packets);
        let difop_due = k == 1 || (k as f64 * scn.step_s).fract() < scn.step_s * 0.5;
        if difop_due {
            let d = sim_lidar.difop(t);
            lidar_tx.send_to(&d, lidar_addr)?;
        }
        for p in &packets {
            lidar_tx.send_to(p, lidar_addr)?;
        }
        report.lidar_packets += packets.len() as u64;
        loop {
            match lidar_rx.recv_from(&mut buf) {
                Ok((n, _)) => {
                    let bytes = &buf[..n];
                    if let Some(obs) = opts.observer.as_mut() {
                        let port = if bytes.starts_with(&crate::rs16::DIFOP_MAGIC) { crate::rs16::DIFOP_PORT } else { crate::rs16::MSOP_PORT };
                        obs(SimEvent::Packet { t, port, bytes });
                    }
                    if bytes.starts_with(&crate::rs16::DIFOP_MAGIC) {
                        match DifopPacket::decode(bytes) {
                            Ok(d) => decoder.apply_difop(&d),
                            Err(e) => lidar_drops.record(&e),
                        }
                        continue;
                    }
                    if n >= PACKET_LEN {
                        let idx = u32::from_be_bytes([bytes[1242], bytes[1243], bytes[1244], bytes[1245]]);
                        if let Some(e) = expected_index {
                            // A gap in the packet index is a packet lost on the wire.
                            report.dropped_packets += idx.wrapping_sub(e) as u64 % 1_000_000;
                        }
                        expected_index = Some(idx.wrapping_add(1));
                    }
                    if let Err(e) = decoder.push_packet(bytes, &mut sweeps) {
                        lidar_drops.record(&e);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e.into()),
            }
        }
        for s in sweeps.drain(..) {
            report.lidar_sweeps += 1;
            report.lidar_points += s.points.len() as u64;
            if let Some(obs) = opts.observer.as_mut() {
                obs(SimEvent::Sweep { t, sweep: &s, pose_world: robot.pose_world });
            }
        }

        if k % cam_every == 0 {
            let frames = camera::render(&scn.camera, t, robot.pose_world, &rig, &world, &crowd.peds, &mut rng);
            for f in &frames {
                report.camera_frames += 1;
                report.person_boxes += f.truth_boxes.len() as u64;
                if let Some(obs) = opts.observer.as_mut() {
                    obs(SimEvent::Camera { t, frame: f });
                }
            }
        }

        // Robot-pedestrian contacts, counted once per approach.
        for (i, p) in crowd.peds.iter().enumerate() {
            let d = (p.pos[0] - robot.pose_world.x).hypot(p.pos[1] - robot.pose_world.y);
            let touching = p.active && d < PED_RADIUS_M + robot.config.radius_m;
            if touching && !in_contact[i] {
                report.collisions += 1;
            }
            in_contact[i] = touching;
        }
        let rp = robot.pose_world;
        report.robot_distance_m += (rp.x - last_pose.x).hypot(rp.y - last_pose.y);
        last_pose = rp;
        if k % 50 == 0 {
            robot_path.push([rp.x, rp.y]);
            for (i, p) in crowd.peds.iter().enumerate() {
                if p.active {
                    ped_paths[i].push(p.pos);
                }
            }
            if let (Some(obs), Some(st)) = (opts.observer.as_mut(), link.last_state.as_ref()) {
                obs(SimEvent::State { t, state: st, pose_world: rp, pedestrians: &ped_pos });
            }
        }
        if let Some(b) = &bar {
            if k % 100 == 0 {
                b.set_position(k);
            }
        }
        if let Some(x) = opts.speed {
            if x > 0.0 {
                let ahead = t / x - wall0.elapsed().as_secs_f64();
                if ahead > 0.0 {
                    std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
                }
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    report.sim_seconds = steps as f64 * scn.step_s;
    report.dropped_packets += lidar_drops.total() + link.drops.total() + robot.drops.total();
    report.commands_sent = link.sent;
    report.states_received = link.received;
    report.obstacle_contacts = robot.obstacle_contacts;
    if let Some(png) = &opts.png {
        super::render::birds_eye(&world, &robot_path, &ped_paths, &crowd.peds, png)?;
        report.png = Some(png.display().to_string());
    }
    report.wall_seconds = wall0.elapsed().as_secs_f64();
    report.realtime_factor = report.sim_seconds / report.wall_seconds.max(1e-9);
    Ok(report)
}

fn progress_bar(steps: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(steps);
    b.set_style(indicatif::ProgressStyle::with_template("sim {bar:40} {percent}% {elapsed_precise} eta {eta}").unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
    b
}
