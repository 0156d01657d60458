//! The simulator: a campus world, pedestrians, and a robot whose sensors and
//! link speak the real wire protocols on loopback, so every simulated run
//! exercises the drivers.

pub mod camera;
pub mod lidar;
pub mod peds;
pub mod render;
pub mod robot;
pub mod run;
pub mod world;

pub use run::{run, Scenario, SimEvent, SimReport, RunOptions};
