//! The robot's configuration, `robot.toml`: the camera rig (intrinsics,
//! distortion, mounting), the LiDAR's mounting and addresses, the Laikago
//! link's addresses and limits, the safety distances, the social distances
//! and the person-height prior. Every field has a default: the paper's
//! robot. `sheepdog config --print-defaults` prints them all.

use std::net::{IpAddr, SocketAddr};
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use sheepdog_perception::social_graph::SocialGraphConfig;
use sheepdog_robot_io::laikago::LinkConfig;
use sheepdog_robot_io::types::{CameraInfo, CameraIntrinsics, Pose2};
use sheepdog_safety::SafetyConfig;

use crate::MissionError;

/// One camera of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CameraConfig {
    pub name: String,
    pub width_px: u32,
    pub height_px: u32,
    /// Horizontal field of view, degrees (square pixels, centred principal
    /// point); `fx_px` etc. override it when given.
    pub hfov_deg: f64,
    pub fx_px: Option<f64>,
    pub fy_px: Option<f64>,
    pub cx_px: Option<f64>,
    pub cy_px: Option<f64>,
    /// Brown-Conrady k1 k2 p1 p2 k3.
    pub distortion: [f64; 5],
    /// Optical centre on the body, metres (robot frame, origin on the ground).
    pub mount_xyz_m: [f64; 3],
    /// Viewing direction, degrees counter-clockwise from forward.
    pub yaw_deg: f64,
    /// Where frames come from on the real robot: `v4l2:/dev/videoN`,
    /// `dir:PATH` (an image directory), `video:FILE|URL` (a video file or
    /// RTSP stream through ffmpeg), or `udp:HOST:PORT` (box frames, as the
    /// simulator's server sends them).
    pub source: String,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            name: "front".into(),
            width_px: 640,
            height_px: 480,
            hfov_deg: 80.0,
            fx_px: None,
            fy_px: None,
            cx_px: None,
            cy_px: None,
            distortion: [0.0; 5],
            mount_xyz_m: [0.0, 0.0, 0.5],
            yaw_deg: 0.0,
            source: "v4l2:/dev/video0".into(),
        }
    }
}

/// The RS-16: where it sits and where its packets come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LidarConfig {
    /// Optical centre on the body, metres (level, facing forward).
    pub mount_xyz_m: [f64; 3],
    /// The host address the sensor sends to (bind here, not 0.0.0.0).
    pub bind_ip: IpAddr,
    pub msop_port: u16,
    pub difop_port: u16,
    /// Packets from any other address are dropped.
    pub sensor_ip: IpAddr,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            mount_xyz_m: [0.0, 0.0, sheepdog_robot_io::types::LIDAR_HEIGHT_M],
            bind_ip: [192, 168, 1, 102].into(),
            msop_port: sheepdog_robot_io::rs16::MSOP_PORT,
            difop_port: sheepdog_robot_io::rs16::DIFOP_PORT,
            sensor_ip: [192, 168, 1, 200].into(),
        }
    }
}

/// The Laikago's high-level UDP link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LaikagoNetConfig {
    /// This computer's end (the SDK's client port 8008).
    pub local: SocketAddr,
    /// The robot's controller (the SDK's 192.168.123.10:8007).
    pub robot: SocketAddr,
    /// Send rate, the zero-velocity watchdog, the clamping limits.
    pub link: LinkConfig,
}

impl Default for LaikagoNetConfig {
    fn default() -> Self {
        use sheepdog_robot_io::laikago::{CLIENT_PORT, SERVER_IP, SERVER_PORT};
        Self { local: SocketAddr::from(([192, 168, 123, 162], CLIENT_PORT)), robot: SocketAddr::from((SERVER_IP, SERVER_PORT)), link: LinkConfig::default() }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobotConfig {
    pub cameras: Vec<CameraConfig>,
    pub lidar: LidarConfig,
    pub laikago: LaikagoNetConfig,
    pub safety: SafetyConfig,
    /// Danger (1 m) and warning (2 m) distances between people, the crowd rule.
    pub social: SocialGraphConfig,
    /// The person-height prior of the visual range estimate, metres.
    pub person_height_m: f64,
    /// The keep-your-distance cue: range, hold-off, text.
    pub voice: crate::voice::VoiceConfig,
    /// `sheepdog run` refuses to start when a sensor or the link has not
    /// answered within this time, seconds.
    pub startup_timeout_s: f64,
    /// The robot's pose in the world when odometry starts.
    pub start_pose: Pose2,
    /// Patrol waypoints (world frame) and cruise speed.
    pub patrol: Vec<[f64; 2]>,
    pub patrol_speed_mps: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        let cameras = ["front", "left", "back", "right"]
            .iter()
            .enumerate()
            .map(|(i, name)| CameraConfig { name: (*name).into(), yaw_deg: 90.0 * i as f64, source: format!("v4l2:/dev/video{i}"), ..CameraConfig::default() })
            .collect();
        let world = sheepdog_robot_io::sim::Scenario::default();
        Self {
            cameras,
            lidar: LidarConfig::default(),
            laikago: LaikagoNetConfig::default(),
            safety: SafetyConfig::default(),
            social: SocialGraphConfig::default(),
            person_height_m: sheepdog_perception::person_position::PositionConfig::default().person_height_m,
            voice: crate::voice::VoiceConfig::default(),
            startup_timeout_s: 5.0,
            start_pose: world.start,
            patrol: world.world.patrol,
            patrol_speed_mps: world.patrol_speed_mps,
        }
    }
}

impl RobotConfig {
    /// Reads and validates a `robot.toml`; every key optional.
    pub fn load(path: &Path) -> Result<Self, MissionError> {
        let err = |what: String| MissionError::Config { path: path.to_path_buf(), what };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let cfg: RobotConfig = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        cfg.validate().map_err(err)?;
        Ok(cfg)
    }

    /// Every value in its range; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |v: f64, what: &str| if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{what} = {v} must be a positive number")) };
        if self.cameras.is_empty() {
            return Err("cameras: the rig needs at least one camera".into());
        }
        for (i, c) in self.cameras.iter().enumerate() {
            let at = |f: &str| format!("cameras[{i}] ({}).{f}", c.name);
            if c.width_px == 0 || c.height_px == 0 || c.width_px > 8192 || c.height_px > 8192 {
                return Err(format!("{} must be 1..8192 pixels", at("width_px/height_px")));
            }
            if !(c.hfov_deg > 1.0 && c.hfov_deg < 179.0) {
                return Err(format!("{} = {} must be in (1, 179) degrees", at("hfov_deg"), c.hfov_deg));
            }
            for (v, f) in [(c.fx_px, "fx_px"), (c.fy_px, "fy_px")] {
                if let Some(v) = v {
                    positive(v, &at(f))?;
                }
            }
            if c.mount_xyz_m.iter().chain(&c.distortion).chain(&[c.yaw_deg]).any(|v| !v.is_finite()) {
                return Err(format!("{} must be finite", at("mount_xyz_m/distortion/yaw_deg")));
            }
        }
        if self.lidar.mount_xyz_m.iter().any(|v| !v.is_finite()) {
            return Err("lidar.mount_xyz_m must be finite".into());
        }
        positive(self.laikago.link.rate_hz, "laikago.link.rate_hz")?;
        positive(self.laikago.link.watchdog_s, "laikago.link.watchdog_s")?;
        if self.laikago.link.watchdog_s > 1.0 {
            return Err(format!("laikago.link.watchdog_s = {} must be at most 1 s", self.laikago.link.watchdog_s));
        }
        self.safety.validate().map_err(|e| format!("safety: {e}"))?;
        positive(self.social.danger_m, "social.danger_m")?;
        if !(self.social.warning_m.is_finite() && self.social.warning_m >= self.social.danger_m) {
            return Err(format!("social.warning_m = {} must be at least social.danger_m", self.social.warning_m));
        }
        if !(self.person_height_m > 0.5 && self.person_height_m < 2.5) {
            return Err(format!("person_height_m = {} must be in (0.5, 2.5) metres", self.person_height_m));
        }
        positive(self.startup_timeout_s, "startup_timeout_s")?;
        positive(self.voice.cue_range_m, "voice.cue_range_m")?;
        if !(self.voice.hold_off_s.is_finite() && self.voice.hold_off_s >= 0.0) {
            return Err(format!("voice.hold_off_s = {} must be a non-negative number", self.voice.hold_off_s));
        }
        positive(self.patrol_speed_mps, "patrol_speed_mps")?;
        if self.patrol.iter().flatten().chain(&[self.start_pose.x, self.start_pose.y, self.start_pose.yaw]).any(|v| !v.is_finite()) {
            return Err("patrol / start_pose must be finite".into());
        }
        Ok(())
    }

    /// The camera rig as robot-io describes it (camera ids in order).
    pub fn camera_rig(&self) -> Vec<CameraInfo> {
        self.cameras
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut intr = CameraIntrinsics::from_hfov(c.width_px, c.height_px, c.hfov_deg.to_radians());
                intr.fx = c.fx_px.unwrap_or(intr.fx);
                intr.fy = c.fy_px.unwrap_or(intr.fy);
                intr.cx = c.cx_px.unwrap_or(intr.cx);
                intr.cy = c.cy_px.unwrap_or(intr.cy);
                CameraInfo::looking_at_yaw(i as u8, &c.name, intr, c.mount_xyz_m, c.yaw_deg.to_radians())
            })
            .collect()
    }

    /// Where the LiDAR sits on the robot.
    pub fn robot_from_lidar(&self) -> Isometry3<f64> {
        let [x, y, z] = self.lidar.mount_xyz_m;
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
    }

    /// The configuration that talks to `sheepdog sim --serve` on loopback
    /// (its endpoints' defaults).
    pub fn for_served_sim(endpoints: &sheepdog_robot_io::sim::ServeEndpoints) -> Self {
        let mut cfg = RobotConfig::default();
        let lo: IpAddr = [127, 0, 0, 1].into();
        for (c, to) in cfg.cameras.iter_mut().zip(&endpoints.cameras_to) {
            c.source = format!("udp:{to}");
        }
        cfg.lidar = LidarConfig { bind_ip: lo, msop_port: endpoints.msop_to.port(), difop_port: endpoints.difop_to.port(), sensor_ip: lo, ..cfg.lidar };
        cfg.laikago.local = SocketAddr::new(lo, 18008);
        cfg.laikago.robot = endpoints.laikago;
        cfg
    }

    /// What the real robot's drivers need, from this configuration.
    pub fn real_robot_setup(&self, step_s: f64) -> Result<sheepdog_robot_io::real::RealRobotSetup, String> {
        use sheepdog_robot_io::real::CameraSource;
        let cameras = self
            .camera_rig()
            .into_iter()
            .zip(&self.cameras)
            .map(|(info, c)| CameraSource::parse(&c.source).map(|s| (info, s)).map_err(|e| format!("cameras ({}): {e}", c.name)))
            .collect::<Result<_, _>>()?;
        Ok(sheepdog_robot_io::real::RealRobotSetup {
            link_local: self.laikago.local,
            link_robot: self.laikago.robot,
            link: self.laikago.link,
            lidar_msop: SocketAddr::new(self.lidar.bind_ip, self.lidar.msop_port),
            lidar_difop: SocketAddr::new(self.lidar.bind_ip, self.lidar.difop_port),
            lidar_sensor: Some(self.lidar.sensor_ip),
            cameras,
            step_s,
            cue_dir: self.voice.cue_dir.clone(),
        })
    }

    /// The whole file with every default, as `config --print-defaults` prints it.
    pub fn defaults_toml() -> Result<String, toml::ser::Error> {
        toml::to_string_pretty(&RobotConfig::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_rig_is_the_simulators_rig() {
        let cfg = RobotConfig::default();
        cfg.validate().unwrap();
        assert_eq!(cfg.camera_rig(), sheepdog_robot_io::types::default_camera_rig());
        assert_eq!(cfg.robot_from_lidar(), sheepdog_robot_io::types::robot_from_lidar());
        assert_eq!((cfg.social.danger_m, cfg.social.warning_m), (1.0, 2.0));
    }

    #[test]
    fn printed_defaults_parse_back_to_the_defaults() {
        let text = RobotConfig::defaults_toml().unwrap();
        let back: RobotConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, RobotConfig::default());
    }

    #[test]
    fn bad_values_name_their_field() {
        let dir = std::env::temp_dir().join(format!("sheepdog-robot-toml-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (text, needle) in [
            ("person_height_m = -1.0", "person_height_m"),
            ("[social]\ndanger_m = 3.0\nwarning_m = 2.0", "social.warning_m"),
            ("[laikago.link]\nwatchdog_s = inf", "laikago.link.watchdog_s"),
            ("[[cameras]]\nname = \"x\"\nhfov_deg = 200.0", "cameras[0] (x).hfov_deg"),
            ("cameras = []", "at least one camera"),
            ("startup_timeout_s = \"soon\"", "startup_timeout_s"),
        ] {
            let path = dir.join("robot.toml");
            std::fs::write(&path, text).unwrap();
            let e = RobotConfig::load(&path).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("robot.toml"), "{text}: {e}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
