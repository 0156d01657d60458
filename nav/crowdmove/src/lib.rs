//! CrowdMove (Long et al. 2018, Fan et al. 2018): a collision-avoidance
//! policy from the last three 2-D laser scans, the relative goal and the
//! robot's own velocity to a velocity command, trained with PPO in a fast
//! 2-D world where many robots share one policy, and run on the robot as
//! its local planner.
//!
//! - [`world`]: the stepped 2-D world (robots, ORCA pedestrians, discs, walls).
//! - [`orca`]: ORCA velocities (RVO2's linear programs).
//! - [`scan`]: the simulated laser scan in the policy's layout.
//! - [`scenes`]: circle crossing, multi-robot circle, obstacles, corridors, the room.
//! - [`controller`]: the [`Controller`](controller::Controller) trait and the ORCA robot.
//! - [`expert`]: the privileged sampling planner the policy imitates.
//! - [`eval`]: the CrowdNav benchmark, the multi-robot circle and the room.

pub mod controller;
pub mod curve;
pub mod error;
pub mod eval;
pub mod expert;
pub mod geometry;
pub mod inference;
pub mod orca;
pub mod planner;
pub mod policy;
pub mod rollout;
pub mod scan;
pub mod scenes;
pub mod train;
pub mod world;

pub use error::{CrowdMoveError, Result};

/// The random generator every scene and rollout draws from.
pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand::SeedableRng::seed_from_u64(seed)
}
