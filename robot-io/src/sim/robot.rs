//! The simulated Laikago: a UDP endpoint on loopback that decodes HighCmd
//! packets, applies them after a latency, integrates the body's motion under
//! acceleration limits and answers each command with a HighState packet.
//!
//! Like a robot that protects itself, it obeys one client only (the
//! configured address, or else the first valid sender, to which it then
//! stays locked), clamps every command again to its own speed limits, and
//! stops on its own when the client has been silent for
//! `command_timeout_s`, whatever the client's watchdog does.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};

use serde::{Deserialize, Serialize};

use super::odometry::{DriftingOdometry, OdometryDrift};
use super::world::World;
use crate::laikago::{in_range, wire_to_si, FullScale, HighCmd, HighState, VelocityLimits};
use crate::packets::{DropCounter, PacketError, PeerFilter};
use crate::types::{Pose2, RobotMode, VelocityCommand};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimRobotConfig {
    /// Time from a command's arrival to its effect.
    pub latency_s: f64,
    pub max_accel_mps2: f64,
    pub max_yaw_accel_rps2: f64,
    /// Radius of the body for collisions.
    pub radius_m: f64,
    pub full_scale: FullScale,
    /// The robot's own speed limits, applied to every command it executes
    /// (a client with looser limits, or a forged packet, cannot exceed them).
    pub limits: VelocityLimits,
    /// The robot stops by itself when no valid command arrived for this long.
    pub command_timeout_s: f64,
    /// How the HighState odometry drifts (slip, bias, noise).
    pub odometry: OdometryDrift,
}

impl Default for SimRobotConfig {
    fn default() -> Self {
        Self {
            latency_s: 0.03,
            max_accel_mps2: 1.0,
            max_yaw_accel_rps2: 3.0,
            radius_m: 0.35,
            full_scale: FullScale::default(),
            limits: VelocityLimits::default(),
            command_timeout_s: 0.2,
            odometry: OdometryDrift::default(),
        }
    }
}

/// Most commands waiting out their latency at once (at 100 Hz and a
/// latency of at most 1 s, a client needs 100).
const MAX_PENDING: usize = 1024;

impl SimRobotConfig {
    /// Every field finite and in range; the error names the field
    /// (`robot.max_accel_mps2: -1 is outside ...`).
    pub fn validate(&self) -> Result<(), String> {
        in_range("robot.latency_s", self.latency_s, 0.0, 1.0)?;
        in_range("robot.max_accel_mps2", self.max_accel_mps2, 1e-3, 50.0)?;
        in_range("robot.max_yaw_accel_rps2", self.max_yaw_accel_rps2, 1e-3, 100.0)?;
        in_range("robot.radius_m", self.radius_m, 0.01, 5.0)?;
        in_range("robot.command_timeout_s", self.command_timeout_s, 0.01, 5.0)?;
        self.odometry.validate("robot.odometry")?;
        self.full_scale.validate("robot.full_scale")?;
        self.limits.validate("robot.limits")
    }
}

pub struct SimLaikago {
    pub config: SimRobotConfig,
    socket: UdpSocket,
    /// The one client obeyed; `None` until the first valid command when
    /// none was configured.
    client: Option<SocketAddr>,
    pending: VecDeque<(f64, VelocityCommand)>,
    /// Arrival time of the last command obeyed.
    last_command_t: Option<f64>,
    active: VelocityCommand,
    /// Body velocity: forward, side, yaw rate.
    pub velocity: [f64; 3],
    pub pose_world: Pose2,
    /// What the robot believes of its motion (the HighState pose and speeds).
    pub odometry: DriftingOdometry,
    pub drops: DropCounter,
    pub commands_received: u64,
    /// Times the body was stopped by an obstacle.
    pub obstacle_contacts: u64,
    /// Times the robot stopped itself because the client went silent.
    pub timeout_stops: u64,
    timed_out: bool,
    tick_us: u32,
    /// False while the link is down (a fault): nothing arrives, nothing is answered.
    pub link_up: bool,
    /// Distance the body walked, metres.
    pub distance_m: f64,
}

impl SimLaikago {
    /// Binds on loopback; the first valid sender becomes the client.
    pub fn bind(config: SimRobotConfig, start: Pose2) -> std::io::Result<Self> {
        Self::bind_with_client(config, start, None)
    }

    /// Binds on loopback obeying only `client` (when given).
    pub fn bind_with_client(config: SimRobotConfig, start: Pose2, client: Option<SocketAddr>) -> std::io::Result<Self> {
        Self::bind_at(config, start, SocketAddr::from(([127, 0, 0, 1], 0)), client)
    }

    /// Listens for HighCmd packets at `addr`, obeying only `client` (when given).
    pub fn bind_at(config: SimRobotConfig, start: Pose2, addr: SocketAddr, client: Option<SocketAddr>) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            config,
            socket,
            client,
            pending: VecDeque::new(),
            last_command_t: None,
            active: VelocityCommand::default(),
            velocity: [0.0; 3],
            pose_world: start,
            odometry: DriftingOdometry::new(config.odometry, 0),
            drops: DropCounter::new("sim-laikago"),
            commands_received: 0,
            obstacle_contacts: 0,
            timeout_stops: 0,
            timed_out: false,
            tick_us: 0,
            link_up: true,
            distance_m: 0.0,
        })
    }

    /// Draws this run's odometry drift from `seed` (the scenario's), from the start pose.
    pub fn seed_odometry(&mut self, seed: u64) {
        self.odometry = DriftingOdometry::new(self.config.odometry, seed);
    }

    /// Obeys only `client` from now on (the link's address, once it is bound).
    pub fn set_client(&mut self, client: SocketAddr) {
        self.client = Some(client);
    }

    /// The client obeyed, if one is known yet.
    pub fn client(&self) -> Option<SocketAddr> {
        self.client
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Receives commands, integrates `dt`, answers with state packets.
    pub fn step(&mut self, t: f64, dt: f64, world: &World) -> std::io::Result<()> {
        let answers = self.receive(t)?;
        while self.pending.front().is_some_and(|(ta, _)| *ta <= t + 1e-9) {
            if let Some((_, c)) = self.pending.pop_front() {
                self.active = c;
            }
        }
        let walking = self.active.mode == RobotMode::Walk && !self.check_timeout(t);
        let target = if walking { [self.active.forward, self.active.side, self.active.yaw_rate] } else { [0.0; 3] };
        // A non-finite or negative limit (rejected by `validate`) holds the body still instead of panicking in clamp.
        let acc = |a: f64| if a.is_finite() && a > 0.0 { a * dt.max(0.0) } else { 0.0 };
        let lim = [acc(self.config.max_accel_mps2), acc(self.config.max_accel_mps2), acc(self.config.max_yaw_accel_rps2)];
        for k in 0..3 {
            self.velocity[k] += (target[k] - self.velocity[k]).clamp(-lim[k], lim[k]);
        }
        let p = self.pose_world;
        let (s, c) = p.yaw.sin_cos();
        let next = Pose2 {
            x: p.x + (c * self.velocity[0] - s * self.velocity[1]) * dt,
            y: p.y + (s * self.velocity[0] + c * self.velocity[1]) * dt,
            yaw: p.yaw + self.velocity[2] * dt,
        };
        if world.clearance([next.x, next.y]) < self.config.radius_m {
            // A wall stops the body (it does not pass through).
            self.obstacle_contacts += 1;
            self.velocity[0] = 0.0;
            self.velocity[1] = 0.0;
            self.pose_world.yaw = next.yaw;
        } else {
            self.distance_m += (next.x - p.x).hypot(next.y - p.y);
            self.pose_world = next;
        }
        self.odometry.step(self.velocity, dt);
        self.tick_us = self.tick_us.wrapping_add((dt * 1e6) as u32);
        // Only a client that sent valid commands this step is answered.
        if let (Some(client), true) = (self.client, self.link_up) {
            let st = self.state();
            for _ in 0..answers.min(1) {
                self.socket.send_to(&st.encode(), client)?;
            }
        }
        Ok(())
    }

    /// Takes in waiting commands without moving (a served world waits for
    /// its robot computer); true once any valid command has arrived.
    pub fn poll_client(&mut self, t: f64) -> std::io::Result<bool> {
        self.receive(t)?;
        Ok(self.commands_received > 0)
    }

    /// The command the body executes now (zero velocity once it timed out).
    pub fn executing(&self) -> VelocityCommand {
        if self.timed_out {
            VelocityCommand { forward: 0.0, side: 0.0, yaw_rate: 0.0, ..self.active }
        } else {
            self.active
        }
    }

    /// Whether the robot holds still because its client went silent while
    /// it walked (counted once per silence in `timeout_stops`).
    fn check_timeout(&mut self, t: f64) -> bool {
        let silent = self.last_command_t.is_none_or(|tc| t - tc > self.command_timeout_s());
        if !silent {
            self.timed_out = false;
        } else if self.active.mode == RobotMode::Walk && !self.timed_out {
            self.timeout_stops += 1;
            self.timed_out = true;
            tracing::warn!("simulated Laikago: no command for {:.3} s, stopping on its own", self.command_timeout_s());
        }
        self.timed_out
    }

    fn command_timeout_s(&self) -> f64 {
        let c = self.config.command_timeout_s;
        if c.is_finite() && c > 0.0 { c } else { SimRobotConfig::default().command_timeout_s }
    }

    /// Drains the socket: valid commands from the client are clamped to
    /// the robot's limits and queued behind the latency; anything else is
    /// counted and dropped. Returns how many commands were taken.
    fn receive(&mut self, t: f64) -> std::io::Result<usize> {
        let mut buf = [0u8; 2048];
        let mut taken = 0;
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok(_) if !self.link_up => {}
                Ok((n, from)) => match self.accept(from, &buf[..n]) {
                    Ok(cmd) => {
                        self.client.get_or_insert(from);
                        self.commands_received += 1;
                        self.last_command_t = Some(t);
                        taken += 1;
                        if self.pending.len() >= MAX_PENDING {
                            self.pending.pop_front();
                        }
                        let latency = if self.config.latency_s.is_finite() { self.config.latency_s.clamp(0.0, 1.0) } else { 0.0 };
                        let si = wire_to_si(&cmd, &self.config.full_scale, t);
                        self.pending.push_back((t + latency, self.config.limits.clamp(&si)));
                    }
                    Err(e) => self.drops.record(&e),
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(taken),
                Err(e) => return Err(e),
            }
        }
    }

    /// A command decoded, if it comes from the client (or, with none known
    /// yet, from anyone: the first valid sender becomes the client).
    fn accept(&self, from: SocketAddr, bytes: &[u8]) -> Result<HighCmd, PacketError> {
        if let Some(c) = self.client {
            PeerFilter::Addr(c).check(from)?;
        }
        HighCmd::decode(bytes)
    }

    /// The state packet: the drifting odometry, relative to the start pose.
    pub fn state(&self) -> HighState {
        let odo = self.odometry.pose_odom();
        let measured = self.odometry.measured();
        let yaw = odo.yaw;
        let (hy, hc) = (yaw / 2.0).sin_cos();
        HighState {
            mode: self.active.mode.to_wire(),
            quaternion: [hc as f32, 0.0, 0.0, hy as f32],
            rpy_deg: [0.0, 0.0, yaw.to_degrees() as f32],
            gyroscope: [0.0, 0.0, measured[2].to_degrees() as f32],
            acceleration: [0.0, 0.0, 9.81],
            forward_speed: measured[0] as f32,
            side_speed: measured[1] as f32,
            rotate_speed: measured[2] as f32,
            body_height: self.active.body_height as f32,
            forward_position: [odo.x as f32, 0.0, 0.0],
            side_position: [odo.y as f32, 0.0, 0.0],
            tick: self.tick_us,
            imu_temp: 30.0,
            ..Default::default()
        }
    }
}
