//! The people of a run: the crowd, its own random streams and the crowd
//! truth, stepped at the social-force rate. Shared by the full simulator
//! and the robot-less run (`sheepdog sim --no-robot`), so that both start
//! from the same draws and, until the robot comes near someone, walk the
//! very same trajectories.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::crowd_truth::{CrowdTruth, CrowdTruthReport};
use super::peds::{Crowd, Group};
use super::scenario::Scenario;
use super::world::World;
use crate::error::Result;
use crate::types::Pose2;

/// Pedestrians step at 25 Hz (the social-force model's rate).
pub const PED_STEP_S: f64 = 0.04;
/// The pedestrians' stream: sensor noise draws never change what people do.
const PED_STREAM: u64 = 0x9ede_57a1_a11e_0001;
/// The cue answers' stream: a cue changes only the groups that heard it.
const CUE_STREAM: u64 = 0xc0e0_0a11_5a1d_0002;

pub struct Population {
    pub crowd: Crowd,
    rng: ChaCha8Rng,
    cue_rng: ChaCha8Rng,
    truth: CrowdTruth,
    next_ped_t: f64,
}

impl Population {
    /// The scenario's pedestrians, none of them starting within a metre of
    /// the robot's start (whether or not the robot is in the world, so the
    /// two runs start alike).
    pub fn new(scn: &Scenario, world: &World) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(scn.seed ^ PED_STREAM);
        let mut crowd = Crowd::new(scn.crowd.clone(), world, &mut rng)?;
        clear_start(&mut crowd, scn.start, scn.robot.radius_m);
        Ok(Self { crowd, rng, cue_rng: ChaCha8Rng::seed_from_u64(scn.seed ^ CUE_STREAM), truth: CrowdTruth::default(), next_ped_t: PED_STEP_S })
    }

    /// Steps the pedestrians up to time `t`; `robot` (position, radius) is
    /// avoided like a person, `None` when no robot is in the world.
    pub fn advance_to(&mut self, t: f64, world: &World, robot: Option<([f64; 2], f64)>) {
        while self.next_ped_t <= t + 1e-9 {
            let tp = self.next_ped_t;
            self.crowd.step(tp, PED_STEP_S, world, robot, &mut self.rng);
            self.truth.observe(tp, PED_STEP_S, &self.crowd);
            self.next_ped_t += PED_STEP_S;
        }
    }

    /// The voice cue plays at `t` from `robot_xy`; the ids of the groups that heard it.
    pub fn hear_cue(&mut self, t: f64, robot_xy: [f64; 2]) -> Vec<u32> {
        let heard = self.crowd.hear_cue(t, robot_xy, &mut self.cue_rng);
        if !heard.is_empty() {
            tracing::debug!(t, ?heard, "groups heard the cue");
        }
        heard
    }

    pub fn groups(&self) -> &[Group] {
        &self.crowd.groups
    }

    pub fn truth_report(&self, t: f64) -> CrowdTruthReport {
        self.truth.report(t)
    }
}

/// Nobody starts inside or against the robot: pedestrians spawned within a
/// metre of its body are moved out along the line from the robot.
fn clear_start(crowd: &mut Crowd, start: Pose2, robot_radius_m: f64) {
    for p in &mut crowd.peds {
        let keep = robot_radius_m + p.radius_m + 1.0;
        let (dx, dy) = (p.pos[0] - start.x, p.pos[1] - start.y);
        let d = dx.hypot(dy);
        if d < keep {
            let (ux, uy) = if d > 1e-6 { (dx / d, dy / d) } else { (1.0, 0.0) };
            p.pos = [start.x + ux * keep, start.y + uy * keep];
        }
    }
}
