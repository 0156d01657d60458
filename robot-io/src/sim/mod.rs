//! The simulator: a campus world, pedestrians, and a robot whose sensors and
//! link speak the real wire protocols on loopback, so every simulated run
//! exercises the drivers. A stepped world ([`Sim::step`]): the control loop
//! outside it decides where the robot goes.

pub mod camera;
pub mod compliance;
pub mod crowd_truth;
pub mod faults;
pub mod hotspots;
pub mod lidar;
pub mod no_robot;
pub mod odometry;
pub mod peds;
pub mod pixels;
pub mod population;
pub mod render;
pub mod robot;
pub mod scenario;
pub mod sprites;
pub mod stepper;
pub mod world;

pub use crowd_truth::{CrowdEpisode, CrowdTruthReport};
pub use faults::{parse_faults, Fault, FaultKind};
pub use no_robot::CrowdOnly;
pub use scenario::Scenario;
pub use stepper::{ServeEndpoints, Sim, SimReport, Truth};
