//! The mission and the one control loop (DESIGN.md, "The control loop").
//!
//! Each step: observations -> perception -> localisation -> mission ->
//! global planner -> local planner -> safety -> command. The mission, the
//! planners and the localiser sit behind the small traits of [`stages`],
//! so each can be replaced without touching [`ControlLoop`]. The real robot
//! and the simulator both drive it through robot-io's `Robot` interface
//! ([`drive`]); evaluations and benchmarks use the same loop.
//!
//! - [`stages`]: the traits and today's simplest honest implementations
//!   (odometry localiser, waypoint patrol, straight-line planner,
//!   turn-then-go follower);
//! - [`perception_stage`]: the perception cycle fed from the observations;
//! - [`control`]: the loop itself and its report;
//! - [`config`]: the robot configuration (`robot.toml`);
//! - [`mission`]: the state machine (patrol, route, approach, cue, wait),
//!   guarded by the localisation's health and the safety layer;
//! - [`planners`]: the lattice ARA* on the robot's own, live-updated grid
//!   as the global planner, pure pursuit as the local planner;
//! - [`mission_report`]: the mission scored against the simulator's truth;
//! - [`fault_score`]: how the robot answered the simulator's faults;
//! - [`voice`]: the keep-your-distance cue, once per crowd within 5 m;
//! - [`ndt_localiser`]: the pose on a map by NDT at every sweep, odometry between;
//! - [`map_builder`]: mapping beside the loop (scan-to-map NDT, keyframes);
//! - [`eval_localize`]: the localiser scored against the simulator's truth;
//! - [`eval_perception`]: what the robot acts on (its social and crowd graphs, its tracks) scored against the truth.

pub mod config;
pub mod control;
pub mod eval_localize;
pub mod eval_perception;
pub mod fault_score;
pub mod map_builder;
pub mod mission;
pub mod mission_report;
pub mod ndt_localiser;
pub mod perception_stage;
pub mod planners;
pub mod stages;
pub mod voice;

pub use config::RobotConfig;
pub use control::{drive, ControlLoop, LoopReport, StepOutput};
pub use ndt_localiser::{NdtLocaliser, NdtLocaliserConfig, RelocalisationStats};
pub use perception_stage::PerceptionStage;

/// Errors of the loop: a stage failed (the robot has been told to stop).
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    #[error(transparent)]
    Robot(#[from] sheepdog_robot_io::RobotIoError),
    #[error(transparent)]
    Perception(#[from] sheepdog_perception::perception::PerceptionError),
    #[error(transparent)]
    Localization(#[from] sheepdog_localization::LocalizationError),
    #[error("{path}: {what}")]
    Config { path: std::path::PathBuf, what: String },
}
