//! Laikago high-level UDP link, byte for byte as Unitree's legged SDK (v3.x,
//! Laikago/Aliengo generation) defines `HighCmd` and `HighState`: packed
//! (`#pragma pack(1)`), little-endian, with the SDK's `crc32_core` checksum
//! over the struct's 32-bit words except the last.
//!
//! `HighCmd` (143 bytes): levelFlag u8 @0, commVersion u16 @1, robotID u16
//! @3, SN u32 @5, bandWidth u8 @9, mode u8 @10, forwardSpeed f32 @11,
//! sideSpeed @15, rotateSpeed @19, bodyHeight @23, footRaiseHeight @27,
//! yaw @31, pitch @35, roll @39, led[4] (rgb) @43, wirelessRemote[40] @55,
//! AppRemote[40] @95, reserve u32 @135, crc u32 @139.
//!
//! `HighState` (256 bytes): levelFlag @0, commVersion @1, robotID @3, SN @5,
//! bandWidth @9, mode @10, imu {quaternion[4] @11, gyroscope[3] @27,
//! accelerometer[3] @39, rpy[3] @51, temperature i8 @63}, forwardSpeed @64,
//! sideSpeed @68, rotateSpeed @72, bodyHeight @76, updownSpeed @80,
//! forwardPosition @84, sidePosition @88, footPosition2Body[4] @92,
//! footSpeed2Body[4] @140, footForce i16[4] @188, footForceEst i16[4] @196,
//! tick u32 @204, wirelessRemote[40] @208, reserve u32 @248, crc u32 @252.
//!
//! The command's speeds are normalised to -1..1 of the robot's full-scale
//! speeds (the SDK's "scale: -1~1"); [`FullScale`] maps SI to that.

use std::net::{SocketAddr, UdpSocket};

use serde::{Deserialize, Serialize};

use crate::packets::{DropCounter, PacketError};
use crate::types::{Pose2, RobotMode, RobotState, Stamp, VelocityCommand};

pub const HIGH_CMD_LEN: usize = 143;
pub const HIGH_STATE_LEN: usize = 256;
/// levelFlag of a high-level packet (SDK `HIGHLEVEL`).
pub const HIGHLEVEL: u8 = 0x00;
/// The SDK's default ports: the client binds 8080 and talks to the sport
/// controller at 192.168.123.10:8007.
pub const CLIENT_PORT: u16 = 8080;
pub const SERVER_PORT: u16 = 8007;

/// Unitree's `crc32_core`: CRC-32 polynomial 0x04C11DB7, MSB first, initial
/// 0xFFFFFFFF, no final XOR, fed whole 32-bit words (little-endian in memory
/// on the robot's x86/ARM computers).
pub fn crc32_core(words: impl Iterator<Item = u32>) -> u32 {
    const POLY: u32 = 0x04C1_1DB7;
    let mut crc: u32 = 0xFFFF_FFFF;
    for data in words {
        let mut xbit: u32 = 1 << 31;
        for _ in 0..32 {
            if crc & 0x8000_0000 != 0 {
                crc = (crc << 1) ^ POLY;
            } else {
                crc <<= 1;
            }
            if data & xbit != 0 {
                crc ^= POLY;
            }
            xbit >>= 1;
        }
    }
    crc
}

/// The SDK's checksum of a struct of `len` bytes: `crc32_core(ptr, (len >> 2) - 1)`.
pub fn struct_crc(bytes: &[u8]) -> u32 {
    let words = (bytes.len() >> 2) - 1;
    crc32_core((0..words).map(|i| u32::from_le_bytes([bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]])))
}

fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}
fn put_f32(b: &mut [u8], o: usize, v: f32) {
    b[o..o + 4].copy_from_slice(&v.to_le_bytes());
}

/// The high-level command, field for field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HighCmd {
    pub level_flag: u8,
    pub comm_version: u16,
    pub robot_id: u16,
    pub sn: u32,
    pub band_width: u8,
    pub mode: u8,
    pub forward_speed: f32,
    pub side_speed: f32,
    pub rotate_speed: f32,
    pub body_height: f32,
    pub foot_raise_height: f32,
    pub yaw: f32,
    pub pitch: f32,
    pub roll: f32,
    pub led: [[u8; 3]; 4],
    pub wireless_remote: Vec<u8>,
    pub app_remote: Vec<u8>,
    pub reserve: u32,
}

impl HighCmd {
    /// Encodes with the checksum filled in.
    pub fn encode(&self) -> [u8; HIGH_CMD_LEN] {
        let mut b = [0u8; HIGH_CMD_LEN];
        b[0] = self.level_flag;
        b[1..3].copy_from_slice(&self.comm_version.to_le_bytes());
        b[3..5].copy_from_slice(&self.robot_id.to_le_bytes());
        b[5..9].copy_from_slice(&self.sn.to_le_bytes());
        b[9] = self.band_width;
        b[10] = self.mode;
        for (i, v) in [self.forward_speed, self.side_speed, self.rotate_speed, self.body_height, self.foot_raise_height, self.yaw, self.pitch, self.roll]
            .into_iter()
            .enumerate()
        {
            put_f32(&mut b, 11 + 4 * i, v);
        }
        for (i, rgb) in self.led.iter().enumerate() {
            b[43 + 3 * i..46 + 3 * i].copy_from_slice(rgb);
        }
        let n = self.wireless_remote.len().min(40);
        b[55..55 + n].copy_from_slice(&self.wireless_remote[..n]);
        let n = self.app_remote.len().min(40);
        b[95..95 + n].copy_from_slice(&self.app_remote[..n]);
        b[135..139].copy_from_slice(&self.reserve.to_le_bytes());
        let crc = struct_crc(&b);
        b[139..143].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes and checks length, level flag, checksum and finite speeds.
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        check_len(b, HIGH_CMD_LEN)?;
        let crc = u32::from_le_bytes([b[139], b[140], b[141], b[142]]);
        if crc != struct_crc(b) {
            return Err(PacketError::BadChecksum);
        }
        if b[0] != HIGHLEVEL {
            return Err(PacketError::BadHeader);
        }
        let mut led = [[0u8; 3]; 4];
        for (i, rgb) in led.iter_mut().enumerate() {
            rgb.copy_from_slice(&b[43 + 3 * i..46 + 3 * i]);
        }
        let cmd = HighCmd {
            level_flag: b[0],
            comm_version: u16::from_le_bytes([b[1], b[2]]),
            robot_id: u16::from_le_bytes([b[3], b[4]]),
            sn: u32::from_le_bytes([b[5], b[6], b[7], b[8]]),
            band_width: b[9],
            mode: b[10],
            forward_speed: f32_at(b, 11),
            side_speed: f32_at(b, 15),
            rotate_speed: f32_at(b, 19),
            body_height: f32_at(b, 23),
            foot_raise_height: f32_at(b, 27),
            yaw: f32_at(b, 31),
            pitch: f32_at(b, 35),
            roll: f32_at(b, 39),
            led,
            wireless_remote: b[55..95].to_vec(),
            app_remote: b[95..135].to_vec(),
            reserve: u32::from_le_bytes([b[135], b[136], b[137], b[138]]),
        };
        for v in [cmd.forward_speed, cmd.side_speed, cmd.rotate_speed, cmd.body_height] {
            if !v.is_finite() || v.abs() > 1.0 {
                return Err(PacketError::OutOfRange { field: "HighCmd speed/height (must be within -1..1)" });
            }
        }
        Ok(cmd)
    }
}

fn check_len(b: &[u8], n: usize) -> Result<(), PacketError> {
    if b.len() < n {
        return Err(PacketError::Truncated { got: b.len(), expected: n });
    }
    if b.len() > n {
        return Err(PacketError::Oversized { got: b.len(), expected: n });
    }
    Ok(())
}

/// The high-level state, field for field (wireless remote bytes kept raw).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HighState {
    pub level_flag: u8,
    pub comm_version: u16,
    pub robot_id: u16,
    pub sn: u32,
    pub band_width: u8,
    pub mode: u8,
    pub quaternion: [f32; 4],
    pub gyroscope: [f32; 3],
    pub accelerometer: [f32; 3],
    pub rpy: [f32; 3],
    pub imu_temperature: i8,
    /// m/s, m/s, rad/s as measured by the controller.
    pub forward_speed: f32,
    pub side_speed: f32,
    pub rotate_speed: f32,
    pub body_height: f32,
    pub updown_speed: f32,
    /// Integrated odometry, metres (drifts).
    pub forward_position: f32,
    pub side_position: f32,
    pub foot_position_to_body: [[f32; 3]; 4],
    pub foot_speed_to_body: [[f32; 3]; 4],
    pub foot_force: [i16; 4],
    pub foot_force_est: [i16; 4],
    pub tick: u32,
    pub wireless_remote: Vec<u8>,
    pub reserve: u32,
}

impl HighState {
    pub fn encode(&self) -> [u8; HIGH_STATE_LEN] {
        let mut b = [0u8; HIGH_STATE_LEN];
        b[0] = self.level_flag;
        b[1..3].copy_from_slice(&self.comm_version.to_le_bytes());
        b[3..5].copy_from_slice(&self.robot_id.to_le_bytes());
        b[5..9].copy_from_slice(&self.sn.to_le_bytes());
        b[9] = self.band_width;
        b[10] = self.mode;
        let mut o = 11;
        for v in self.quaternion.iter().chain(&self.gyroscope).chain(&self.accelerometer).chain(&self.rpy) {
            put_f32(&mut b, o, *v);
            o += 4;
        }
        b[63] = self.imu_temperature as u8;
        for (i, v) in [self.forward_speed, self.side_speed, self.rotate_speed, self.body_height, self.updown_speed, self.forward_position, self.side_position]
            .into_iter()
            .enumerate()
        {
            put_f32(&mut b, 64 + 4 * i, v);
        }
        let mut o = 92;
        for v in self.foot_position_to_body.iter().chain(&self.foot_speed_to_body).flatten() {
            put_f32(&mut b, o, *v);
            o += 4;
        }
        for (i, v) in self.foot_force.iter().chain(&self.foot_force_est).enumerate() {
            b[188 + 2 * i..190 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        b[204..208].copy_from_slice(&self.tick.to_le_bytes());
        let n = self.wireless_remote.len().min(40);
        b[208..208 + n].copy_from_slice(&self.wireless_remote[..n]);
        b[248..252].copy_from_slice(&self.reserve.to_le_bytes());
        let crc = struct_crc(&b);
        b[252..256].copy_from_slice(&crc.to_le_bytes());
        b
    }

    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        check_len(b, HIGH_STATE_LEN)?;
        let crc = u32::from_le_bytes([b[252], b[253], b[254], b[255]]);
        if crc != struct_crc(b) {
            return Err(PacketError::BadChecksum);
        }
        if b[0] != HIGHLEVEL {
            return Err(PacketError::BadHeader);
        }
        let f = |o: usize| f32_at(b, o);
        let arr3 = |o: usize| [f(o), f(o + 4), f(o + 8)];
        let i16_at = |o: usize| i16::from_le_bytes([b[o], b[o + 1]]);
        let s = HighState {
            level_flag: b[0],
            comm_version: u16::from_le_bytes([b[1], b[2]]),
            robot_id: u16::from_le_bytes([b[3], b[4]]),
            sn: u32::from_le_bytes([b[5], b[6], b[7], b[8]]),
            band_width: b[9],
            mode: b[10],
            quaternion: [f(11), f(15), f(19), f(23)],
            gyroscope: arr3(27),
            accelerometer: arr3(39),
            rpy: arr3(51),
            imu_temperature: b[63] as i8,
            forward_speed: f(64),
            side_speed: f(68),
            rotate_speed: f(72),
            body_height: f(76),
            updown_speed: f(80),
            forward_position: f(84),
            side_position: f(88),
            foot_position_to_body: [arr3(92), arr3(104), arr3(116), arr3(128)],
            foot_speed_to_body: [arr3(140), arr3(152), arr3(164), arr3(176)],
            foot_force: [i16_at(188), i16_at(190), i16_at(192), i16_at(194)],
            foot_force_est: [i16_at(196), i16_at(198), i16_at(200), i16_at(202)],
            tick: u32::from_le_bytes([b[204], b[205], b[206], b[207]]),
            wireless_remote: b[208..248].to_vec(),
            reserve: u32::from_le_bytes([b[248], b[249], b[250], b[251]]),
        };
        for v in [s.forward_speed, s.side_speed, s.rotate_speed, s.forward_position, s.side_position, s.rpy[2]] {
            if !v.is_finite() {
                return Err(PacketError::OutOfRange { field: "HighState (non-finite value)" });
            }
        }
        Ok(s)
    }

    /// As the crate's robot state.
    pub fn to_robot_state(&self, stamp: Stamp) -> RobotState {
        RobotState {
            stamp,
            mode: RobotMode::from_wire(self.mode).unwrap_or_default(),
            forward: self.forward_speed as f64,
            side: self.side_speed as f64,
            yaw_rate: self.rotate_speed as f64,
            body_height: self.body_height as f64,
            pose_odom_from_robot: Pose2 { x: self.forward_position as f64, y: self.side_position as f64, yaw: self.rpy[2] as f64 },
            rpy: [self.rpy[0] as f64, self.rpy[1] as f64, self.rpy[2] as f64],
            tick_us: self.tick,
        }
    }
}

/// The speeds that wire value 1.0 stands for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FullScale {
    pub forward_mps: f64,
    pub side_mps: f64,
    pub yaw_rate_rps: f64,
    pub body_height_m: f64,
}

impl Default for FullScale {
    fn default() -> Self {
        Self { forward_mps: 1.0, side_mps: 0.5, yaw_rate_rps: 1.5, body_height_m: 0.1 }
    }
}

/// Limits commands are clamped to before they go out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VelocityLimits {
    pub forward_max_mps: f64,
    pub backward_max_mps: f64,
    pub side_max_mps: f64,
    pub yaw_rate_max_rps: f64,
    pub body_height_max_m: f64,
}

impl Default for VelocityLimits {
    fn default() -> Self {
        Self { forward_max_mps: 0.8, backward_max_mps: 0.3, side_max_mps: 0.3, yaw_rate_max_rps: 1.0, body_height_max_m: 0.08 }
    }
}

impl VelocityLimits {
    /// Clamps a command (NaN becomes 0: a broken planner must stop the robot).
    pub fn clamp(&self, c: &VelocityCommand) -> VelocityCommand {
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        VelocityCommand {
            forward: fin(c.forward).clamp(-self.backward_max_mps, self.forward_max_mps),
            side: fin(c.side).clamp(-self.side_max_mps, self.side_max_mps),
            yaw_rate: fin(c.yaw_rate).clamp(-self.yaw_rate_max_rps, self.yaw_rate_max_rps),
            body_height: fin(c.body_height).clamp(-self.body_height_max_m, self.body_height_max_m),
            ..*c
        }
    }
}

/// Link configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LinkConfig {
    /// Command send rate, Hz.
    pub rate_hz: f64,
    /// Zero velocity is sent once the planner has been silent this long.
    pub watchdog_s: f64,
    pub limits: VelocityLimits,
    pub full_scale: FullScale,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self { rate_hz: 100.0, watchdog_s: 0.2, limits: VelocityLimits::default(), full_scale: FullScale::default() }
    }
}

/// Turns planner commands into wire commands at a fixed rate: clamping, the
/// 200 ms watchdog, SI to normalised units. Pure logic over a clock the
/// caller supplies, so the simulator and tests can drive it in simulated time.
#[derive(Debug, Clone)]
pub struct CommandScheduler {
    pub config: LinkConfig,
    last: Option<VelocityCommand>,
    last_time: f64,
    next_send: Option<f64>,
    /// True while the watchdog holds the robot at zero velocity.
    pub watchdog_tripped: bool,
}

impl CommandScheduler {
    pub fn new(config: LinkConfig) -> Self {
        Self { config, last: None, last_time: f64::NEG_INFINITY, next_send: None, watchdog_tripped: false }
    }

    /// A new command from the planner at time `now`.
    pub fn set_command(&mut self, cmd: VelocityCommand, now: f64) {
        self.last = Some(self.config.limits.clamp(&cmd));
        self.last_time = now;
    }

    /// The SI command that would go out at `now` (clamped, or zero velocity
    /// after the watchdog period).
    pub fn effective(&mut self, now: f64) -> VelocityCommand {
        match self.last {
            Some(c) if now - self.last_time <= self.config.watchdog_s => {
                self.watchdog_tripped = false;
                c
            }
            Some(c) => {
                if !self.watchdog_tripped {
                    tracing::warn!("no planner command for {:.3} s: sending zero velocity", now - self.last_time);
                }
                self.watchdog_tripped = true;
                VelocityCommand { forward: 0.0, side: 0.0, yaw_rate: 0.0, stamp: now, ..c }
            }
            None => VelocityCommand { stamp: now, ..Default::default() },
        }
    }

    /// If a send is due at `now`, the wire command to send.
    pub fn poll(&mut self, now: f64) -> Option<HighCmd> {
        let period = 1.0 / self.config.rate_hz.max(1e-3);
        let due = match self.next_send {
            None => true,
            Some(t) => now + 1e-9 >= t,
        };
        if !due {
            return None;
        }
        // Keep a fixed cadence; after a stall, restart it instead of bursting.
        self.next_send = Some(match self.next_send {
            Some(t) if now - t < period => t + period,
            _ => now + period,
        });
        let c = self.effective(now);
        Some(self.to_wire(&c))
    }

    /// SI command to the SDK's normalised command.
    pub fn to_wire(&self, c: &VelocityCommand) -> HighCmd {
        let fs = &self.config.full_scale;
        let n = |v: f64, s: f64| (v / s).clamp(-1.0, 1.0) as f32;
        HighCmd {
            level_flag: HIGHLEVEL,
            mode: c.mode.to_wire(),
            forward_speed: n(c.forward, fs.forward_mps),
            side_speed: n(c.side, fs.side_mps),
            rotate_speed: n(c.yaw_rate, fs.yaw_rate_rps),
            body_height: n(c.body_height, fs.body_height_m),
            ..Default::default()
        }
    }
}

/// Wire command back to SI (what a robot, or the simulated one, executes).
pub fn wire_to_si(cmd: &HighCmd, fs: &FullScale, stamp: f64) -> VelocityCommand {
    VelocityCommand {
        stamp,
        forward: cmd.forward_speed as f64 * fs.forward_mps,
        side: cmd.side_speed as f64 * fs.side_mps,
        yaw_rate: cmd.rotate_speed as f64 * fs.yaw_rate_rps,
        body_height: cmd.body_height as f64 * fs.body_height_m,
        mode: RobotMode::from_wire(cmd.mode).unwrap_or_default(),
    }
}

/// The client side of the link over UDP.
pub struct LaikagoLink {
    socket: UdpSocket,
    target: SocketAddr,
    pub scheduler: CommandScheduler,
    pub drops: DropCounter,
    pub last_state: Option<RobotState>,
    pub sent: u64,
    pub received: u64,
}

impl LaikagoLink {
    /// Binds `local` (non-blocking) and talks to `target`.
    pub fn bind(local: SocketAddr, target: SocketAddr, config: LinkConfig) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, target, scheduler: CommandScheduler::new(config), drops: DropCounter::new("laikago"), last_state: None, sent: 0, received: 0 })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn command(&mut self, cmd: VelocityCommand, now: f64) {
        self.scheduler.set_command(cmd, now);
    }

    /// Sends if a command is due, then takes in every state packet waiting.
    pub fn tick(&mut self, now: f64) -> std::io::Result<()> {
        if let Some(cmd) = self.scheduler.poll(now) {
            self.socket.send_to(&cmd.encode(), self.target)?;
            self.sent += 1;
        }
        self.receive(now)
    }

    /// Drains pending state packets; bad ones are counted and dropped.
    pub fn receive(&mut self, now: f64) -> std::io::Result<()> {
        let mut buf = [0u8; 2048];
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => match HighState::decode(&buf[..n]) {
                    Ok(s) => {
                        self.received += 1;
                        self.last_state = Some(s.to_robot_state(now));
                    }
                    Err(e) => self.drops.record(&e),
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }

    /// Runs the link on the wall clock in a thread: commands arrive on
    /// `commands`, states are published to `states`; stops when the command
    /// channel closes (after sending zero velocity once more).
    pub fn spawn_realtime(
        mut self,
        commands: std::sync::mpsc::Receiver<VelocityCommand>,
        states: std::sync::mpsc::Sender<RobotState>,
    ) -> std::thread::JoinHandle<std::io::Result<()>> {
        std::thread::spawn(move || {
            let start = std::time::Instant::now();
            let period = std::time::Duration::from_secs_f64(1.0 / self.scheduler.config.rate_hz.max(1.0));
            loop {
                let now = start.elapsed().as_secs_f64();
                loop {
                    match commands.try_recv() {
                        Ok(c) => self.command(c, now),
                        Err(std::sync::mpsc::TryRecvError::Empty) => break,
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                            let stop = self.scheduler.to_wire(&VelocityCommand::default());
                            self.socket.send_to(&stop.encode(), self.target)?;
                            return Ok(());
                        }
                    }
                }
                self.tick(now)?;
                if let Some(s) = self.last_state.take() {
                    // A closed state channel only means nobody listens.
                    let _ = states.send(s);
                }
                std::thread::sleep(period.saturating_sub(start.elapsed().saturating_sub(std::time::Duration::from_secs_f64(now))));
            }
        })
    }
}
