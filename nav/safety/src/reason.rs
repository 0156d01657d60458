//! Why the safety layer changed a command, and what it did.

use serde::{Deserialize, Serialize};

/// Why a command was changed. Ordered so that a verdict's reasons print in a
/// stable order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Reason {
    /// A return in the corridor ahead is closer than the stop distance.
    ObstacleStop,
    /// A return in the corridor ahead is between stop and slow distance.
    ObstacleSlow,
    /// A tracked person is within the person slow distance.
    PersonNear,
    /// No LiDAR sweep for longer than its timeout (or never).
    LidarTimeout,
    /// No robot state for longer than its timeout (or never).
    StateTimeout,
    /// A camera silent for longer than its timeout (or never heard).
    CameraTimeout,
    /// The planner's command is older than its timeout.
    CommandTimeout,
    /// The command exceeded an absolute speed limit and was scaled down.
    SpeedLimit,
    /// The operator asked for a stop (signal or stop file).
    OperatorStop,
    /// The command held a NaN or infinite value.
    InvalidCommand,
}

impl Reason {
    /// Every reason, in order.
    pub const ALL: [Reason; 10] = [
        Self::ObstacleStop,
        Self::ObstacleSlow,
        Self::PersonNear,
        Self::LidarTimeout,
        Self::StateTimeout,
        Self::CameraTimeout,
        Self::CommandTimeout,
        Self::SpeedLimit,
        Self::OperatorStop,
        Self::InvalidCommand,
    ];

    /// snake_case name, used as the report's JSON keys.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ObstacleStop => "obstacle_stop",
            Self::ObstacleSlow => "obstacle_slow",
            Self::PersonNear => "person_near",
            Self::LidarTimeout => "lidar_timeout",
            Self::StateTimeout => "state_timeout",
            Self::CameraTimeout => "camera_timeout",
            Self::CommandTimeout => "command_timeout",
            Self::SpeedLimit => "speed_limit",
            Self::OperatorStop => "operator_stop",
            Self::InvalidCommand => "invalid_command",
        }
    }

    /// Whether this reason zeroes the whole command (rotation included).
    /// An obstacle stop zeroes the translation only: the disc may still turn
    /// in place.
    pub fn is_full_stop(&self) -> bool {
        matches!(
            self,
            Self::LidarTimeout | Self::StateTimeout | Self::CameraTimeout | Self::CommandTimeout | Self::OperatorStop | Self::InvalidCommand
        )
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the safety layer did to a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Action {
    /// Sent as the planner made it.
    Pass,
    /// Speed reduced (absolute limit, person near, obstacle in the slow zone),
    /// direction kept.
    Slow,
    /// Translation zeroed (and, for every reason but an obstacle stop, the
    /// rotation too).
    Stop,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_snake_case_and_unique() {
        let names: std::collections::BTreeSet<_> = Reason::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(names.len(), Reason::ALL.len());
        assert_eq!(Reason::ObstacleStop.name(), "obstacle_stop");
        assert_eq!(Reason::CameraTimeout.to_string(), "camera_timeout");
        for n in names {
            assert!(n.chars().all(|c| c.is_ascii_lowercase() || c == '_'), "{n}");
        }
    }

    #[test]
    fn only_an_obstacle_stop_keeps_the_rotation() {
        let kept: Vec<_> = Reason::ALL.iter().filter(|r| !r.is_full_stop()).collect();
        assert_eq!(kept, [&Reason::ObstacleStop, &Reason::ObstacleSlow, &Reason::PersonNear, &Reason::SpeedLimit]);
    }
}
