//! Laikago high-level UDP link, byte for byte as Unitree's laikago_sdk
//! (the Laikago's legged SDK, `namespace laikago`, comm.hpp) defines
//! `HighCmd` and `HighState`: plain C structs with natural alignment (the
//! header has no `#pragma pack`), little-endian on the robot's x86/ARM
//! computers, checksummed with Unitree's `crc32_core` over every 32-bit word
//! but the last, which holds the checksum. The SDK sends commands to the
//! sport controller at 192.168.123.10:8007 and receives state on port 8008.
//!
//! `HighCmd` (92 bytes): levelFlag u8 @0, mode u8 @1, (2 bytes padding),
//! forwardSpeed f32 @4, sideSpeed @8, rotateSpeed @12, bodyHeight @16,
//! footRaiseHeight @20, yaw @24, pitch @28, roll @32, led[4] (r, g, b u8)
//! @36, wirelessRemote[40] @48, crc u32 @88.
//!
//! `HighState` (264 bytes): levelFlag @0, mode @1, (padding), imu
//! {quaternion[4] @4, gyroscope[3] @20 (deg/s), acceleration[3] @32,
//! rpy[3] @44 (deg), temp f32 @56}, forwardSpeed @60, sideSpeed @64,
//! rotateSpeed @68, bodyHeight @72, updownSpeed @76, forwardPosition
//! (Cartesian) @80, sidePosition (Cartesian) @92, footPosition2Body[4] @104,
//! footSpeed2Body[4] @152, footForce f32[4] @200, tick u32 @216,
//! wirelessRemote[40] @220, crc u32 @260.
//!
//! The command's speeds are normalised to -1..1 of the robot's full-scale
//! speeds (the SDK's "scale: -1~1"); [`FullScale`] maps SI to that. The
//! packed v3.x layout of later SDKs is in [`sdk3`].
//!
//! Threat model: the protocol has no authentication. [`LaikagoLink`] takes
//! states only from the robot's address and the robot (as the simulated
//! one does) should obey only its client's; that stops other hosts and
//! other processes, not a host on the same segment that forges the
//! source address (or ARP-spoofs the robot). Such a host can drive the
//! robot within the robot's own limits and feed the client false states.
//! Keep the link on the robot's internal network (the Laikago's
//! 192.168.123.0/24 switch), with no route to it from other networks.

use std::net::{SocketAddr, UdpSocket};

use serde::{Deserialize, Serialize};

use crate::packets::{DropCounter, PacketError, PeerFilter};
use crate::types::{Pose2, RobotMode, RobotState, Stamp, VelocityCommand};

pub mod sdk3;

pub const HIGH_CMD_LEN: usize = 92;
pub const HIGH_STATE_LEN: usize = 264;
/// levelFlag of a high-level packet (SDK `HIGHLEVEL`).
pub const HIGHLEVEL: u8 = 0x00;
/// The laikago_sdk's addresses: state arrives on local port 8008, commands
/// go to the sport controller at 192.168.123.10:8007.
pub const CLIENT_PORT: u16 = 8008;
pub const SERVER_PORT: u16 = 8007;
pub const SERVER_IP: [u8; 4] = [192, 168, 123, 10];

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

pub(crate) fn check_len(b: &[u8], n: usize) -> Result<(), PacketError> {
    if b.len() < n {
        return Err(PacketError::Truncated { got: b.len(), expected: n });
    }
    if b.len() > n {
        return Err(PacketError::Oversized { got: b.len(), expected: n });
    }
    Ok(())
}

/// The Laikago high-level command, field for field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HighCmd {
    pub level_flag: u8,
    /// 0 idle (default stand), 1 forced stand, 2 walk continuously.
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
}

impl HighCmd {
    /// Encodes with the checksum filled in.
    pub fn encode(&self) -> [u8; HIGH_CMD_LEN] {
        let mut b = [0u8; HIGH_CMD_LEN];
        b[0] = self.level_flag;
        b[1] = self.mode;
        for (i, v) in [self.forward_speed, self.side_speed, self.rotate_speed, self.body_height, self.foot_raise_height, self.yaw, self.pitch, self.roll]
            .into_iter()
            .enumerate()
        {
            put_f32(&mut b, 4 + 4 * i, v);
        }
        for (i, rgb) in self.led.iter().enumerate() {
            b[36 + 3 * i..39 + 3 * i].copy_from_slice(rgb);
        }
        let n = self.wireless_remote.len().min(40);
        b[48..48 + n].copy_from_slice(&self.wireless_remote[..n]);
        let crc = struct_crc(&b);
        b[88..92].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes and checks length, checksum, level flag and the speeds' range.
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        check_len(b, HIGH_CMD_LEN)?;
        if u32::from_le_bytes([b[88], b[89], b[90], b[91]]) != struct_crc(b) {
            return Err(PacketError::BadChecksum);
        }
        if b[0] != HIGHLEVEL {
            return Err(PacketError::BadHeader);
        }
        let mut led = [[0u8; 3]; 4];
        for (i, rgb) in led.iter_mut().enumerate() {
            rgb.copy_from_slice(&b[36 + 3 * i..39 + 3 * i]);
        }
        let cmd = HighCmd {
            level_flag: b[0],
            mode: b[1],
            forward_speed: f32_at(b, 4),
            side_speed: f32_at(b, 8),
            rotate_speed: f32_at(b, 12),
            body_height: f32_at(b, 16),
            foot_raise_height: f32_at(b, 20),
            yaw: f32_at(b, 24),
            pitch: f32_at(b, 28),
            roll: f32_at(b, 32),
            led,
            wireless_remote: b[48..88].to_vec(),
        };
        for v in [cmd.forward_speed, cmd.side_speed, cmd.rotate_speed, cmd.body_height] {
            if !v.is_finite() || v.abs() > 1.0 {
                return Err(PacketError::OutOfRange { field: "HighCmd speed/height (must be within -1..1)" });
            }
        }
        Ok(cmd)
    }
}

/// The Laikago high-level state, field for field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HighState {
    pub level_flag: u8,
    pub mode: u8,
    /// IMU quaternion (w, x, y, z).
    pub quaternion: [f32; 4],
    /// Degrees per second, as the SDK documents.
    pub gyroscope: [f32; 3],
    pub acceleration: [f32; 3],
    /// Roll, pitch, yaw in degrees, as the SDK documents.
    pub rpy_deg: [f32; 3],
    pub imu_temp: f32,
    /// m/s, m/s, rad/s as measured by the controller.
    pub forward_speed: f32,
    pub side_speed: f32,
    pub rotate_speed: f32,
    pub body_height: f32,
    pub updown_speed: f32,
    /// Integrated displacements (they drift). The SDK declares them as
    /// `Cartesian` with a note that they become floats; the value is in x.
    pub forward_position: [f32; 3],
    pub side_position: [f32; 3],
    pub foot_position_to_body: [[f32; 3]; 4],
    pub foot_speed_to_body: [[f32; 3]; 4],
    pub foot_force: [f32; 4],
    pub tick: u32,
    pub wireless_remote: Vec<u8>,
}

impl HighState {
    pub fn encode(&self) -> [u8; HIGH_STATE_LEN] {
        let mut b = [0u8; HIGH_STATE_LEN];
        b[0] = self.level_flag;
        b[1] = self.mode;
        let mut o = 4;
        let floats = self
            .quaternion
            .iter()
            .chain(&self.gyroscope)
            .chain(&self.acceleration)
            .chain(&self.rpy_deg)
            .chain(std::iter::once(&self.imu_temp))
            .chain([&self.forward_speed, &self.side_speed, &self.rotate_speed, &self.body_height, &self.updown_speed])
            .chain(&self.forward_position)
            .chain(&self.side_position)
            .chain(self.foot_position_to_body.iter().flatten())
            .chain(self.foot_speed_to_body.iter().flatten())
            .chain(&self.foot_force);
        for v in floats {
            put_f32(&mut b, o, *v);
            o += 4;
        }
        debug_assert_eq!(o, 216);
        b[216..220].copy_from_slice(&self.tick.to_le_bytes());
        let n = self.wireless_remote.len().min(40);
        b[220..220 + n].copy_from_slice(&self.wireless_remote[..n]);
        let crc = struct_crc(&b);
        b[260..264].copy_from_slice(&crc.to_le_bytes());
        b
    }

    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        check_len(b, HIGH_STATE_LEN)?;
        if u32::from_le_bytes([b[260], b[261], b[262], b[263]]) != struct_crc(b) {
            return Err(PacketError::BadChecksum);
        }
        if b[0] != HIGHLEVEL {
            return Err(PacketError::BadHeader);
        }
        let f = |o: usize| f32_at(b, o);
        let v3 = |o: usize| [f(o), f(o + 4), f(o + 8)];
        let s = HighState {
            level_flag: b[0],
            mode: b[1],
            quaternion: [f(4), f(8), f(12), f(16)],
            gyroscope: v3(20),
            acceleration: v3(32),
            rpy_deg: v3(44),
            imu_temp: f(56),
            forward_speed: f(60),
            side_speed: f(64),
            rotate_speed: f(68),
            body_height: f(72),
            updown_speed: f(76),
            forward_position: v3(80),
            side_position: v3(92),
            foot_position_to_body: [v3(104), v3(116), v3(128), v3(140)],
            foot_speed_to_body: [v3(152), v3(164), v3(176), v3(188)],
            foot_force: [f(200), f(204), f(208), f(212)],
            tick: u32::from_le_bytes([b[216], b[217], b[218], b[219]]),
            wireless_remote: b[220..260].to_vec(),
        };
        for v in [s.forward_speed, s.side_speed, s.rotate_speed, s.forward_position[0], s.side_position[0], s.rpy_deg[2]] {
            if !v.is_finite() {
                return Err(PacketError::OutOfRange { field: "HighState (non-finite value)" });
            }
        }
        Ok(s)
    }

    /// As the crate's robot state (SI: radians, metres).
    pub fn to_robot_state(&self, stamp: Stamp) -> RobotState {
        let rpy = [(self.rpy_deg[0] as f64).to_radians(), (self.rpy_deg[1] as f64).to_radians(), (self.rpy_deg[2] as f64).to_radians()];
        RobotState {
            stamp,
            mode: RobotMode::from_wire(self.mode).unwrap_or_default(),
            forward: self.forward_speed as f64,
            side: self.side_speed as f64,
            yaw_rate: self.rotate_speed as f64,
            body_height: self.body_height as f64,
            pose_odom_from_robot: Pose2 { x: self.forward_position[0] as f64, y: self.side_position[0] as f64, yaw: rpy[2] },
            rpy,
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
    /// Clamps a command (NaN becomes 0: a broken planner must stop the
    /// robot). A limit that is negative or not finite counts as 0, so a bad
    /// limit stops that motion instead of lifting it (or panicking in
    /// `f64::clamp`).
    pub fn clamp(&self, c: &VelocityCommand) -> VelocityCommand {
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        let lim = |v: f64| if v.is_finite() && v > 0.0 { v } else { 0.0 };
        VelocityCommand {
            forward: fin(c.forward).clamp(-lim(self.backward_max_mps), lim(self.forward_max_mps)),
            side: fin(c.side).clamp(-lim(self.side_max_mps), lim(self.side_max_mps)),
            yaw_rate: fin(c.yaw_rate).clamp(-lim(self.yaw_rate_max_rps), lim(self.yaw_rate_max_rps)),
            body_height: fin(c.body_height).clamp(-lim(self.body_height_max_m), lim(self.body_height_max_m)),
            ..*c
        }
    }

    /// Every limit finite and within `0..=max` (`prefix` names the table in errors).
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let fields = [
            ("forward_max_mps", self.forward_max_mps, 5.0),
            ("backward_max_mps", self.backward_max_mps, 5.0),
            ("side_max_mps", self.side_max_mps, 5.0),
            ("yaw_rate_max_rps", self.yaw_rate_max_rps, 10.0),
            ("body_height_max_m", self.body_height_max_m, 1.0),
        ];
        for (name, v, max) in fields {
            in_range(&format!("{prefix}.{name}"), v, 0.0, max)?;
        }
        Ok(())
    }
}

impl FullScale {
    /// Every full-scale speed finite and positive: wire 1.0 must stand for
    /// a real speed (0 would turn any command into full speed).
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let fields = [("forward_mps", self.forward_mps, 10.0), ("side_mps", self.side_mps, 10.0), ("yaw_rate_rps", self.yaw_rate_rps, 20.0), ("body_height_m", self.body_height_m, 1.0)];
        for (name, v, max) in fields {
            in_range(&format!("{prefix}.{name}"), v, f64::MIN_POSITIVE, max)?;
        }
        Ok(())
    }
}

/// `value` finite and in `lo..=hi`, or an error naming `field`.
pub fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), String> {
    if !value.is_finite() {
        return Err(format!("{field}: {value} must be finite"));
    }
    if value < lo || value > hi {
        return Err(format!("{field}: {value} is outside {lo}..={hi}"));
    }
    Ok(())
}

/// The watchdog period bounds: long enough for one command period at the
/// slowest rate, short enough that a silent planner stops the robot
/// within a step or two.
pub const WATCHDOG_MIN_S: f64 = 0.01;
pub const WATCHDOG_MAX_S: f64 = 2.0;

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

impl LinkConfig {
    /// The whole link configuration checked; the error names the field
    /// (`link.watchdog_s: inf must be finite`).
    pub fn validate(&self) -> Result<(), String> {
        in_range("link.rate_hz", self.rate_hz, 1.0, 1000.0)?;
        in_range("link.watchdog_s", self.watchdog_s, WATCHDOG_MIN_S, WATCHDOG_MAX_S)?;
        if self.watchdog_s < 1.0 / self.rate_hz {
            return Err(format!("link.watchdog_s: {} is shorter than one command period at link.rate_hz {} ({} s)", self.watchdog_s, self.rate_hz, 1.0 / self.rate_hz));
        }
        self.limits.validate("link.limits")?;
        self.full_scale.validate("link.full_scale")
    }

    /// The watchdog period as used: a value that is not finite (which
    /// would disable the watchdog, or with NaN stop the robot for ever)
    /// falls back to the default, anything else is kept within bounds.
    pub fn watchdog_period_s(&self) -> f64 {
        if self.watchdog_s.is_finite() {
            self.watchdog_s.clamp(WATCHDOG_MIN_S, WATCHDOG_MAX_S)
        } else {
            Self::default().watchdog_s
        }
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
            Some(c) if now - self.last_time <= self.config.watchdog_period_s() => {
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
        let rate = if self.config.rate_hz.is_finite() { self.config.rate_hz.clamp(1.0, 1000.0) } else { LinkConfig::default().rate_hz };
        let period = 1.0 / rate;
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

/// The client side of the link over UDP. States are taken only from the
/// robot's address (`target`); datagrams from anyone else are counted as
/// `foreign_sender` drops.
pub struct LaikagoLink {
    socket: UdpSocket,
    target: SocketAddr,
    peer: PeerFilter,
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
        Ok(Self { socket, target, peer: PeerFilter::Addr(target), scheduler: CommandScheduler::new(config), drops: DropCounter::new("laikago"), last_state: None, sent: 0, received: 0 })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Which senders states are taken from: by default exactly the
    /// target's address and port; [`PeerFilter::Ip`] for a controller that
    /// answers from another port.
    pub fn set_peer_filter(&mut self, peer: PeerFilter) {
        self.peer = peer;
    }

    pub fn command(&mut self, cmd: VelocityCommand, now: f64) {
        self.scheduler.set_command(cmd, now);
    }

    /// The robot's address.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// Sends `cmd` at once, outside the fixed cadence (a stop).
    pub fn send_now(&mut self, cmd: &VelocityCommand, now: f64) -> std::io::Result<()> {
        self.scheduler.set_command(*cmd, now);
        let wire = self.scheduler.to_wire(&self.scheduler.config.limits.clamp(cmd));
        self.socket.send_to(&wire.encode(), self.target)?;
        self.sent += 1;
        Ok(())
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
                Ok((n, from)) => match self.peer.check(from).and_then(|()| HighState::decode(&buf[..n])) {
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

    /// Sends one zero-velocity command now.
    pub fn send_stop(&mut self) -> std::io::Result<()> {
        let stop = self.scheduler.to_wire(&VelocityCommand::default());
        self.socket.send_to(&stop.encode(), self.target)?;
        self.sent += 1;
        Ok(())
    }

    /// Runs the link on the wall clock in a thread: commands arrive on
    /// `commands`, states are published to `states`; stops when the command
    /// channel closes. On every way out (the channel closed, or a socket
    /// error) zero velocity is sent once more, so the robot never keeps
    /// walking on the last command.
    pub fn spawn_realtime(
        mut self,
        commands: std::sync::mpsc::Receiver<VelocityCommand>,
        states: std::sync::mpsc::Sender<RobotState>,
    ) -> std::thread::JoinHandle<std::io::Result<()>> {
        std::thread::spawn(move || {
            let result = self.run_realtime(&commands, &states);
            let stop = self.send_stop();
            if let Err(e) = &result {
                tracing::error!("Laikago link stopped on an error, zero velocity sent ({}): {e}", if stop.is_ok() { "ok" } else { "failed too" });
            }
            result.and(stop)
        })
    }

    fn run_realtime(&mut self, commands: &std::sync::mpsc::Receiver<VelocityCommand>, states: &std::sync::mpsc::Sender<RobotState>) -> std::io::Result<()> {
        let start = std::time::Instant::now();
        let rate = if self.scheduler.config.rate_hz.is_finite() { self.scheduler.config.rate_hz.clamp(1.0, 1000.0) } else { 100.0 };
        let period = std::time::Duration::from_secs_f64(1.0 / rate);
        loop {
            let now = start.elapsed().as_secs_f64();
            loop {
                match commands.try_recv() {
                    Ok(c) => self.command(c, now),
                    Err(std::sync::mpsc::TryRecvError::Empty) => break,
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => return Ok(()),
                }
            }
            self.tick(now)?;
            if let Some(s) = self.last_state.take() {
                // A closed state channel only means nobody listens.
                let _ = states.send(s);
            }
            std::thread::sleep(period.saturating_sub(start.elapsed().saturating_sub(std::time::Duration::from_secs_f64(now))));
        }
    }
}
