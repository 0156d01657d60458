//! RoboSense RS-LiDAR-16 wire protocol: MSOP (point data, UDP 6699) and DIFOP
//! (device info, UDP 7788), decode and encode, and sweep assembly.
//!
//! Layout (RS-LiDAR-16 user guide; the same offsets rs_driver and ros_rslidar
//! use). All multi-byte fields are big-endian.
//!
//! MSOP, 1248 bytes:
//! - 0..8 header magic `55 AA 05 0A 5A A5 50 A0`, 8..20 reserved,
//!   20..30 timestamp (year-2000, month, day, hour, minute, second, ms u16, us u16),
//!   30 lidar type, 31..38 reserved, 38..40 temperature, 40..42 reserved;
//! - 12 blocks of 100 bytes from 42: flag `FF EE`, azimuth u16 in 0.01 deg,
//!   then 2 firings x 16 channels x (distance u16 in 0.5 cm, intensity u8);
//! - 1242..1246 packet index u32, 1246..1248 tail `00 FF`.
//!
//! DIFOP, 1248 bytes: 0..8 magic `A5 FF 00 5A 11 11 55 55`, 8 rpm u16,
//! 10..14 lidar IP, 14..18 host IP, 18..24 MAC, 24 MSOP port, 26 DIFOP port,
//! 32 FOV start/end u16 (0.01 deg), 40..50 firmware versions (top firmware
//! bytes 41..44 all 00, all FF, `55 AA 5A` or `E9 01 00` mean the old 1 cm
//! distance resolution), 292..298 serial, 300 return mode,
//! 303..313 timestamp, 1165..1213 vertical calibration (16 x 3 bytes, 0.0001
//! deg, channels 0..7 negative), 1246..1248 tail `0F F0`.
//!
//! Timing (rs_driver's RS16 tables): a firing of the 16 lasers takes 55.5 us,
//! laser k fires 2.8 k us into it; single-return blocks hold two firings
//! (111 us), dual-return blocks one firing with both returns. A return's
//! azimuth is interpolated between its block's azimuth and the next block's
//! by its time offset.

use crate::packets::PacketError;
use crate::types::{LidarPoint, LidarSweep};

pub const PACKET_LEN: usize = 1248;
pub const MSOP_PORT: u16 = 6699;
pub const DIFOP_PORT: u16 = 7788;
pub const MSOP_MAGIC: [u8; 8] = [0x55, 0xAA, 0x05, 0x0A, 0x5A, 0xA5, 0x50, 0xA0];
pub const DIFOP_MAGIC: [u8; 8] = [0xA5, 0xFF, 0x00, 0x5A, 0x11, 0x11, 0x55, 0x55];
pub const BLOCK_FLAG: [u8; 2] = [0xFF, 0xEE];
pub const MSOP_TAIL: [u8; 2] = [0x00, 0xFF];
pub const DIFOP_TAIL: [u8; 2] = [0x0F, 0xF0];
pub const HEADER_LEN: usize = 42;
pub const BLOCK_LEN: usize = 100;
pub const BLOCKS: usize = 12;
pub const CHANNELS: usize = 16;
pub const FIRINGS_PER_BLOCK: usize = 2;
/// Distance resolution of current firmware, metres per count.
pub const DISTANCE_RES_M: f64 = 0.005;
/// Distance resolution of old firmware (flagged in DIFOP), metres per count.
pub const DISTANCE_RES_OLD_M: f64 = 0.01;
/// Time of one firing of all 16 lasers.
pub const FIRING_CYCLE_S: f64 = 55.5e-6;
/// Delay between consecutive lasers inside a firing.
pub const CHANNEL_DELAY_S: f64 = 2.8e-6;
/// One block holds two firings.
pub const BLOCK_DURATION_S: f64 = 2.0 * FIRING_CYCLE_S;
/// Horizontal offset of the optical centre from the rotation axis (m),
/// applied along the beam's azimuth as rs_driver does.
pub const LENS_RX_M: f64 = 0.03825;
/// Valid range of the sensor (rs_driver's RS16 limits).
pub const MIN_RANGE_M: f64 = 0.4;
pub const MAX_RANGE_M: f64 = 150.0;

/// Factory vertical angles in degrees, in wire channel order: channels 0..7
/// point down (-15..-1), channels 8..15 point up from +15 down to +1.
pub const DEFAULT_VERTICAL_DEG: [f64; CHANNELS] =
    [-15.0, -13.0, -11.0, -9.0, -7.0, -5.0, -3.0, -1.0, 15.0, 13.0, 11.0, 9.0, 7.0, 5.0, 3.0, 1.0];

/// Ring (0 = lowest beam) of each wire channel for the given vertical angles.
pub fn rings_for(vertical_deg: &[f64; CHANNELS]) -> [u8; CHANNELS] {
    let mut order: Vec<usize> = (0..CHANNELS).collect();
    order.sort_by(|a, b| vertical_deg[*a].total_cmp(&vertical_deg[*b]));
    let mut rings = [0u8; CHANNELS];
    for (ring, ch) in order.into_iter().enumerate() {
        rings[ch] = ring as u8;
    }
    rings
}

/// Time offset of channel `ch` of firing `f` from the block start.
pub fn firing_offset_s(firing: usize, ch: usize) -> f64 {
    firing as f64 * FIRING_CYCLE_S + ch as f64 * CHANNEL_DELAY_S
}

/// The packet timestamp (UTC, microsecond resolution).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WireTime {
    /// Microseconds since the Unix epoch.
    pub unix_us: i64,
}

impl WireTime {
    pub fn from_secs(s: f64) -> Self {
        Self { unix_us: (s * 1e6).round() as i64 }
    }
    pub fn secs(&self) -> f64 {
        self.unix_us as f64 * 1e-6
    }
    fn encode(&self, out: &mut [u8]) {
        let secs = self.unix_us.div_euclid(1_000_000);
        let us_total = self.unix_us.rem_euclid(1_000_000);
        let days = secs.div_euclid(86_400);
        let sod = secs.rem_euclid(86_400);
        let (y, m, d) = civil_from_days(days);
        out[0] = (y - 2000).clamp(0, 255) as u8;
        out[1] = m as u8;
        out[2] = d as u8;
        out[3] = (sod / 3600) as u8;
        out[4] = (sod / 60 % 60) as u8;
        out[5] = (sod % 60) as u8;
        out[6..8].copy_from_slice(&((us_total / 1000) as u16).to_be_bytes());
        out[8..10].copy_from_slice(&((us_total % 1000) as u16).to_be_bytes());
    }
    fn decode(b: &[u8]) -> Result<Self, PacketError> {
        let (month, day, hour, min, sec) = (b[1], b[2], b[3], b[4], b[5]);
        let ms = u16::from_be_bytes([b[6], b[7]]);
        let us = u16::from_be_bytes([b[8], b[9]]);
        if !(1..=12).contains(&month) || !(1..=31).contains(&day) || hour > 23 || min > 59 || sec > 60 || ms > 999 || us > 999 {
            return Err(PacketError::OutOfRange { field: "timestamp" });
        }
        let days = days_from_civil(2000 + b[0] as i64, month as i64, day as i64);
        let secs = days * 86_400 + hour as i64 * 3600 + min as i64 * 60 + sec as i64;
        Ok(Self { unix_us: secs * 1_000_000 + ms as i64 * 1000 + us as i64 })
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
pub fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Inverse of [`days_from_civil`].
pub fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// One laser return as it is on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawReturn {
    /// Distance in counts of the distance resolution; 0 = no return.
    pub distance: u16,
    pub intensity: u8,
}

/// One block: an azimuth and two firings of 16 lasers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MsopBlock {
    /// Azimuth of the block's first firing, 0.01 degree, 0..36000.
    pub azimuth: u16,
    pub firings: [[RawReturn; CHANNELS]; FIRINGS_PER_BLOCK],
}

/// A decoded MSOP packet, field for field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MsopPacket {
    pub time: WireTime,
    pub lidar_type: u8,
    /// Raw temperature bytes (RS16: little-endian 5+7 bit layout, 0.0625 C).
    pub temperature_raw: [u8; 2],
    pub blocks: [MsopBlock; BLOCKS],
    pub index: u32,
}

impl MsopPacket {
    /// Temperature in Celsius.
    pub fn temperature_c(&self) -> f64 {
        let lsb = (self.temperature_raw[0] >> 3) as i32;
        let neg = self.temperature_raw[1] & 0x80 != 0;
        let msb = (self.temperature_raw[1] & 0x7F) as i32;
        let t = (msb << 5) + lsb;
        (if neg { -t } else { t }) as f64 * 0.0625
    }
    /// Encodes a temperature into the raw bytes.
    pub fn set_temperature_c(&mut self, c: f64) {
        let counts = (c.abs() / 0.0625).round().min(4095.0) as i32;
        let neg = if c < 0.0 { 0x80 } else { 0 };
        self.temperature_raw = [((counts & 0x1F) << 3) as u8, (((counts >> 5) & 0x7F) as u8) | neg];
    }

    /// Writes the packet into `out` (exactly [`PACKET_LEN`] bytes).
    pub fn encode(&self, out: &mut [u8; PACKET_LEN]) {
        out.fill(0);
        out[0..8].copy_from_slice(&MSOP_MAGIC);
        self.time.encode(&mut out[20..30]);
        out[30] = self.lidar_type;
        out[38..40].copy_from_slice(&self.temperature_raw);
        for (b, block) in self.blocks.iter().enumerate() {
            let o = HEADER_LEN + b * BLOCK_LEN;
            out[o..o + 2].copy_from_slice(&BLOCK_FLAG);
            out[o + 2..o + 4].copy_from_slice(&block.azimuth.to_be_bytes());
            for (f, firing) in block.firings.iter().enumerate() {
                for (c, r) in firing.iter().enumerate() {
                    let p = o + 4 + (f * CHANNELS + c) * 3;
                    out[p..p + 2].copy_from_slice(&r.distance.to_be_bytes());
                    out[p + 2] = r.intensity;
                }
            }
        }
        out[1242..1246].copy_from_slice(&self.index.to_be_bytes());
        out[1246..1248].copy_from_slice(&MSOP_TAIL);
    }

    /// Encodes into a new vector.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut buf = [0u8; PACKET_LEN];
        self.encode(&mut buf);
        buf.to_vec()
    }

    /// Decodes and validates a packet (length, magic, block flags, azimuth
    /// range, timestamp). The tail is not checked: firmware varies there.
    pub fn decode(bytes: &[u8]) -> Result<Self, PacketError> {
        check_msop(bytes)?;
        let mut pkt = MsopPacket {
            time: WireTime::decode(&bytes[20..30])?,
            lidar_type: bytes[30],
            temperature_raw: [bytes[38], bytes[39]],
            index: u32::from_be_bytes([bytes[1242], bytes[1243], bytes[1244], bytes[1245]]),
            ..Default::default()
        };
        for (b, block) in pkt.blocks.iter_mut().enumerate() {
            let o = HEADER_LEN + b * BLOCK_LEN;
            block.azimuth = u16::from_be_bytes([bytes[o + 2], bytes[o + 3]]);
            for f in 0..FIRINGS_PER_BLOCK {
                for c in 0..CHANNELS {
                    let p = o + 4 + (f * CHANNELS + c) * 3;
                    block.firings[f][c] = RawReturn { distance: u16::from_be_bytes([bytes[p], bytes[p + 1]]), intensity: bytes[p + 2] };
                }
            }
        }
        Ok(pkt)
    }
}

/// Structural checks shared by the struct decoder and the fast point decoder.
fn check_msop(bytes: &[u8]) -> Result<(), PacketError> {
    if bytes.len() < PACKET_LEN {
        return Err(PacketError::Truncated { got: bytes.len(), expected: PACKET_LEN });
    }
    if bytes.len() > PACKET_LEN {
        return Err(PacketError::Oversized { got: bytes.len(), expected: PACKET_LEN });
    }
    if bytes[0..8] != MSOP_MAGIC {
        return Err(PacketError::BadHeader);
    }
    for b in 0..BLOCKS {
        let o = HEADER_LEN + b * BLOCK_LEN;
        if bytes[o..o + 2] != BLOCK_FLAG {
            return Err(PacketError::BadBlockFlag { block: b as u8 });
        }
        let az = u16::from_be_bytes([bytes[o + 2], bytes[o + 3]]);
        if az >= 36000 {
            return Err(PacketError::AzimuthOutOfRange { raw: az });
        }
    }
    Ok(())
}

/// Return mode reported in DIFOP byte 300.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReturnMode {
    Dual,
    #[default]
    Strongest,
    Last,
}

/// A decoded DIFOP packet: the fields the driver and the simulator use.
#[derive(Debug, Clone, PartialEq)]
pub struct DifopPacket {
    pub rpm: u16,
    pub lidar_ip: [u8; 4],
    pub host_ip: [u8; 4],
    pub mac: [u8; 6],
    pub msop_port: u16,
    pub difop_port: u16,
    /// FOV start and end, 0.01 degree.
    pub fov_start: u16,
    pub fov_end: u16,
    /// Five bytes of top-board firmware version (bytes 40..45).
    pub top_firmware: [u8; 5],
    pub serial: [u8; 6],
    pub return_mode: ReturnMode,
    pub time: WireTime,
    /// Vertical calibration in degrees per wire channel; `None` when the
    /// calibration region is blank (all 00 or FF), as on unflashed units.
    pub vertical_deg: Option<[f64; CHANNELS]>,
}

impl Default for DifopPacket {
    fn default() -> Self {
        Self {
            rpm: 600,
            lidar_ip: [192, 168, 1, 200],
            host_ip: [192, 168, 1, 102],
            mac: [0x40, 0x2C, 0x76, 0x08, 0x4A, 0xCC],
            msop_port: MSOP_PORT,
            difop_port: DIFOP_PORT,
            fov_start: 0,
            fov_end: 36000,
            // A firmware signature outside the 1 cm list: 0.5 cm resolution.
            top_firmware: [0x00, 0x06, 0x23, 0x09, 0x00],
            serial: [0, 0, 0, 0, 0, 1],
            return_mode: ReturnMode::Strongest,
            time: WireTime::default(),
            vertical_deg: Some(DEFAULT_VERTICAL_DEG),
        }
    }
}

impl DifopPacket {
    /// Distance resolution in metres the firmware signature implies.
    pub fn distance_resolution_m(&self) -> f64 {
        let t = &self.top_firmware[1..4];
        if t == [0, 0, 0] || t == [0xFF, 0xFF, 0xFF] || t == [0x55, 0xAA, 0x5A] || t == [0xE9, 0x01, 0x00] {
            DISTANCE_RES_OLD_M
        } else {
            DISTANCE_RES_M
        }
    }

    pub fn encode(&self, out: &mut [u8; PACKET_LEN]) {
        out.fill(0);
        out[0..8].copy_from_slice(&DIFOP_MAGIC);
        out[8..10].copy_from_slice(&self.rpm.to_be_bytes());
        out[10..14].copy_from_slice(&self.lidar_ip);
        out[14..18].copy_from_slice(&self.host_ip);
        out[18..24].copy_from_slice(&self.mac);
        out[24..26].copy_from_slice(&self.msop_port.to_be_bytes());
        out[26..28].copy_from_slice(&self.difop_port.to_be_bytes());
        out[32..34].copy_from_slice(&self.fov_start.to_be_bytes());
        out[34..36].copy_from_slice(&self.fov_end.to_be_bytes());
        out[40..45].copy_from_slice(&self.top_firmware);
        out[292..298].copy_from_slice(&self.serial);
        out[300] = match self.return_mode {
            ReturnMode::Dual => 0,
            ReturnMode::Strongest => 1,
            ReturnMode::Last => 2,
        };
        self.time.encode(&mut out[303..313]);
        match &self.vertical_deg {
            Some(v) => {
                for (i, deg) in v.iter().enumerate() {
                    // Magnitude only: the sign is implied by the channel index.
                    let counts = (deg.abs() * 10_000.0).round().min(16_777_215.0) as u32;
                    let p = 1165 + i * 3;
                    out[p] = (counts >> 16) as u8;
                    out[p + 1] = (counts >> 8) as u8;
                    out[p + 2] = counts as u8;
                }
            }
            None => out[1165..1213].fill(0xFF),
        }
        out[1246..1248].copy_from_slice(&DIFOP_TAIL);
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut buf = [0u8; PACKET_LEN];
        self.encode(&mut buf);
        buf.to_vec()
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, PacketError> {
        if bytes.len() < PACKET_LEN {
            return Err(PacketError::Truncated { got: bytes.len(), expected: PACKET_LEN });
        }
        if bytes.len() > PACKET_LEN {
            return Err(PacketError::Oversized { got: bytes.len(), expected: PACKET_LEN });
        }
        if bytes[0..8] != DIFOP_MAGIC {
            return Err(PacketError::BadHeader);
        }
        if bytes[1246..1248] != DIFOP_TAIL {
            return Err(PacketError::BadTail);
        }
        let be16 = |o: usize| u16::from_be_bytes([bytes[o], bytes[o + 1]]);
        let rpm = be16(8);
        if rpm > 1300 {
            return Err(PacketError::OutOfRange { field: "rpm" });
        }
        let cal = &bytes[1165..1213];
        let blank = cal[0..4].iter().all(|b| *b == 0 || *b == 0xFF);
        let vertical_deg = if blank {
            None
        } else {
            let mut v = [0.0; CHANNELS];
            for (i, a) in v.iter_mut().enumerate() {
                let counts = (cal[i * 3] as u32) << 16 | (cal[i * 3 + 1] as u32) << 8 | cal[i * 3 + 2] as u32;
                let sign = if i < 8 { -1.0 } else { 1.0 };
                *a = sign * counts as f64 * 1e-4;
                if a.abs() > 30.0 {
                    return Err(PacketError::OutOfRange { field: "vertical calibration" });
                }
            }
            Some(v)
        };
        let time = WireTime::decode(&bytes[303..313]).unwrap_or_default();
        let mut out = DifopPacket {
            rpm,
            msop_port: be16(24),
            difop_port: be16(26),
            fov_start: be16(32),
            fov_end: be16(34),
            return_mode: match bytes[300] {
                0 => ReturnMode::Dual,
                2 => ReturnMode::Last,
                _ => ReturnMode::Strongest,
            },
            time,
            vertical_deg,
            ..Default::default()
        };
        out.lidar_ip.copy_from_slice(&bytes[10..14]);
        out.host_ip.copy_from_slice(&bytes[14..18]);
        out.mac.copy_from_slice(&bytes[18..24]);
        out.top_firmware.copy_from_slice(&bytes[40..45]);
        out.serial.copy_from_slice(&bytes[292..298]);
        Ok(out)
    }
}

/// Calibration the point decoder needs.
#[derive(Debug, Clone)]
pub struct Rs16Calibration {
    pub vertical_deg: [f64; CHANNELS],
    pub distance_res_m: f64,
    pub rings: [u8; CHANNELS],
    cos_v: [f32; CHANNELS],
    sin_v: [f32; CHANNELS],
}

impl Default for Rs16Calibration {
    fn default() -> Self {
        Self::new(DEFAULT_VERTICAL_DEG, DISTANCE_RES_M)
    }
}

impl Rs16Calibration {
    pub fn new(vertical_deg: [f64; CHANNELS], distance_res_m: f64) -> Self {
        let mut cos_v = [0f32; CHANNELS];
        let mut sin_v = [0f32; CHANNELS];
        for i in 0..CHANNELS {
            let r = vertical_deg[i].to_radians();
            cos_v[i] = r.cos() as f32;
            sin_v[i] = r.sin() as f32;
        }
        Self { vertical_deg, distance_res_m, rings: rings_for(&vertical_deg), cos_v, sin_v }
    }
    /// Adopts the calibration a DIFOP packet carries (angles only when present).
    pub fn from_difop(d: &DifopPacket) -> Self {
        Self::new(d.vertical_deg.unwrap_or(DEFAULT_VERTICAL_DEG), d.distance_resolution_m())
    }
}

/// Sensor-frame direction of a beam and the lens offset, shared by the
/// decoder and the simulator so that simulated ranges decode to the points
/// that were hit. `azimuth_rad` is the sensor's clockwise azimuth, so the
/// sensor-frame y (left) is minus its sine.
pub fn beam_geometry(azimuth_rad: f64, vertical_rad: f64) -> ([f64; 3], [f64; 3]) {
    let (sa, ca) = azimuth_rad.sin_cos();
    let (sv, cv) = vertical_rad.sin_cos();
    let origin = [LENS_RX_M * ca, -LENS_RX_M * sa, 0.0];
    let dir = [cv * ca, -cv * sa, sv];
    (origin, dir)
}

/// What [`SequenceCheck`] makes of a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The next packet in order: take it.
    Accept,
    /// Take it; `n` packets before it were lost on the wire.
    Gap(u32),
    /// Take it: the index jumped too far to be loss (a sensor restart, or
    /// the first packet after a long silence); counting restarts here.
    Resync,
    /// The same index as the last packet taken: drop it.
    Duplicate,
    /// Older than the last packet taken (by index or by header time):
    /// reordered on the wire or replayed; drop it.
    Stale,
}

/// Orders MSOP packets by their index (a u32 that wraps, so compared by
/// signed wrap-around distance) and header time. Lost packets are counted
/// only for gaps up to `window`; a larger jump is a resync, so neither a
/// duplicate nor a flood of crafted indices can inflate the loss count.
#[derive(Debug, Clone)]
pub struct SequenceCheck {
    /// Largest gap (in packets) counted as loss; about 5 s of traffic by default.
    pub window: u32,
    /// A header time this much older than the last packet's marks a packet
    /// that jumped ahead by more than `window` as stale (replayed traffic).
    pub time_tolerance_s: f64,
    last_index: Option<u32>,
    last_time: Option<f64>,
    pub accepted: u64,
    pub duplicates: u64,
    pub stale: u64,
    /// Packets lost on the wire (the sum of the gaps, less the late ones).
    pub lost: u64,
    /// Stale packets that filled a recent gap: reordered, not lost, but
    /// too late for their sweep (also counted in `stale`).
    pub late: u64,
    pub resyncs: u64,
    /// Indices of recent gaps, so that a late arrival is not counted as lost.
    missing: std::collections::VecDeque<u32>,
}

impl Default for SequenceCheck {
    fn default() -> Self {
        Self { window: 4096, time_tolerance_s: 0.01, last_index: None, last_time: None, accepted: 0, duplicates: 0, stale: 0, lost: 0, late: 0, resyncs: 0, missing: Default::default() }
    }
}

impl SequenceCheck {
    /// Validates the packet (length, magic, blocks) and then judges its
    /// index and time. Only an invalid packet is an error; the verdict
    /// says whether to take it, and the counters are updated.
    pub fn check(&mut self, packet: &[u8]) -> Result<Verdict, PacketError> {
        check_msop(packet)?;
        let index = u32::from_be_bytes([packet[1242], packet[1243], packet[1244], packet[1245]]);
        let time = WireTime::decode(&packet[20..30]).ok().map(|t| t.secs());
        let v = self.judge(index, time);
        match v {
            Verdict::Accept | Verdict::Gap(_) | Verdict::Resync => {
                self.accepted += 1;
                self.last_index = Some(index);
                if time.is_some() {
                    self.last_time = time;
                }
                match v {
                    Verdict::Gap(n) => {
                        self.lost += n as u64;
                        if n <= MISSING_TRACKED as u32 {
                            let first = index.wrapping_sub(n);
                            self.missing.extend((0..n).map(|k| first.wrapping_add(k)));
                            while self.missing.len() > MISSING_TRACKED {
                                self.missing.pop_front();
                            }
                        }
                    }
                    Verdict::Resync => {
                        self.resyncs += 1;
                        self.missing.clear();
                    }
                    _ => {}
                }
            }
            Verdict::Duplicate => self.duplicates += 1,
            Verdict::Stale => {
                self.stale += 1;
                if let Some(k) = self.missing.iter().position(|&m| m == index) {
                    self.missing.remove(k);
                    self.lost = self.lost.saturating_sub(1);
                    self.late += 1;
                }
            }
        }
        Ok(v)
    }

    fn judge(&self, index: u32, time: Option<f64>) -> Verdict {
        let Some(last) = self.last_index else { return Verdict::Accept };
        let d = index.wrapping_sub(last) as i32;
        // Time only decides the jumps the index cannot: a packet within the
        // window ahead is taken even if the sensor's clock stepped back.
        let (older, newer) = match (time, self.last_time) {
            (Some(t), Some(lt)) => (t < lt - self.time_tolerance_s, t > lt),
            _ => (false, false),
        };
        if d == 0 {
            Verdict::Duplicate
        } else if d < 0 {
            // Far behind but with a newer clock: the sensor restarted its count.
            if d.unsigned_abs() > self.window && newer { Verdict::Resync } else { Verdict::Stale }
        } else if d as u32 > self.window {
            if older { Verdict::Stale } else { Verdict::Resync }
        } else if d == 1 {
            Verdict::Accept
        } else {
            Verdict::Gap(d as u32 - 1)
        }
    }
}

/// How many recently missing indices [`SequenceCheck`] remembers.
const MISSING_TRACKED: usize = 256;

/// Most points one sweep may hold: a full revolution at 300 rpm in dual
/// return mode is about 115,000. A sensor that stops spinning (constant
/// azimuth, so no wrap ever comes) gets its sweeps cut here instead of
/// growing one without bound.
pub const MAX_SWEEP_POINTS: usize = 1 << 17;

/// A backward azimuth step larger than this (0.01 degree) is a new
/// revolution; smaller ones are reordered or repeated blocks.
pub const WRAP_MIN_DROP_CDEG: u16 = 9000;

/// Decodes MSOP packets into points and cuts sweeps at the 0/360 crossing.
/// Duplicated and stale packets are dropped by [`SequenceCheck`] before
/// decoding (returned as errors, for the caller's drop counter).
#[derive(Debug, Clone)]
pub struct Rs16Decoder {
    pub calibration: Rs16Calibration,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Azimuth step between blocks when it cannot be measured (0.01 deg).
    nominal_block_step: f64,
    /// Dual return (from DIFOP): each block is one firing whose 32 slots
    /// are two returns of the 16 lasers, as rs_driver decodes RS-16 dual mode.
    pub return_mode: ReturnMode,
    current: LidarSweep,
    last_block_azimuth: Option<u16>,
    /// Points decoded (valid returns) since creation.
    pub points_decoded: u64,
    /// Packets whose header time was invalid (an unsynchronised or blank
    /// clock); their time is extrapolated from the previous packet.
    pub bad_time_packets: u64,
    last_packet_time: Option<f64>,
    /// Packet order and loss (`sequence.lost` is the wire loss count).
    pub sequence: SequenceCheck,
    /// Sweeps cut at [`MAX_SWEEP_POINTS`] rather than at an azimuth wrap.
    pub capped_sweeps: u64,
}

impl Default for Rs16Decoder {
    fn default() -> Self {
        Self::new(Rs16Calibration::default())
    }
}

impl Rs16Decoder {
    pub fn new(calibration: Rs16Calibration) -> Self {
        Self {
            calibration,
            min_range_m: MIN_RANGE_M,
            max_range_m: MAX_RANGE_M,
            nominal_block_step: 36000.0 * BLOCK_DURATION_S * 10.0,
            return_mode: ReturnMode::Strongest,
            current: LidarSweep::default(),
            last_block_azimuth: None,
            points_decoded: 0,
            bad_time_packets: 0,
            last_packet_time: None,
            sequence: SequenceCheck::default(),
            capped_sweeps: 0,
        }
    }

    /// Applies a DIFOP packet: calibration, resolution and rotation rate.
    pub fn apply_difop(&mut self, d: &DifopPacket) {
        self.calibration = Rs16Calibration::from_difop(d);
        let rps = if d.rpm == 0 { 10.0 } else { d.rpm as f64 / 60.0 };
        self.return_mode = d.return_mode;
        self.nominal_block_step = 36000.0 * self.block_duration_s() * rps;
    }

    /// Time one block spans: two firings, or one in dual-return mode.
    pub fn block_duration_s(&self) -> f64 {
        if self.return_mode == ReturnMode::Dual { FIRING_CYCLE_S } else { BLOCK_DURATION_S }
    }

    /// Decodes one MSOP packet. Points go into the sweep being assembled;
    /// every sweep completed by a 0/360 crossing inside this packet is pushed
    /// to `done`. A bad packet is returned as an error and changes nothing.
    pub fn push_packet(&mut self, bytes: &[u8], done: &mut Vec<LidarSweep>) -> Result<(), PacketError> {
        let index = || u32::from_be_bytes([bytes[1242], bytes[1243], bytes[1244], bytes[1245]]);
        match self.sequence.check(bytes)? {
            Verdict::Duplicate => return Err(PacketError::Duplicate { index: index() }),
            Verdict::Stale => return Err(PacketError::Stale { index: index() }),
            Verdict::Accept | Verdict::Gap(_) | Verdict::Resync => {}
        }
        // A blank or unsynchronised clock must not lose the points: keep
        // the packet and carry the time on from the previous one.
        let t0 = match WireTime::decode(&bytes[20..30]) {
            Ok(t) => t.secs(),
            Err(_) => {
                if self.bad_time_packets == 0 {
                    tracing::warn!("RS-16 packet with an invalid header time: extrapolating times (counted in bad_time_packets)");
                }
                self.bad_time_packets += 1;
                self.last_packet_time.map(|t| t + BLOCKS as f64 * self.block_duration_s()).unwrap_or(0.0)
            }
        };
        self.last_packet_time = Some(t0);
        let dual = self.return_mode == ReturnMode::Dual;
        let block_dur = self.block_duration_s();
        let cal = &self.calibration;
        let az_of = |b: usize| {
            let o = HEADER_LEN + b * BLOCK_LEN;
            u16::from_be_bytes([bytes[o + 2], bytes[o + 3]])
        };
        for b in 0..BLOCKS {
            let az = az_of(b);
            // Azimuth advance per block: to the next block, or from the
            // previous one for the last block; a jump (FOV gap, dropped
            // packet) falls back to the nominal step.
            let raw_step = if b + 1 < BLOCKS {
                (36000 + az_of(b + 1) as i32 - az as i32) % 36000
            } else {
                (36000 + az as i32 - az_of(b - 1) as i32) % 36000
            };
            let step = if raw_step == 0 || raw_step as f64 > 2.0 * self.nominal_block_step { self.nominal_block_step } else { raw_step as f64 };
            if let Some(prev) = self.last_block_azimuth {
                if az < prev && prev - az > WRAP_MIN_DROP_CDEG && !self.current.points.is_empty() {
                    done.push(std::mem::take(&mut self.current));
                }
            }
            if self.current.points.len() + 2 * CHANNELS > MAX_SWEEP_POINTS {
                if self.capped_sweeps == 0 {
                    tracing::warn!("RS-16 sweep reached {MAX_SWEEP_POINTS} points without an azimuth wrap (is the sensor spinning?): cutting it (counted in capped_sweeps)");
                }
                self.capped_sweeps += 1;
                done.push(std::mem::take(&mut self.current));
            }
            self.last_block_azimuth = Some(az);
            let block_t = t0 + b as f64 * block_dur;
            if self.current.points.is_empty() {
                self.current.stamp = block_t;
            }
            let o = HEADER_LEN + b * BLOCK_LEN + 4;
            for f in 0..FIRINGS_PER_BLOCK {
                for c in 0..CHANNELS {
                    let p = o + (f * CHANNELS + c) * 3;
                    let raw = u16::from_be_bytes([bytes[p], bytes[p + 1]]);
                    if raw == 0 {
                        continue;
                    }
                    let d = raw as f64 * cal.distance_res_m;
                    if d < self.min_range_m || d > self.max_range_m {
                        continue;
                    }
                    let dt = if dual { c as f64 * CHANNEL_DELAY_S } else { firing_offset_s(f, c) };
                    let az_cdeg = (az as f64 + step * dt / block_dur) % 36000.0;
                    let a = (az_cdeg * 0.01).to_radians() as f32;
                    let (sa, ca) = a.sin_cos();
                    let d = d as f32;
                    let rx = LENS_RX_M as f32;
                    self.current.points.push(LidarPoint {
                        x: d * cal.cos_v[c] * ca + rx * ca,
                        y: -d * cal.cos_v[c] * sa - rx * sa,
                        z: d * cal.sin_v[c],
                        intensity: bytes[p + 2],
                        ring: cal.rings[c],
                        azimuth: a,
                        time: block_t + dt,
                    });
                    self.points_decoded += 1;
                }
            }
        }
        Ok(())
    }

    /// Returns the partial sweep assembled so far (end of a capture).
    pub fn flush(&mut self) -> Option<LidarSweep> {
        self.last_block_azimuth = None;
        if self.current.points.is_empty() {
            None
        } else {
            Some(std::mem::take(&mut self.current))
        }
    }
}

/// Builds MSOP packets column by column (the simulator's encoder): feed one
/// firing of 16 ranges at a time; every 24 firings make a packet.
#[derive(Debug, Clone)]
pub struct MsopEncoder {
    pub distance_res_m: f64,
    pkt: MsopPacket,
    firing: usize,
    next_index: u32,
}

impl Default for MsopEncoder {
    fn default() -> Self {
        Self { distance_res_m: DISTANCE_RES_M, pkt: MsopPacket::default(), firing: 0, next_index: 0 }
    }
}

impl MsopEncoder {
    /// Adds one firing. `azimuth_cdeg` is its azimuth (only the block's
    /// first firing's is written); `ranges_m[c]` is the range of wire channel
    /// `c` (`None` or out of range = no return); `time` is the firing time.
    /// Returns a finished packet's bytes every 24 firings.
    pub fn push_firing(&mut self, time: f64, azimuth_cdeg: u16, ranges_m: &[Option<(f64, u8)>; CHANNELS]) -> Option<[u8; PACKET_LEN]> {
        let block = self.firing / FIRINGS_PER_BLOCK;
        let f = self.firing % FIRINGS_PER_BLOCK;
        if self.firing == 0 {
            self.pkt.time = WireTime::from_secs(time);
            self.pkt.lidar_type = 0x01;
            self.pkt.set_temperature_c(35.0);
        }
        if f == 0 {
            self.pkt.blocks[block].azimuth = azimuth_cdeg % 36000;
        }
        for (c, r) in ranges_m.iter().enumerate() {
            self.pkt.blocks[block].firings[f][c] = match r {
                Some((d, i)) if *d >= MIN_RANGE_M && *d <= MAX_RANGE_M => {
                    RawReturn { distance: (d / self.distance_res_m).round().min(65535.0) as u16, intensity: *i }
                }
                _ => RawReturn::default(),
            };
        }
        self.firing += 1;
        if self.firing == BLOCKS * FIRINGS_PER_BLOCK {
            self.firing = 0;
            self.pkt.index = self.next_index;
            self.next_index = self.next_index.wrapping_add(1);
            let mut out = [0u8; PACKET_LEN];
            self.pkt.encode(&mut out);
            Some(out)
        } else {
            None
        }
    }
}
