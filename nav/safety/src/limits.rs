//! Absolute limits and the small command transforms every rule is built from.
//! Translation is always scaled as a vector, so the robot keeps the direction
//! the planner chose and only goes slower.

use sheepdog_robot_io::types::VelocityCommand;

use crate::SafetyConfig;

/// Whether every number in the command is finite.
pub fn is_finite(cmd: &VelocityCommand) -> bool {
    [cmd.forward, cmd.side, cmd.yaw_rate, cmd.body_height].iter().all(|v| v.is_finite())
}

/// Translation speed in m/s.
pub fn translation_speed(cmd: &VelocityCommand) -> f64 {
    cmd.forward.hypot(cmd.side)
}

/// The command scaled into the absolute limits: translation as a vector (by
/// the one factor that brings both components within their limits), yaw rate
/// clamped. A final per-component clamp guards against rounding.
pub fn clamp_to_limits(cmd: &VelocityCommand, config: &SafetyConfig) -> VelocityCommand {
    let ratio = |v: f64, max: f64| if v.abs() > max { max / v.abs() } else { 1.0 };
    let s = ratio(cmd.forward, config.max_forward_mps).min(ratio(cmd.side, config.max_side_mps));
    VelocityCommand {
        forward: (cmd.forward * s).clamp(-config.max_forward_mps, config.max_forward_mps),
        side: (cmd.side * s).clamp(-config.max_side_mps, config.max_side_mps),
        yaw_rate: cmd.yaw_rate.clamp(-config.max_yaw_rate, config.max_yaw_rate),
        ..*cmd
    }
}

/// Translation multiplied by `factor` (0..1), rotation kept.
pub fn scale_translation(cmd: &VelocityCommand, factor: f64) -> VelocityCommand {
    if factor >= 1.0 {
        return *cmd;
    }
    let f = factor.max(0.0);
    VelocityCommand { forward: cmd.forward * f, side: cmd.side * f, ..*cmd }
}

/// Translation speed capped at `max_speed_mps`, direction and rotation kept.
pub fn cap_translation(cmd: &VelocityCommand, max_speed_mps: f64) -> VelocityCommand {
    let speed = translation_speed(cmd);
    if speed > max_speed_mps {
        scale_translation(cmd, max_speed_mps / speed)
    } else {
        *cmd
    }
}

/// The stop command: zero velocity in the planner's mode (a walking robot
/// marks time, a standing one keeps standing; never a switch to Idle), a
/// non-finite body height replaced by the nominal one.
pub fn zero_velocity(cmd: &VelocityCommand) -> VelocityCommand {
    let body_height = if cmd.body_height.is_finite() { cmd.body_height } else { 0.0 };
    VelocityCommand { forward: 0.0, side: 0.0, yaw_rate: 0.0, body_height, ..*cmd }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_robot_io::types::RobotMode;

    fn cmd(forward: f64, side: f64, yaw_rate: f64) -> VelocityCommand {
        VelocityCommand { stamp: 1.0, forward, side, yaw_rate, mode: RobotMode::Walk, body_height: 0.02 }
    }

    #[test]
    fn nan_or_inf_anywhere_is_invalid() {
        assert!(is_finite(&cmd(0.5, 0.1, 0.2)));
        assert!(!is_finite(&cmd(f64::NAN, 0.0, 0.0)));
        assert!(!is_finite(&cmd(0.0, f64::INFINITY, 0.0)));
        assert!(!is_finite(&VelocityCommand { body_height: f64::NAN, ..cmd(0.0, 0.0, 0.0) }));
    }

    #[test]
    fn limits_scale_the_translation_as_a_vector() {
        let c = SafetyConfig::default();
        // 1.6 forward, 0.2 side: forward over its 0.8 limit by 2x -> both halved.
        let out = clamp_to_limits(&cmd(1.6, 0.2, 0.0), &c);
        assert_eq!((out.forward, out.side), (0.8, 0.1));
        // Side over 0.4 by 4x, forward 0.4 -> 0.1 forward, -0.4 side.
        let out = clamp_to_limits(&cmd(0.4, -1.6, 3.0), &c);
        assert!((out.forward - 0.1).abs() < 1e-12 && out.side == -0.4);
        assert_eq!(out.yaw_rate, 1.5);
        assert_eq!(clamp_to_limits(&cmd(-2.0, 0.0, -9.0), &c).forward, -0.8);
        assert_eq!(clamp_to_limits(&cmd(-2.0, 0.0, -9.0), &c).yaw_rate, -1.5);
        let within = cmd(0.5, 0.3, 1.0);
        assert_eq!(clamp_to_limits(&within, &c), within);
    }

    #[test]
    fn scale_and_cap_keep_direction_and_rotation() {
        let s = scale_translation(&cmd(0.6, -0.2, 0.7), 0.5);
        assert_eq!((s.forward, s.side, s.yaw_rate), (0.3, -0.1, 0.7));
        assert_eq!(scale_translation(&cmd(0.6, 0.0, 0.0), -1.0).forward, 0.0);
        let c = cap_translation(&cmd(0.6, 0.8, 0.4), 0.3);
        assert!((c.forward - 0.18).abs() < 1e-12 && (c.side - 0.24).abs() < 1e-12 && c.yaw_rate == 0.4);
        assert_eq!(cap_translation(&cmd(0.2, 0.0, 0.0), 0.3), cmd(0.2, 0.0, 0.0));
    }

    #[test]
    fn zero_velocity_keeps_mode_stamp_and_height() {
        let z = zero_velocity(&cmd(0.6, 0.1, 0.3));
        assert_eq!(z, VelocityCommand { stamp: 1.0, forward: 0.0, side: 0.0, yaw_rate: 0.0, mode: RobotMode::Walk, body_height: 0.02 });
        let stand = VelocityCommand { mode: RobotMode::ForceStand, body_height: f64::NAN, ..cmd(f64::NAN, 0.0, 0.0) };
        let z = zero_velocity(&stand);
        assert_eq!((z.mode, z.body_height, z.forward), (RobotMode::ForceStand, 0.0, 0.0));
    }
}
