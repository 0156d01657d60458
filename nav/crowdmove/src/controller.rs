//! What drives the robots of a world: one action per robot per step.
//! ORCA is the baseline and the expert the policy first imitates.

use crate::geometry::{norm, sub, V2};
use crate::orca::{orca_velocity, Neighbor, OrcaParams};
use crate::world::{preferred_velocity, static_neighbors, unicycle_from_velocity, Action, Kinematics, Status, World};

/// Anything that commands every robot of a world.
pub trait Controller {
    fn actions(&mut self, world: &World) -> Vec<Action>;
}

/// An ORCA robot. `blind_responsibility` is its share of avoiding a
/// pedestrian who cannot see it: 0.5 is plain ORCA (it assumes everyone
/// reciprocates, as CrowdNav's ORCA robot does), 1.0 takes it all.
#[derive(Clone, Debug)]
pub struct OrcaController {
    pub params: OrcaParams,
    pub blind_responsibility: f64,
    /// The preferred velocity turned this much to the right, radians: a
    /// keep-right convention that breaks the perfect symmetry of the robot
    /// circle, where plain ORCA robots stop dead in the middle.
    pub keep_right_rad: f64,
}

impl OrcaController {
    /// CrowdNav's ORCA robot.
    pub fn baseline() -> Self {
        Self { params: OrcaParams::default(), blind_responsibility: 0.5, keep_right_rad: 0.0 }
    }

    /// The ORCA robot with the keep-right convention (for robot crowds).
    pub fn keep_right() -> Self {
        Self { keep_right_rad: 0.1, ..Self::baseline() }
    }

    /// The expert the policy imitates: full responsibility toward blind
    /// pedestrians, a wider margin and a shorter horizon so it does not
    /// freeze in crowds.
    pub fn expert() -> Self {
        Self { params: OrcaParams { safety_m: 0.25, time_horizon_s: 4.0, ..Default::default() }, blind_responsibility: 1.0, keep_right_rad: 0.1 }
    }

    /// The world velocity ORCA picks for robot `i`.
    pub fn velocity(&self, world: &World, i: usize) -> V2 {
        let r = &world.robots[i];
        let human_share = if world.config.humans_see_robots { 0.5 } else { self.blind_responsibility };
        let mut n: Vec<Neighbor> = world.humans.iter().map(|h| Neighbor { pos: h.pos, vel: h.vel, radius: h.radius, responsibility: human_share }).collect();
        n.extend(world.robots.iter().enumerate().filter(|(j, o)| *j != i && o.status == Status::Active).map(|(_, o)| Neighbor { pos: o.pos, vel: o.vel, radius: o.radius, responsibility: 0.5 }));
        n.extend(static_neighbors(r.pos, &world.discs, &world.walls));
        let p = preferred_velocity(r.pos, r.goal, r.v_max);
        let (s, c) = (-self.keep_right_rad).sin_cos();
        let p = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
        orca_velocity(r.pos, r.vel, r.radius, p, r.v_max, &n, &self.params, world.config.dt)
    }

    /// The action for robot `i` in its own kinematics.
    pub fn action(&self, world: &World, i: usize) -> Action {
        let r = &world.robots[i];
        let v = self.velocity(world, i);
        match r.kinematics {
            Kinematics::Holonomic => Action::Holonomic { vx: v[0], vy: v[1] },
            Kinematics::Unicycle => {
                let (fwd, w) = unicycle_from_velocity(v, r.yaw, r.v_max, r.w_max, world.config.dt);
                Action::Unicycle { v: fwd, w }
            }
        }
    }
}

impl Controller for OrcaController {
    fn actions(&mut self, world: &World) -> Vec<Action> {
        (0..world.robots.len()).map(|i| self.action(world, i)).collect()
    }
}

/// The policy's non-scan input for robot `i`: the goal in polar form in the
/// robot frame (distance clipped at `GOAL_CLIP_M`, bearing) and its own
/// forward speed and yaw rate.
pub fn goal_and_velocity(world: &World, i: usize) -> [f32; 4] {
    let r = &world.robots[i];
    let d = sub(r.goal, r.pos);
    let bearing = crate::geometry::wrap_angle(d[1].atan2(d[0]) - r.yaw);
    [norm(d).min(GOAL_CLIP_M) as f32, bearing as f32, r.v as f32, r.w as f32]
}

/// Goals further than this read as this far: the policy is a local planner.
pub const GOAL_CLIP_M: f64 = 10.0;
