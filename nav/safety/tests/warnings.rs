//! The safety layer's warnings, read back from `tracing`. Alone in its own
//! test binary: tracing caches each log site's interest process-wide, so a
//! scoped subscriber next to other tests' threads can miss events.

use std::sync::{Arc, Mutex};

use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
use sheepdog_safety::{Safety, SafetyConfig, SafetyInputs};

const NOW: f64 = 100.0;

/// A `tracing` writer into a shared buffer, to read the warnings back.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn walk() -> VelocityCommand {
    VelocityCommand { stamp: NOW - 0.05, forward: 0.3, mode: RobotMode::Walk, ..Default::default() }
}

/// Fresh state, the given cameras and sweep time, nothing around.
fn inputs<'a>(cams: &'a [Option<f64>], names: &'a [String], sweep: Option<f64>) -> SafetyInputs<'a> {
    SafetyInputs { now_s: NOW, last_sweep_s: sweep, last_state_s: Some(NOW - 0.02), last_camera_s: cams, camera_names: names, sweep_robot: &[], people_robot: &[], operator_stop: false }
}

#[test]
fn each_silence_warns_once_naming_the_sensor() {
    let buf = Captured::default();
    let writer = buf.clone();
    let subscriber = tracing_subscriber::fmt().with_writer(move || writer.clone()).with_ansi(false).with_max_level(tracing::Level::INFO).finish();
    let names: Vec<String> = ["front", "left", "back", "right"].iter().map(|s| s.to_string()).collect();
    let fresh = vec![Some(NOW - 0.05); 4];
    let mut left_silent = fresh.clone();
    left_silent[1] = Some(NOW - 3.0);
    tracing::subscriber::with_default(subscriber, || {
        let mut safety = Safety::new(SafetyConfig::default());
        for _ in 0..5 {
            safety.filter(&walk(), &inputs(&left_silent, &names, Some(NOW - 0.1)));
        }
        for _ in 0..3 {
            safety.filter(&walk(), &inputs(&left_silent, &names, None));
        }
        safety.filter(&walk(), &inputs(&fresh, &names, Some(NOW - 0.1)));
    });
    let log = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
    assert_eq!(log.matches("camera left silent (3.000 s").count(), 1, "{log}");
    assert_eq!(log.matches("LiDAR silent (never heard").count(), 1, "{log}");
    assert_eq!(log.matches("WARN").count(), 2, "{log}");
    assert!(log.contains("camera left back") && log.contains("lidar_timeout cleared"), "{log}");
}
