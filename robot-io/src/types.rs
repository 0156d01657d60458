//! Sensor and command types: plain values in SI units (metres, seconds,
//! radians), frames named in the field names. Right-handed, z up, x forward.
//!
//! Frames: `world` (the map), `robot` (body: x forward, y left, z up, origin
//! on the ground below the body centre), `lidar` (the RS-16's: x forward,
//! y left, z up, at the optical centre's height), camera optical frames
//! (x right, y down, z forward).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Time in seconds on the robot's clock (simulated or wall).
pub type Stamp = f64;

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl CameraIntrinsics {
    /// Square-pixel intrinsics for a horizontal field of view (radians).
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = (width as f64 / 2.0) / (hfov_rad / 2.0).tan();
        Self { width, height, fx, fy: fx, cx: width as f64 / 2.0, cy: height as f64 / 2.0 }
    }
    /// Horizontal field of view in radians.
    pub fn hfov(&self) -> f64 {
        2.0 * ((self.width as f64 / 2.0) / self.fx).atan()
    }
    /// Projects a point in the optical frame (x right, y down, z forward) to
    /// pixels; `None` behind the camera.
    pub fn project(&self, p_optical: &Point3<f64>) -> Option<[f64; 2]> {
        if p_optical.z <= 1e-6 {
            return None;
        }
        Some([self.fx * p_optical.x / p_optical.z + self.cx, self.fy * p_optical.y / p_optical.z + self.cy])
    }
}

/// One camera of the rig: intrinsics and where it sits on the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub id: u8,
    pub name: String,
    pub intrinsics: CameraIntrinsics,
    /// Maps a point in the robot body frame (x forward, y left, z up) into the
    /// camera's optical frame (x right, y down, z forward).
    pub camera_from_robot: Isometry3<f64>,
}

impl CameraInfo {
    /// A camera at `mount_xyz` on the body looking along `yaw` (radians, CCW
    /// from forward), level.
    pub fn looking_at_yaw(id: u8, name: &str, intrinsics: CameraIntrinsics, mount_xyz: [f64; 3], yaw: f64) -> Self {
        // robot_from_camera: optical z (forward) = body direction yaw,
        // optical x (right) = yaw - 90deg, optical y (down) = -z.
        let fwd = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let right = Vector3::new(yaw.sin(), -yaw.cos(), 0.0);
        let down = Vector3::new(0.0, 0.0, -1.0);
        let rot = nalgebra::Rotation3::from_basis_unchecked(&[right, down, fwd]);
        let robot_from_camera = Isometry3::from_parts(
            Translation3::new(mount_xyz[0], mount_xyz[1], mount_xyz[2]),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        Self { id, name: name.to_string(), intrinsics, camera_from_robot: robot_from_camera.inverse() }
    }
}

/// The default rig: four cameras at 90-degree spacing (front, left, back,
/// right), 80-degree horizontal field of view, 640x480, 0.5 m above the body
/// origin.
pub fn default_camera_rig() -> Vec<CameraInfo> {
    let intr = CameraIntrinsics::from_hfov(640, 480, 80f64.to_radians());
    ["front", "left", "back", "right"]
        .iter()
        .enumerate()
        .map(|(i, name)| CameraInfo::looking_at_yaw(i as u8, name, intr, [0.0, 0.0, 0.5], i as f64 * std::f64::consts::FRAC_PI_2))
        .collect()
}

/// Height of the RS-16's optical centre above the robot frame's origin
/// (the ground), as mounted on the Laikago and in the simulator.
pub const LIDAR_HEIGHT_M: f64 = 0.75;

/// Where the LiDAR sits on the robot: maps lidar-frame points into the
/// robot frame (level, facing forward).
pub fn robot_from_lidar() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, LIDAR_HEIGHT_M)
}

/// Pixel layout of a frame's image data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PixelFormat {
    Rgb8,
}

/// A timestamped camera frame. `pixels` is empty for a simulated camera that
/// gives ground-truth boxes only.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    pub stamp: Stamp,
    pub camera: CameraInfo,
    pub format: PixelFormat,
    pub pixels: Vec<u8>,
    /// Ground-truth person boxes (simulator only; empty from a real camera).
    pub truth_boxes: Vec<PersonBox>,
}

/// An axis-aligned box in pixels around a person, `[x_min, y_min, x_max, y_max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PersonBox {
    pub person_id: u32,
    pub bbox_px: [f64; 4],
    /// Fraction of the body's sample rays that reached it unoccluded (0..1).
    pub visible_fraction: f64,
}

/// One LiDAR return in the sensor frame (x forward, y left, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LidarPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub intensity: u8,
    /// Ring index 0..15, ordered by elevation from lowest (-15 deg) up.
    pub ring: u8,
    /// Horizontal angle of the firing in radians, 0..2pi, as the sensor
    /// reports it (clockwise seen from above).
    pub azimuth: f32,
    /// Time of the firing, seconds on the sensor's clock.
    pub time: f64,
}

/// A full 360-degree LiDAR sweep.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LidarSweep {
    /// Time of the first firing in the sweep.
    pub stamp: Stamp,
    pub points: Vec<LidarPoint>,
}

/// A planar pose: position in metres and heading in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    /// As a 3D isometry at height `z`.
    pub fn to_isometry(&self, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(self.x, self.y, z), UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw))
    }
}

/// Walking mode of the Laikago high-level controller (the SDK's `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RobotMode {
    /// 0: idle, default stand.
    #[default]
    Idle,
    /// 1: forced stand (body height and attitude controlled).
    ForceStand,
    /// 2: walk continuously at the commanded velocity.
    Walk,
}

impl RobotMode {
    pub fn to_wire(self) -> u8 {
        match self {
            Self::Idle => 0,
            Self::ForceStand => 1,
            Self::Walk => 2,
        }
    }
    pub fn from_wire(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Idle),
            1 => Some(Self::ForceStand),
            2 => Some(Self::Walk),
            _ => None,
        }
    }
}

/// A velocity command in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VelocityCommand {
    pub stamp: Stamp,
    /// m/s along body x.
    pub forward: f64,
    /// m/s along body y (left positive).
    pub side: f64,
    /// rad/s about body z (CCW positive).
    pub yaw_rate: f64,
    pub mode: RobotMode,
    /// Body height offset from nominal, metres.
    pub body_height: f64,
}

/// What the robot reports back.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotState {
    pub stamp: Stamp,
    pub mode: RobotMode,
    /// Measured body velocity (body frame): forward m/s, side m/s, yaw rad/s.
    pub forward: f64,
    pub side: f64,
    pub yaw_rate: f64,
    pub body_height: f64,
    /// Odometry pose (integrated, drifts on a real robot).
    pub pose_odom_from_robot: Pose2,
    /// IMU roll, pitch, yaw in radians.
    pub rpy: [f64; 3],
    /// Controller tick, microseconds.
    pub tick_us: u32,
}
