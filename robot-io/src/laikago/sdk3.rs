//! The packed `HighCmd`/`HighState` of Unitree's unitree_legged_sdk v3.x
//! (Aliengo and A1 generation; v3.x does not support the Laikago, which
//! uses the older laikago_sdk layout in the parent module). Kept because a
//! Laikago upgraded to an Aliengo-class controller speaks it.
//!
//! `HighCmd` (143 bytes, `#pragma pack(1)`, little-endian): levelFlag u8 @0,
//! commVersion u16 @1, robotID u16 @3, SN u32 @5, bandWidth u8 @9, mode u8
//! @10, forwardSpeed f32 @11, sideSpeed @15, rotateSpeed @19, bodyHeight
//! @23, footRaiseHeight @27, yaw @31, pitch @35, roll @39, led[4] (rgb) @43,
//! wirelessRemote[40] @55, AppRemote[40] @95, reserve u32 @135, crc u32 @139.
//!
//! `HighState` (256 bytes): levelFlag @0, commVersion @1, robotID @3, SN @5,
//! bandWidth @9, mode @10, imu {quaternion[4] @11, gyroscope[3] @27,
//! accelerometer[3] @39, rpy[3] @51, temperature i8 @63}, forwardSpeed @64,
//! sideSpeed @68, rotateSpeed @72, bodyHeight @76, updownSpeed @80,
//! forwardPosition @84, sidePosition @88, footPosition2Body[4] @92,
//! footSpeed2Body[4] @140, footForce i16[4] @188, footForceEst i16[4] @196,
//! tick u32 @204, wirelessRemote[40] @208, reserve u32 @248, crc u32 @252.

use super::{check_len, struct_crc, HIGHLEVEL};
use crate::packets::PacketError;
use crate::types::{Pose2, RobotMode, RobotState, Stamp};

pub const HIGH_CMD_LEN: usize = 143;
pub const HIGH_STATE_LEN: usize = 256;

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

