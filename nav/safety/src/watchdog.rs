//! Watchdogs: a sensor that has gone silent (or was never heard) stops the
//! robot, as does a planner command that is too old. Every comparison is
//! written so that a NaN time counts as silent.

use crate::{SafetyConfig, SafetyInputs};

/// Whether a source last heard at `last_s` is silent at `now_s`: never heard,
/// or heard longer than `timeout_s` ago.
pub fn is_silent(last_s: Option<f64>, now_s: f64, timeout_s: f64) -> bool {
    match last_s {
        None => true,
        Some(t) => {
            // False for a NaN anywhere: unknown age counts as silence.
            let fresh = now_s - t <= timeout_s;
            !fresh
        }
    }
}

/// Whether the planner's command, made at `stamp_s`, is older than
/// `timeout_s` at `now_s`.
pub fn command_expired(stamp_s: f64, now_s: f64, timeout_s: f64) -> bool {
    is_silent(Some(stamp_s), now_s, timeout_s)
}

/// The sensors that are silent this tick.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SilentSensors {
    pub lidar: bool,
    pub state: bool,
    /// Indices into `SafetyInputs::last_camera_s`.
    pub cameras: Vec<usize>,
}

impl SilentSensors {
    pub fn any_camera(&self) -> bool {
        !self.cameras.is_empty()
    }
}

/// Checks every sensor's watchdog.
pub fn silent_sensors(inputs: &SafetyInputs<'_>, config: &SafetyConfig) -> SilentSensors {
    let now = inputs.now_s;
    SilentSensors {
        lidar: is_silent(inputs.last_sweep_s, now, config.lidar_timeout_s),
        state: is_silent(inputs.last_state_s, now, config.state_timeout_s),
        cameras: inputs.last_camera_s.iter().enumerate().filter(|(_, t)| is_silent(**t, now, config.camera_timeout_s)).map(|(i, _)| i).collect(),
    }
}

/// How long a source has been silent, for the logs ("never" when unheard).
pub fn silence(last_s: Option<f64>, now_s: f64) -> String {
    match last_s {
        Some(t) => format!("{:.3} s", now_s - t),
        None => "never heard".to_string(),
    }
}

/// A camera's name for the logs: its configured name, or its index.
pub fn camera_name(names: &[String], index: usize) -> String {
    names.get(index).cloned().unwrap_or_else(|| format!("camera {index}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn silent_after_the_timeout_or_never_heard() {
        assert!(is_silent(None, 10.0, 0.3));
        assert!(!is_silent(Some(9.8), 10.0, 0.3));
        assert!(!is_silent(Some(9.75), 10.0, 0.25), "exactly the timeout is still fresh");
        assert!(is_silent(Some(9.6), 10.0, 0.3));
        assert!(!is_silent(Some(10.5), 10.0, 0.3), "a stamp from the future is not silence");
        assert!(is_silent(Some(f64::NAN), 10.0, 0.3));
        assert!(is_silent(Some(9.9), f64::NAN, 0.3));
    }

    #[test]
    fn command_expires_after_its_timeout() {
        assert!(!command_expired(9.8, 10.0, 0.3));
        assert!(command_expired(9.69, 10.0, 0.3));
        assert!(command_expired(f64::NAN, 10.0, 0.3));
    }

    #[test]
    fn silent_sensors_lists_each_silent_camera() {
        let names: Vec<String> = ["front", "left", "back", "right"].iter().map(|s| s.to_string()).collect();
        let cams = [Some(9.5), None, Some(8.9), Some(10.0)];
        let inputs = SafetyInputs {
            now_s: 10.0,
            last_sweep_s: Some(9.6),
            last_state_s: Some(9.95),
            last_camera_s: &cams,
            camera_names: &names,
            sweep_robot: &[],
            people_robot: &[],
            operator_stop: false,
        };
        let s = silent_sensors(&inputs, &SafetyConfig::default());
        assert_eq!(s, SilentSensors { lidar: true, state: false, cameras: vec![1, 2] });
        assert_eq!(camera_name(&names, 2), "back");
        assert_eq!(camera_name(&names, 7), "camera 7");
        assert_eq!(silence(None, 1.0), "never heard");
        assert_eq!(silence(Some(0.5), 1.0), "0.500 s");
    }
}
