//! The safety layer: the last word on every velocity command the robot sends.
//!
//! [`Safety::filter`] takes the planner's command and what the sensors last
//! said, and returns the command to send with a [`Verdict`]: what it did and
//! why. It trusts nothing upstream: it scans the raw sweep itself, checks
//! every sensor's age, and depends on robot-io's types alone. The rules, each
//! a small function with its own tests:
//!
//! - [`watchdog`]: a silent LiDAR, robot state or camera, or a stale planner
//!   command, stops the robot.
//! - [`obstacle`]: the corridor ahead of the commanded translation, from the
//!   latest sweep: closer than the stop distance zeroes the translation
//!   (turning in place stays allowed), the slow zone scales it down linearly.
//! - [`person`]: a tracked person nearby caps the translation speed.
//! - [`limits`]: absolute speed limits; a non-finite command stops the robot.
//! - [`operator`]: the operator's stop (signals, stop file).
//!
//! [`report`] counts interventions per episode for the run's summary.
//!
//! ```
//! use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
//! use sheepdog_safety::{Action, Reason, Safety, SafetyConfig, SafetyInputs};
//!
//! let mut safety = Safety::new(SafetyConfig { robot_radius_m: 0.25, ..Default::default() });
//! let cams = [Some(9.9); 4];
//! let inputs = SafetyInputs {
//!     now_s: 10.0,
//!     last_sweep_s: Some(9.95),
//!     last_state_s: Some(9.99),
//!     last_camera_s: &cams,
//!     camera_names: &[],
//!     sweep_robot: &[[1.25, 0.0, 0.6]], // a post 1.0 m ahead of the footprint's edge
//!     people_robot: &[],
//!     operator_stop: false,
//! };
//! let cmd = VelocityCommand { stamp: 9.95, forward: 0.6, yaw_rate: 0.2, mode: RobotMode::Walk, ..Default::default() };
//! let verdict = safety.filter(&cmd, &inputs);
//! // Halfway between the stop (0.5 m) and slow (1.5 m) distances: half the speed.
//! assert_eq!((verdict.command.forward, verdict.command.yaw_rate), (0.3, 0.2));
//! assert_eq!((verdict.action, verdict.reasons), (Action::Slow, vec![Reason::ObstacleSlow]));
//! assert_eq!(safety.report().slowdowns, 1);
//! ```

pub mod config;
pub mod error;
pub mod limits;
pub mod obstacle;
pub mod operator;
pub mod person;
pub mod reason;
pub mod report;
pub mod watchdog;

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use sheepdog_robot_io::types::VelocityCommand;

pub use config::SafetyConfig;
pub use error::SafetyError;
pub use operator::OperatorStop;
pub use reason::{Action, Reason};
pub use report::SafetyReport;

/// What the safety layer knows this tick. Times are seconds on the robot's
/// clock, the same clock as the command's `stamp`.
#[derive(Debug, Clone, Copy)]
pub struct SafetyInputs<'a> {
    pub now_s: f64,
    /// When the latest LiDAR sweep arrived (`None`: never).
    pub last_sweep_s: Option<f64>,
    /// When the latest robot state arrived.
    pub last_state_s: Option<f64>,
    /// When each camera's latest frame arrived.
    pub last_camera_s: &'a [Option<f64>],
    /// Camera names, index for index with `last_camera_s`, for the logs.
    pub camera_names: &'a [String],
    /// The latest sweep's points in the robot frame (x forward, y left, z up,
    /// origin on the ground).
    pub sweep_robot: &'a [[f32; 3]],
    /// Tracked people in the robot frame, metres.
    pub people_robot: &'a [[f64; 2]],
    /// The operator asked for a stop.
    pub operator_stop: bool,
}

/// The command to send and why it differs from the planner's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// What to send: the planner's command, slowed or stopped. Its stamp,
    /// mode and body height are the planner's.
    pub command: VelocityCommand,
    pub action: Action,
    /// Every rule that changed the command this tick, in [`Reason`] order.
    pub reasons: Vec<Reason>,
    /// The nearest relevant return ahead of the commanded translation, metres
    /// from the footprint's edge (`None`: clear, or no translation asked).
    pub clearance_m: Option<f64>,
}

/// The safety layer: rules plus the episode bookkeeping for logs and report.
#[derive(Debug, Clone)]
pub struct Safety {
    config: SafetyConfig,
    book: report::Bookkeeping,
    /// Which cameras were silent last tick, so each going silent is logged once.
    silent_cameras: Vec<bool>,
}

impl Safety {
    /// A safety layer with `config`. An invalid config is logged, not
    /// refused (the rules fail safe on it); use [`Safety::try_new`] to refuse it.
    pub fn new(config: SafetyConfig) -> Self {
        if let Err(e) = config.validate() {
            tracing::error!("{e}");
        }
        Self { config, book: report::Bookkeeping::default(), silent_cameras: Vec::new() }
    }

    /// A safety layer with a validated `config`.
    pub fn try_new(config: SafetyConfig) -> Result<Self, SafetyError> {
        config.validate()?;
        Ok(Self::new(config))
    }

    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// The command to send for the planner's `cmd` (its `stamp` is when it
    /// was made), with what was done and why.
    pub fn filter(&mut self, cmd: &VelocityCommand, inputs: &SafetyInputs<'_>) -> Verdict {
        let silent = watchdog::silent_sensors(inputs, &self.config);
        let verdict = decide(cmd, inputs, &silent, &self.config);
        self.log_cameras(&silent, inputs);
        let changes = self.book.record(&verdict);
        log_changes(&changes, cmd, inputs, &verdict, &self.config);
        verdict
    }

    /// The run's figures so far.
    pub fn report(&self) -> SafetyReport {
        self.book.report().clone()
    }

    /// Warns once when each camera goes silent, and says when it is back.
    fn log_cameras(&mut self, silent: &watchdog::SilentSensors, inputs: &SafetyInputs<'_>) {
        self.silent_cameras.resize(inputs.last_camera_s.len(), false);
        for (i, was) in self.silent_cameras.iter_mut().enumerate() {
            let is = silent.cameras.contains(&i);
            let name = || watchdog::camera_name(inputs.camera_names, i);
            if is && !*was {
                let last = inputs.last_camera_s.get(i).copied().flatten();
                tracing::warn!("safety: camera {} silent ({}, timeout {} s): stopping", name(), watchdog::silence(last, inputs.now_s), self.config.camera_timeout_s);
            } else if !is && *was {
                tracing::info!("safety: camera {} back", name());
            }
            *was = is;
        }
    }
}

/// Applies every rule to the planner's command. Speed rules only ever scale
/// the translation as a vector, so the output keeps the commanded direction
/// and the obstacle scan along that direction holds for the output too.
fn decide(cmd: &VelocityCommand, inputs: &SafetyInputs<'_>, silent: &watchdog::SilentSensors, config: &SafetyConfig) -> Verdict {
    let mut reasons = BTreeSet::new();
    let mut note = |applies: bool, reason| {
        if applies {
            reasons.insert(reason);
        }
    };
    note(silent.lidar, Reason::LidarTimeout);
    note(silent.state, Reason::StateTimeout);
    note(silent.any_camera(), Reason::CameraTimeout);
    note(watchdog::command_expired(cmd.stamp, inputs.now_s, config.command_timeout_s), Reason::CommandTimeout);
    note(inputs.operator_stop, Reason::OperatorStop);
    let (command, clearance_m) = if limits::is_finite(cmd) {
        let limited = limits::clamp_to_limits(cmd, config);
        note(limited != *cmd, Reason::SpeedLimit);
        let capped = person::person_speed_cap(inputs.people_robot, config).map_or(limited, |cap| limits::cap_translation(&limited, cap));
        note(capped != limited, Reason::PersonNear);
        let direction = obstacle::travel_direction(capped.forward, capped.side);
        let clearance_m = direction.and_then(|dir| obstacle::clearance_ahead(inputs.sweep_robot, dir, config));
        let scale = obstacle::obstacle_scale(clearance_m, config);
        note(direction.is_some() && scale <= 0.0, Reason::ObstacleStop);
        note(direction.is_some() && scale > 0.0 && scale < 1.0, Reason::ObstacleSlow);
        (limits::scale_translation(&capped, scale), clearance_m)
    } else {
        note(true, Reason::InvalidCommand);
        (limits::zero_velocity(cmd), None)
    };
    let full_stop = reasons.iter().any(Reason::is_full_stop);
    let command = if full_stop { limits::zero_velocity(&command) } else { command };
    let action = if full_stop || reasons.contains(&Reason::ObstacleStop) {
        Action::Stop
    } else if reasons.is_empty() {
        Action::Pass
    } else {
        Action::Slow
    };
    Verdict { command, action, reasons: reasons.into_iter().collect(), clearance_m }
}

/// Logs each reason's episode as it starts (a warning for a stop, debug for a
/// slowdown) and as it ends. Camera silences are logged per camera elsewhere.
fn log_changes(changes: &report::Changes, cmd: &VelocityCommand, inputs: &SafetyInputs<'_>, verdict: &Verdict, config: &SafetyConfig) {
    let now = inputs.now_s;
    for reason in &changes.started {
        match reason {
            Reason::LidarTimeout => tracing::warn!("safety: LiDAR silent ({}, timeout {} s): stopping", watchdog::silence(inputs.last_sweep_s, now), config.lidar_timeout_s),
            Reason::StateTimeout => tracing::warn!("safety: robot state silent ({}, timeout {} s): stopping", watchdog::silence(inputs.last_state_s, now), config.state_timeout_s),
            Reason::CommandTimeout => tracing::warn!("safety: planner command {:.3} s old (timeout {} s): stopping", now - cmd.stamp, config.command_timeout_s),
            Reason::OperatorStop => tracing::warn!("safety: operator stop"),
            Reason::InvalidCommand => tracing::warn!("safety: non-finite command {cmd:?}: stopping"),
            Reason::ObstacleStop => tracing::warn!("safety: obstacle {:.2} m ahead (stop distance {} m): no translation", verdict.clearance_m.unwrap_or(0.0), config.stop_distance_m),
            Reason::CameraTimeout => {}
            Reason::ObstacleSlow | Reason::PersonNear | Reason::SpeedLimit => tracing::debug!("safety: {reason}: slowing to {:?}", verdict.command),
        }
    }
    for reason in &changes.ended {
        tracing::info!("safety: {reason} cleared");
    }
}

#[cfg(test)]
mod tests;
