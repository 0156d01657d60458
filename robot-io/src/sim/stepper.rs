//! The simulator as a stepped world: `Sim::step(dt, &command)` advances the
//! world, the pedestrians and the sensors and returns what the robot
//! computer received. The command goes through the real Laikago link to a
//! simulated Laikago on loopback; the simulated RS-16's MSOP/DIFOP packets
//! go over loopback UDP into the real driver; the cameras give truth boxes.
//! Nothing here decides where the robot goes: the caller's command does.
//! Deterministic for a seed: one thread, sockets drained after every step,
//! the sensors' randomness from one seeded ChaCha stream, the pedestrians'
//! from another (so sensor noise never changes what people do) and the
//! faults' from a third (so a fault changes nothing but what it injects).

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::camera;
use super::crowd_truth::CrowdTruthReport;
use super::faults::{active_at, ActiveFaults, Fault};
use super::lidar::SimLidar;
use super::peds::{Group, Pedestrian};
use super::population::Population;
use super::robot::SimLaikago;
use super::scenario::Scenario;
use super::sprites::PersonSprites;
use super::world::World;
use crate::error::{Result, RobotIoError};
use crate::laikago::LaikagoLink;
use crate::lidar_rx::LidarReceiver;
use crate::robot::{LinkStats, Observations, Robot, VoiceCue, VoiceState};
use crate::rs16::PACKET_LEN;
use crate::types::{default_camera_rig, CameraInfo, Pose2, VelocityCommand};

/// The bird's-eye picture samples the paths this often, seconds.
const PATH_SAMPLE_S: f64 = 0.5;

/// The run's summary (the JSON report of `sheepdog sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimReport {
    pub seed: u64,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub pedestrians: usize,
    pub robot_distance_m: f64,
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
    /// Closest the robot's body came to a pedestrian's, metres (surface to surface).
    pub min_pedestrian_clearance_m: Option<f64>,
    /// Every contact: when, who, and how fast each was moving.
    pub contacts: Vec<Contact>,
    pub png: Option<String>,
    /// False for a run of the crowd alone (`sheepdog sim --no-robot`).
    #[serde(default = "yes")]
    pub robot_in_world: bool,
    /// The crowding from the simulator's truth: episodes and violation person-seconds.
    #[serde(default)]
    pub crowds: CrowdTruthReport,
}

fn yes() -> bool {
    true
}

impl SimReport {
    /// An empty report for `pedestrians` people at the start of a run.
    pub fn empty(seed: u64, pedestrians: usize, robot_in_world: bool) -> Self {
        Self {
            seed,
            sim_seconds: 0.0,
            wall_seconds: 0.0,
            realtime_factor: 0.0,
            pedestrians,
            robot_distance_m: 0.0,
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
            min_pedestrian_clearance_m: None,
            contacts: Vec::new(),
            png: None,
            robot_in_world,
            crowds: CrowdTruthReport::default(),
        }
    }
}

/// A robot-pedestrian contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    pub t_s: f64,
    pub pedestrian: u32,
    pub robot_speed_mps: f64,
    pub pedestrian_speed_mps: f64,
    /// The robot's velocity toward the pedestrian (positive: closing in).
    pub robot_closing_mps: f64,
}

/// What the simulator knows and the robot does not: for evaluation only.
pub struct Truth<'a> {
    pub time_s: f64,
    pub pose_world: Pose2,
    /// The body's velocity: forward, side (m/s), yaw rate (rad/s).
    pub velocity: [f64; 3],
    /// The command the body is executing now (after the link and latency).
    pub executing: VelocityCommand,
    pub pedestrians: &'a [Pedestrian],
    /// The groups: members, phase, meeting point, standing since, cue answer.
    pub groups: &'a [Group],
    pub faults: &'a ActiveFaults,
}

/// The robot computer's end of the wires inside an ordinary run: the real
/// link and the real driver. Absent when the simulator serves an outside
/// robot computer.
struct RobotComputer {
    link: LaikagoLink,
    lidar: LidarReceiver,
}

/// Where a served simulator listens and sends (`sheepdog sim --serve`).
#[derive(Debug, Clone, PartialEq)]
pub struct ServeEndpoints {
    /// The simulated Laikago's controller listens here for HighCmd.
    pub laikago: SocketAddr,
    /// The simulated RS-16 sends MSOP and DIFOP here.
    pub msop_to: SocketAddr,
    pub difop_to: SocketAddr,
    /// Each camera's box frames go here (camera id order).
    pub cameras_to: Vec<SocketAddr>,
}

impl Default for ServeEndpoints {
    fn default() -> Self {
        let lo = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
        Self { laikago: lo(8007), msop_to: lo(6699), difop_to: lo(7788), cameras_to: (0..4).map(|i| lo(7600 + i)).collect() }
    }
}

pub struct Sim {
    pub scenario: Scenario,
    rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    world: World,
    people: Population,
    rig: Vec<CameraInfo>,
    /// The people the cameras draw, when they draw pictures.
    sprites: Option<std::sync::Arc<PersonSprites>>,
    faults: Vec<Fault>,
    active_faults: ActiveFaults,
    laikago: SimLaikago,
    computer: Option<RobotComputer>,
    /// Where the simulated RS-16's MSOP and DIFOP packets go.
    msop_to: SocketAddr,
    difop_to: SocketAddr,
    /// Served cameras send box frames here; otherwise frames go straight
    /// into the observations.
    cameras_to: Option<Vec<SocketAddr>>,
    lidar_tx: UdpSocket,
    sim_lidar: SimLidar,
    base_range_noise_m: f64,
    t: f64,
    next_cam_t: f64,
    next_difop_t: f64,
    next_path_t: f64,
    packets: Vec<[u8; PACKET_LEN]>,
    /// The simulated speaker plays until then.
    voice_busy_until: f64,
    in_contact: Vec<bool>,
    robot_path: Vec<[f64; 2]>,
    ped_paths: Vec<Vec<[f64; 2]>>,
    report: SimReport,
}

impl Sim {
    pub fn new(scn: &Scenario) -> Result<Self> {
        Self::with_faults(scn, Vec::new())
    }

    pub fn with_faults(scn: &Scenario, faults: Vec<Fault>) -> Result<Self> {
        let loopback = SocketAddr::from(([127, 0, 0, 1], 0));
        let mut laikago = SimLaikago::bind(scn.robot, scn.start)?;
        let link = LaikagoLink::bind(loopback, laikago.local_addr()?, scn.link)?;
        laikago.set_client(link.local_addr()?);
        let lidar_tx = UdpSocket::bind(loopback)?;
        let lidar = LidarReceiver::bind(loopback, Some(lidar_tx.local_addr()?.ip()))?;
        let to = lidar.local_addr()?;
        Self::assemble(scn, faults, laikago, Some(RobotComputer { link, lidar }), lidar_tx, (to, to), None)
    }

    /// A simulator whose robot computer is another process: the Laikago
    /// listens, the RS-16 and the cameras send, at `endpoints`.
    pub fn serve(scn: &Scenario, faults: Vec<Fault>, endpoints: &ServeEndpoints) -> Result<Self> {
        // The outside robot computer's address is not known yet: the first
        // valid sender becomes the only client obeyed.
        let laikago = SimLaikago::bind_at(scn.robot, scn.start, endpoints.laikago, None)?;
        let lidar_tx = UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))?;
        Self::assemble(scn, faults, laikago, None, lidar_tx, (endpoints.msop_to, endpoints.difop_to), Some(endpoints.cameras_to.clone()))
    }

    fn assemble(
        scn: &Scenario,
        faults: Vec<Fault>,
        mut laikago: SimLaikago,
        computer: Option<RobotComputer>,
        lidar_tx: UdpSocket,
        (msop_to, difop_to): (SocketAddr, SocketAddr),
        cameras_to: Option<Vec<SocketAddr>>,
    ) -> Result<Self> {
        scn.validate().map_err(RobotIoError::Config)?;
        laikago.seed_odometry(scn.seed);
        let world = World::new(scn.world.clone());
        let people = Population::new(scn, &world)?;
        let sprites = if scn.camera.pixels {
            if cameras_to.is_some() {
                return Err(RobotIoError::Config("camera.pixels: the served cameras send box frames over UDP; pictures are for the simulator's own loop".into()));
            }
            Some(std::sync::Arc::new(PersonSprites::from_pets(&crate::shared_dir().join("data/vtest"))?))
        } else {
            None
        };
        let n = people.crowd.peds.len();
        let report = SimReport::empty(scn.seed, n, true);
        Ok(Self {
            scenario: scn.clone(),
            rng: ChaCha8Rng::seed_from_u64(scn.seed),
            fault_rng: ChaCha8Rng::seed_from_u64(scn.seed ^ 0x5eed_fa17),
            world,
            people,
            rig: default_camera_rig(),
            sprites,
            faults,
            active_faults: ActiveFaults::default(),
            laikago,
            computer,
            msop_to,
            difop_to,
            cameras_to,
            lidar_tx,
            sim_lidar: SimLidar::new(scn.lidar),
            base_range_noise_m: scn.lidar.range_noise_m,
            t: 0.0,
            next_cam_t: 1.0 / scn.camera.rate_hz,
            next_difop_t: 0.0,
            next_path_t: PATH_SAMPLE_S,
            packets: Vec::new(),
            voice_busy_until: f64::NEG_INFINITY,
            in_contact: vec![false; n],
            robot_path: vec![[scn.start.x, scn.start.y]],
            ped_paths: vec![Vec::new(); n],
            report,
        })
    }

    /// A served world waits for its robot computer: true once the simulated
    /// Laikago has heard a valid command (the world's clock does not move).
    pub fn client_heard(&mut self) -> Result<bool> {
        Ok(self.laikago.poll_client(self.t)?)
    }

    /// Keep the raw LiDAR payloads in the observations (for recording).
    pub fn keep_packets(&mut self, keep: bool) {
        if let Some(c) = self.computer.as_mut() {
            c.lidar.keep_packets = keep;
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    pub fn truth(&self) -> Truth<'_> {
        Truth {
            time_s: self.t,
            pose_world: self.laikago.pose_world,
            velocity: self.laikago.velocity,
            executing: self.laikago.executing(),
            pedestrians: &self.people.crowd.peds,
            groups: self.people.groups(),
            faults: &self.active_faults,
        }
    }

    /// Advances the world by `dt` seconds under `command` (issued now, at
    /// the start of the step) and returns what reached the robot computer.
    pub fn step(&mut self, dt: f64, command: &VelocityCommand) -> Result<Observations> {
        if !(dt > 0.0 && dt <= 0.1) {
            return Err(RobotIoError::Config(format!("sim step {dt} s must be in (0, 0.1]")));
        }
        let t0 = self.t;
        if let Some(c) = self.computer.as_mut() {
            c.link.command(*command, t0);
            c.link.tick(t0)?;
        }
        self.t = t0 + dt;
        let t = self.t;
        self.active_faults = active_at(&self.faults, t);
        if let Some(d) = super::faults::kidnap_due(&self.faults, t0, t) {
            self.laikago.pose_world = super::faults::kidnap_target(&self.world, self.laikago.pose_world, d);
        }
        self.step_pedestrians(t);
        self.laikago.link_up = !self.active_faults.link_loss;
        self.laikago.step(t, dt, &self.world)?;
        let voice = if t < self.voice_busy_until { VoiceState::Playing } else { VoiceState::Idle };
        let mut obs = Observations { time_s: t, voice, ..Default::default() };
        if let Some(c) = self.computer.as_mut() {
            c.link.receive(t)?;
            obs.state = c.link.last_state.take();
        }
        self.emit_lidar(t)?;
        if let Some(c) = self.computer.as_mut() {
            c.lidar.drain(t, &mut obs.sweeps, &mut obs.packets)?;
        }
        for s in &obs.sweeps {
            self.report.lidar_sweeps += 1;
            self.report.lidar_points += s.points.len() as u64;
        }
        self.render_cameras(t, &mut obs)?;
        self.score_contacts(t);
        Ok(obs)
    }

    fn step_pedestrians(&mut self, t: f64) {
        let robot = ([self.laikago.pose_world.x, self.laikago.pose_world.y], self.laikago.config.radius_m);
        self.people.advance_to(t, &self.world, Some(robot));
    }

    /// Fires the simulated RS-16 and sends its packets over loopback, less
    /// what the faults take away.
    fn emit_lidar(&mut self, t: f64) -> Result<()> {
        let f = &self.active_faults;
        self.sim_lidar.config.range_noise_m = self.base_range_noise_m.hypot(f.extra_range_noise_m);
        self.packets.clear();
        self.sim_lidar.emit(t, self.laikago.pose_world, &self.world, &self.people.crowd.peds, &mut self.rng, &mut self.packets);
        let to = self.msop_to;
        if t + 1e-9 >= self.next_difop_t {
            self.next_difop_t += 1.0;
            if !f.lidar_drop {
                self.lidar_tx.send_to(&self.sim_lidar.difop(t), self.difop_to)?;
            }
        }
        self.report.lidar_packets += self.packets.len() as u64;
        if f.lidar_drop {
            return Ok(());
        }
        for p in &self.packets {
            if f.packet_loss > 0.0 && self.fault_rng.gen::<f64>() < f.packet_loss {
                continue;
            }
            self.lidar_tx.send_to(p, to)?;
        }
        Ok(())
    }

    fn render_cameras(&mut self, t: f64, obs: &mut Observations) -> Result<()> {
        if t + 1e-9 < self.next_cam_t {
            return Ok(());
        }
        self.next_cam_t += 1.0 / self.scenario.camera.rate_hz;
        let frames = camera::render(&self.scenario.camera, t, self.laikago.pose_world, &self.rig, &self.world, &self.people.crowd.peds, self.sprites.as_deref(), &mut self.rng);
        for f in frames {
            if self.active_faults.cameras_down.contains(&f.camera.name) {
                continue;
            }
            self.report.camera_frames += 1;
            self.report.person_boxes += f.truth_boxes.len() as u64;
            match self.cameras_to.as_ref().and_then(|to| to.get(f.camera.id as usize)) {
                Some(to) => {
                    self.lidar_tx.send_to(&crate::box_camera::encode(&f), to)?;
                }
                None => obs.frames.push(f),
            }
        }
        Ok(())
    }

    /// Robot-pedestrian contacts (counted once per approach), clearance,
    /// distance walked and the paths for the picture.
    fn score_contacts(&mut self, t: f64) {
        let rp = self.laikago.pose_world;
        let radius = self.laikago.config.radius_m;
        for (i, p) in self.people.crowd.peds.iter().enumerate() {
            if !p.active {
                self.in_contact[i] = false;
                continue;
            }
            let gap = (p.pos[0] - rp.x).hypot(p.pos[1] - rp.y) - p.radius_m - radius;
            let best = self.report.min_pedestrian_clearance_m.get_or_insert(gap);
            *best = best.min(gap);
            let touching = gap < 0.0;
            if touching && !self.in_contact[i] {
                self.report.collisions += 1;
                let v = self.laikago.velocity;
                let (s, c) = rp.yaw.sin_cos();
                let world_v = [c * v[0] - s * v[1], s * v[0] + c * v[1]];
                let (dx, dy) = (p.pos[0] - rp.x, p.pos[1] - rp.y);
                let d = dx.hypot(dy).max(1e-9);
                self.report.contacts.push(Contact {
                    t_s: t,
                    pedestrian: p.id,
                    robot_speed_mps: v[0].hypot(v[1]),
                    pedestrian_speed_mps: p.vel[0].hypot(p.vel[1]),
                    robot_closing_mps: (world_v[0] * dx + world_v[1] * dy) / d,
                });
            }
            self.in_contact[i] = touching;
        }
        if t + 1e-9 >= self.next_path_t {
            self.next_path_t += PATH_SAMPLE_S;
            self.robot_path.push([rp.x, rp.y]);
            for (i, p) in self.people.crowd.peds.iter().enumerate() {
                if p.active {
                    self.ped_paths[i].push(p.pos);
                }
            }
        }
    }

    /// The report so far; `wall_seconds` is the caller's.
    pub fn report(&self, wall_seconds: f64) -> SimReport {
        let mut r = self.report.clone();
        r.sim_seconds = self.t;
        r.wall_seconds = wall_seconds;
        r.realtime_factor = self.t / wall_seconds.max(1e-9);
        r.robot_distance_m = self.laikago.distance_m;
        let stats = self.link_stats();
        r.dropped_packets = stats.dropped_packets;
        r.commands_sent = stats.commands_sent;
        r.states_received = stats.states_received;
        r.obstacle_contacts = self.laikago.obstacle_contacts;
        r.crowds = self.people.truth_report(self.t);
        r
    }

    /// Writes the bird's-eye picture: world, paths, pedestrians, and the
    /// given marks (safety stops) as crosses.
    pub fn draw(&self, png: &Path, marks: &[[f64; 2]]) -> Result<()> {
        let mut path = self.robot_path.clone();
        path.push([self.laikago.pose_world.x, self.laikago.pose_world.y]);
        super::render::birds_eye(&self.world, &path, &self.ped_paths, &self.people.crowd.peds, marks, png)
    }

    /// The bird's-eye picture in memory (for drawing more over it).
    pub fn picture(&self, marks: &[[f64; 2]]) -> image::RgbImage {
        let mut path = self.robot_path.clone();
        path.push([self.laikago.pose_world.x, self.laikago.pose_world.y]);
        super::render::birds_eye_image(&self.world, &path, &self.ped_paths, &self.people.crowd.peds, marks)
    }
}

impl Robot for Sim {
    fn cameras(&self) -> &[CameraInfo] {
        &self.rig
    }

    fn step(&mut self, command: &VelocityCommand) -> Result<Observations> {
        let dt = self.scenario.step_s;
        Sim::step(self, dt, command)
    }

    /// The world stops with the run: the zero command goes out and the
    /// body would stop on its next step.
    fn halt(&mut self) -> Result<()> {
        let stop = VelocityCommand { stamp: self.t, mode: crate::types::RobotMode::Walk, ..Default::default() };
        if let Some(c) = self.computer.as_mut() {
            c.link.command(stop, self.t);
        }
        Ok(())
    }

    /// The simulated speaker: busy for as long as the cue would take to say.
    fn say(&mut self, cue: &VoiceCue) -> Result<()> {
        tracing::info!(crowd = cue.crowd_id, t = self.t, "voice cue: {}", cue.text);
        let at = [self.laikago.pose_world.x, self.laikago.pose_world.y];
        self.people.hear_cue(self.t, at);
        self.voice_busy_until = self.t + crate::audio::spoken_duration_s(&cue.text);
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.t
    }

    /// A served simulator counts at the robot's end: commands received.
    fn link_stats(&self) -> LinkStats {
        match &self.computer {
            Some(c) => LinkStats {
                commands_sent: c.link.sent,
                states_received: c.link.received,
                lidar_packets: c.lidar.packets(),
                dropped_packets: c.lidar.dropped() + c.link.drops.total() + self.laikago.drops.total(),
            },
            None => LinkStats { commands_sent: self.laikago.commands_received, states_received: 0, lidar_packets: self.report.lidar_packets, dropped_packets: self.laikago.drops.total() },
        }
    }
}
