//! A simulated run's description: the world, the people, the sensors and
//! the robot, every field with a default so that the built-in campus needs
//! no file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::camera::SimCameraConfig;
use super::lidar::SimLidarConfig;
use super::peds::CrowdConfig;
use super::robot::SimRobotConfig;
use super::world::WorldSpec;
use crate::error::{Result, RobotIoError};
use crate::laikago::LinkConfig;
use crate::types::Pose2;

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

    /// The whole scenario checked after parsing; the error names the field.
    pub fn validate(&self) -> std::result::Result<(), String> {
        // Below a millisecond a 600 s run would take hours of steps.
        if !(self.step_s >= 1e-3 && self.step_s <= 0.1) {
            return Err(format!("step_s {} must be in [0.001, 0.1]", self.step_s));
        }
        if !(self.duration_s >= 0.0 && self.duration_s.is_finite()) {
            return Err("duration_s must be finite and non-negative".into());
        }
        if self.duration_s / self.step_s > 1e7 {
            return Err(format!("duration_s / step_s = {:.0} steps is over 10 million", self.duration_s / self.step_s));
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
        if !(self.patrol_speed_mps.is_finite() && self.patrol_speed_mps > 0.0 && self.patrol_speed_mps <= 2.0) {
            return Err(format!("patrol_speed_mps {} must be in (0, 2]", self.patrol_speed_mps));
        }
        if ![self.start.x, self.start.y, self.start.yaw].iter().all(|v| v.is_finite()) {
            return Err("start: x, y and yaw must be finite".into());
        }
        let h = self.world.half_extent_m;
        if self.start.x.abs() >= h || self.start.y.abs() >= h {
            return Err(format!("start ({}, {}) is outside the world (half extent {h} m)", self.start.x, self.start.y));
        }
        self.world.validate()?;
        self.crowd.validate()?;
        for (i, s) in self.crowd.hot_spots.iter().flatten().enumerate() {
            if s.center.iter().any(|v| v.abs() > h) {
                return Err(format!("crowd.hot_spots[{i}].center: {:?} lies outside the world (half_extent_m {h})", s.center));
            }
        }
        self.lidar.validate()?;
        self.camera.validate()?;
        self.robot.validate()?;
        self.link.validate()?;
        Ok(())
    }
}

