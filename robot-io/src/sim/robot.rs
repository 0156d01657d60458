//! The simulated Laikago: a UDP endpoint on loopback that decodes HighCmd
//! packets, applies them after a latency, integrates the body's motion under
//! acceleration limits and answers each command with a HighState packet.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};

use serde::{Deserialize, Serialize};

use super::world::World;
use crate::laikago::{wire_to_si, FullScale, HighCmd, HighState};
use crate::packets::DropCounter;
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
    /// The body stops on its own when no command has arrived for this long
    /// (the controller's own timeout, beneath the client's watchdog).
    pub command_timeout_s: f64,
    pub full_scale: FullScale,
}

impl Default for SimRobotConfig {
    fn default() -> Self {
        Self { latency_s: 0.03, max_accel_mps2: 1.0, max_yaw_accel_rps2: 3.0, radius_m: 0.35, command_timeout_s: 0.2, full_scale: FullScale::default() }
    }
}

pub struct SimLaikago {
    pub config: SimRobotConfig,
    socket: UdpSocket,
    client: Option<SocketAddr>,
    pending: VecDeque<(f64, VelocityCommand)>,
    active: VelocityCommand,
    /// Body velocity: forward, side, yaw rate.
    pub velocity: [f64; 3],
    pub pose_world: Pose2,
    start: Pose2,
    pub drops: DropCounter,
    pub commands_received: u64,
    /// Times the body was stopped by an obstacle.
    pub obstacle_contacts: u64,
    tick_us: u32,
    /// False while the link is down (a fault): nothing arrives, nothing is answered.
    pub link_up: bool,
    last_command_t: f64,
    /// Distance the body walked, metres.
    pub distance_m: f64,
}

impl SimLaikago {
    pub fn bind(config: SimRobotConfig, start: Pose2) -> std::io::Result<Self> {
        Self::bind_at(config, start, SocketAddr::from(([127, 0, 0, 1], 0)))
    }

    /// Listens for HighCmd packets at `addr`.
    pub fn bind_at(config: SimRobotConfig, start: Pose2, addr: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            config,
            socket,
            client: None,
            pending: VecDeque::new(),
            active: VelocityCommand::default(),
            velocity: [0.0; 3],
            pose_world: start,
            start,
            drops: DropCounter::new("sim-laikago"),
            commands_received: 0,
            obstacle_contacts: 0,
            tick_us: 0,
            link_up: true,
            last_command_t: 0.0,
            distance_m: 0.0,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Receives commands, integrates `dt`, answers with state packets.
    pub fn step(&mut self, t: f64, dt: f64, world: &World) -> std::io::Result<()> {
        let mut buf = [0u8; 2048];
        let mut answers = 0;
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok(_) if !self.link_up => {}
                Ok((n, from)) => match HighCmd::decode(&buf[..n]) {
                    Ok(cmd) => {
                        self.last_command_t = t;
                        self.client = Some(from);
                        self.commands_received += 1;
                        answers += 1;
                        self.pending.push_back((t + self.config.latency_s, wire_to_si(&cmd, &self.config.full_scale, t)));
                    }
                    Err(e) => self.drops.record(&e),
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
        }
        while self.pending.front().is_some_and(|(ta, _)| *ta <= t + 1e-9) {
            if let Some((_, c)) = self.pending.pop_front() {
                self.active = c;
            }
        }
        if t - self.last_command_t > self.config.command_timeout_s {
            self.active = VelocityCommand { forward: 0.0, side: 0.0, yaw_rate: 0.0, ..self.active };
        }
        let target = if self.active.mode == RobotMode::Walk { [self.active.forward, self.active.side, self.active.yaw_rate] } else { [0.0; 3] };
        let lim = [self.config.max_accel_mps2 * dt, self.config.max_accel_mps2 * dt, self.config.max_yaw_accel_rps2 * dt];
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
        self.tick_us = self.tick_us.wrapping_add((dt * 1e6) as u32);
        if let (Some(client), true) = (self.client, self.link_up) {
            let st = self.state();
            for _ in 0..answers.min(1) {
                self.socket.send_to(&st.encode(), client)?;
            }
        }
        Ok(())
    }

    /// The command the body executes now.
    pub fn executing(&self) -> VelocityCommand {
        self.active
    }

    /// The state packet: odometry relative to the start pose.
    pub fn state(&self) -> HighState {
        let (s, c) = self.start.yaw.sin_cos();
        let (dx, dy) = (self.pose_world.x - self.start.x, self.pose_world.y - self.start.y);
        let yaw = self.pose_world.yaw - self.start.yaw;
        let (hy, hc) = (yaw / 2.0).sin_cos();
        HighState {
            mode: self.active.mode.to_wire(),
            quaternion: [hc as f32, 0.0, 0.0, hy as f32],
            rpy_deg: [0.0, 0.0, yaw.to_degrees() as f32],
            gyroscope: [0.0, 0.0, self.velocity[2].to_degrees() as f32],
            acceleration: [0.0, 0.0, 9.81],
            forward_speed: self.velocity[0] as f32,
            side_speed: self.velocity[1] as f32,
            rotate_speed: self.velocity[2] as f32,
            body_height: self.active.body_height as f32,
            forward_position: [(c * dx + s * dy) as f32, 0.0, 0.0],
            side_position: [(-s * dx + c * dy) as f32, 0.0, 0.0],
            tick: self.tick_us,
            imu_temp: 30.0,
            ..Default::default()
        }
    }
}
