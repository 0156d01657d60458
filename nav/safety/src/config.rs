//! The safety layer's parameters, defaulting to the paper's robot (a Unitree
//! Laikago seen as a disc, an RS-16 at 10 Hz, four cameras).

use serde::{Deserialize, Serialize};

use crate::SafetyError;

/// Every distance in metres, speed in m/s or rad/s, time in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SafetyConfig {
    /// The Laikago's footprint as a disc about the robot frame's origin.
    pub robot_radius_m: f64,
    /// Extra half-width of the corridor swept ahead: corridor half-width is
    /// `robot_radius_m + lateral_margin_m`.
    pub lateral_margin_m: f64,
    /// The nearest return ahead (beyond the footprint) closer than this
    /// zeroes the translation; rotation in place stays allowed.
    pub stop_distance_m: f64,
    /// Between stop and slow distance the translation is scaled down linearly
    /// (0 at `stop_distance_m`, 1 at `slow_distance_m`).
    pub slow_distance_m: f64,
    /// Returns lower than this above the ground (robot frame z) are kerbs,
    /// steps or the ground itself: the legs step over them.
    pub min_obstacle_height_m: f64,
    /// Returns higher than this (robot height plus margin) pass overhead.
    pub max_obstacle_height_m: f64,
    /// A tracked person within this distance of the robot caps the speed.
    pub person_slow_distance_m: f64,
    /// The translation speed cap near people.
    pub person_speed_limit_mps: f64,
    /// Absolute limits of the body velocity.
    pub max_forward_mps: f64,
    pub max_side_mps: f64,
    pub max_yaw_rate: f64,
    /// Watchdogs: a sensor silent for longer than this stops the robot.
    pub lidar_timeout_s: f64,
    pub state_timeout_s: f64,
    pub camera_timeout_s: f64,
    /// A planner command older than this stops the robot.
    pub command_timeout_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.35,
            lateral_margin_m: 0.10,
            stop_distance_m: 0.5,
            slow_distance_m: 1.5,
            min_obstacle_height_m: 0.30,
            max_obstacle_height_m: 1.0,
            person_slow_distance_m: 1.5,
            person_speed_limit_mps: 0.3,
            max_forward_mps: 0.8,
            max_side_mps: 0.4,
            max_yaw_rate: 1.5,
            lidar_timeout_s: 0.3,
            state_timeout_s: 0.3,
            camera_timeout_s: 1.0,
            command_timeout_s: 0.3,
        }
    }
}

impl SafetyConfig {
    /// Corridor half-width swept along the direction of travel.
    pub fn corridor_half_width_m(&self) -> f64 {
        self.robot_radius_m + self.lateral_margin_m
    }

    /// Checks that every value is finite and in range; the error names the
    /// first offending field.
    pub fn validate(&self) -> Result<(), SafetyError> {
        let err = |field, value, what| Err(SafetyError::Config { field, value, what });
        for (field, value) in self.fields() {
            if !value.is_finite() {
                return err(field, value, "must be finite");
            }
        }
        for (field, value) in self.fields() {
            let may_be_zero = matches!(field, "lateral_margin_m" | "min_obstacle_height_m" | "person_slow_distance_m");
            if value < 0.0 || (value == 0.0 && !may_be_zero) {
                return err(field, value, if may_be_zero { "must not be negative" } else { "must be positive" });
            }
        }
        if self.slow_distance_m < self.stop_distance_m {
            return err("slow_distance_m", self.slow_distance_m, "must not be below stop_distance_m");
        }
        if self.max_obstacle_height_m <= self.min_obstacle_height_m {
            return err("max_obstacle_height_m", self.max_obstacle_height_m, "must be above min_obstacle_height_m");
        }
        Ok(())
    }

    /// Every field with its name, for validation.
    fn fields(&self) -> [(&'static str, f64); 15] {
        [
            ("robot_radius_m", self.robot_radius_m),
            ("lateral_margin_m", self.lateral_margin_m),
            ("stop_distance_m", self.stop_distance_m),
            ("slow_distance_m", self.slow_distance_m),
            ("min_obstacle_height_m", self.min_obstacle_height_m),
            ("max_obstacle_height_m", self.max_obstacle_height_m),
            ("person_slow_distance_m", self.person_slow_distance_m),
            ("person_speed_limit_mps", self.person_speed_limit_mps),
            ("max_forward_mps", self.max_forward_mps),
            ("max_side_mps", self.max_side_mps),
            ("max_yaw_rate", self.max_yaw_rate),
            ("lidar_timeout_s", self.lidar_timeout_s),
            ("state_timeout_s", self.state_timeout_s),
            ("camera_timeout_s", self.camera_timeout_s),
            ("command_timeout_s", self.command_timeout_s),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_robot_and_valid() {
        let c = SafetyConfig::default();
        c.validate().unwrap();
        assert_eq!((c.robot_radius_m, c.lateral_margin_m, c.stop_distance_m, c.slow_distance_m), (0.35, 0.10, 0.5, 1.5));
        assert_eq!((c.max_forward_mps, c.max_side_mps, c.max_yaw_rate), (0.8, 0.4, 1.5));
        assert!((c.corridor_half_width_m() - 0.45).abs() < 1e-12);
    }

    #[test]
    fn validate_names_the_field() {
        type Spoil = fn(&mut SafetyConfig);
        let cases: [(Spoil, &str); 6] = [
            (|c| c.robot_radius_m = f64::NAN, "robot_radius_m"),
            (|c| c.stop_distance_m = 0.0, "stop_distance_m"),
            (|c| c.slow_distance_m = 0.4, "slow_distance_m"),
            (|c| c.max_obstacle_height_m = 0.2, "max_obstacle_height_m"),
            (|c| c.camera_timeout_s = -1.0, "camera_timeout_s"),
            (|c| c.max_yaw_rate = f64::INFINITY, "max_yaw_rate"),
        ];
        for (spoil, name) in cases {
            let mut c = SafetyConfig::default();
            spoil(&mut c);
            match c.validate() {
                Err(SafetyError::Config { field, .. }) => assert_eq!(field, name),
                other => panic!("{name}: expected a config error, got {other:?}"),
            }
            assert!(c.validate().unwrap_err().to_string().contains(name));
        }
        let mut c = SafetyConfig { lateral_margin_m: 0.0, min_obstacle_height_m: 0.0, ..Default::default() };
        c.validate().unwrap();
        c.slow_distance_m = c.stop_distance_m;
        c.validate().unwrap();
    }

    #[test]
    fn partial_toml_keeps_the_other_defaults() {
        let c: SafetyConfig = toml::from_str("stop_distance_m = 0.7\nmax_forward_mps = 0.5\n").unwrap();
        assert_eq!(c.stop_distance_m, 0.7);
        assert_eq!(c.max_forward_mps, 0.5);
        assert_eq!(c.slow_distance_m, 1.5);
        assert_eq!(c.robot_radius_m, 0.35);
    }
}
