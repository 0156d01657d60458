//! The privileged expert the policy imitates ("learning by cheating"): a
//! sampling planner that knows what the scan-based policy cannot, the
//! true positions and velocities of every pedestrian and robot. ORCA as an
//! expert fails here because it assumes reciprocity and CrowdNav's
//! pedestrians do not see the robot (ORCA collides in 57-65 % of the
//! episodes); this planner takes all of the avoidance on itself.
//!
//! Stages, once per decision:
//! 1. [`predict`]: the pedestrians' next steps by the world's own pedestrian
//!    model (ORCA among themselves and the robots they see, robots at
//!    constant velocity), the other robots at constant velocity.
//! 2. [`PrivilegedExpert::candidates`]: unicycle plans over the robot's
//!    admissible commands: turn toward a heading at the yaw-rate limit,
//!    walk at a speed, for the horizon.
//! 3. [`PrivilegedExpert::score`]: each plan stepped as the world steps it,
//!    against the predicted agents and the static obstacles, with the
//!    world's swept collision test: predicted contact (the sooner the
//!    worse), clearance below the discomfort distance, and the remaining
//!    time to the goal.
//!
//! It commands (forward speed, yaw rate), the same action space as the
//! policy, so what it does is what the student can learn.

use crate::controller::Controller;
use crate::geometry::{add, closest_approach, norm, point_segment_distance, scale, sub, wrap_angle, V2};
use crate::orca::Neighbor;
use crate::world::{pedestrian_velocities, Action, Status, World};

/// The planner's parameters.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PrivilegedExpert {
    /// Plan length in world steps.
    pub horizon_steps: usize,
    /// Headings tried, evenly around the robot's current heading.
    pub headings: usize,
    /// Forward speeds tried, as fractions of the top speed.
    pub speeds: Vec<f64>,
    /// Predicted gaps below this count as contact, metres (a margin for the
    /// prediction's error).
    pub contact_margin_m: f64,
    /// Gaps below this are penalised (CrowdNav's discomfort distance), metres.
    pub comfort_m: f64,
    pub comfort_weight: f64,
    /// Cost of a predicted contact at the first step; later contacts cost
    /// less, down to half of it at the horizon.
    pub contact_cost: f64,
    /// A small preference for passing on the right (breaks the symmetry of
    /// robots meeting head on).
    pub keep_right: f64,
}

impl Default for PrivilegedExpert {
    fn default() -> Self {
        Self { horizon_steps: 12, headings: 24, speeds: vec![0.0, 0.25, 0.5, 0.75, 1.0], contact_margin_m: 0.05, comfort_m: 0.2, comfort_weight: 2.0, contact_cost: 1000.0, keep_right: 0.05 }
    }
}

/// Heading offsets tried besides the even ones, radians.
const SMALL_TURNS_RAD: [f64; 6] = [-0.15, -0.08, -0.03, 0.03, 0.08, 0.15];

/// Predicted positions of the other agents: `pos[k][j]` at the start of
/// step `k` (`k = 0..=horizon`), with radii.
pub struct Prediction {
    pub humans: Vec<Vec<V2>>,
    pub human_radius: Vec<f64>,
    pub robots: Vec<Vec<V2>>,
    pub robot_radius: Vec<f64>,
    /// Index into `robots` of each robot of the world (None when inactive).
    pub robot_slot: Vec<Option<usize>>,
}

/// Stage 1: the next `steps` steps of every pedestrian by the world's own
/// pedestrian model (the robots they see held at constant velocity), and
/// every active robot at constant velocity.
pub fn predict(world: &World, steps: usize) -> Prediction {
    let dt = world.config.dt;
    let mut humans = world.humans.clone();
    let mut robot_pos: Vec<V2> = Vec::new();
    let mut robot_vel: Vec<V2> = Vec::new();
    let mut robot_radius = Vec::new();
    let mut robot_slot = Vec::with_capacity(world.robots.len());
    for r in &world.robots {
        if r.status == Status::Active {
            robot_slot.push(Some(robot_pos.len()));
            robot_pos.push(r.pos);
            robot_vel.push(r.vel);
            robot_radius.push(r.radius);
        } else {
            robot_slot.push(None);
        }
    }
    let mut hp = Vec::with_capacity(steps + 1);
    let mut rp = Vec::with_capacity(steps + 1);
    hp.push(humans.iter().map(|h| h.pos).collect::<Vec<_>>());
    rp.push(robot_pos.clone());
    for k in 0..steps {
        let seen: Vec<Neighbor> = if world.config.humans_see_robots {
            rp[k].iter().zip(&robot_vel).zip(&robot_radius).map(|((p, v), r)| Neighbor { pos: *p, vel: *v, radius: *r, responsibility: 0.5 }).collect()
        } else {
            Vec::new()
        };
        let v = pedestrian_velocities(&humans, &seen, &world.discs, &world.walls, &world.config);
        for (h, v) in humans.iter_mut().zip(&v) {
            h.vel = *v;
            h.pos = add(h.pos, scale(*v, dt));
        }
        hp.push(humans.iter().map(|h| h.pos).collect());
        rp.push(rp[k].iter().zip(&robot_vel).map(|(p, v)| add(*p, scale(*v, dt))).collect());
    }
    Prediction { humans: hp, human_radius: world.humans.iter().map(|h| h.radius).collect(), robots: rp, robot_radius, robot_slot }
}

/// One candidate plan: a heading to turn to and a forward speed.
#[derive(Clone, Copy, Debug)]
pub struct Plan {
    pub heading: f64,
    pub speed: f64,
}

impl PrivilegedExpert {
    /// Stage 2: every (heading, speed) pair. Headings: evenly around the
    /// robot, small turns either side of its heading, and straight at the
    /// goal, so that in free space the command is the smooth turn to the
    /// goal rather than a zigzag between coarse headings (which would make
    /// noisy labels for the student).
    pub fn candidates(&self, yaw: f64, goal_heading: f64, v_max: f64) -> Vec<Plan> {
        let mut headings: Vec<f64> = (0..self.headings).map(|h| wrap_angle(yaw + std::f64::consts::TAU * h as f64 / self.headings as f64)).collect();
        headings.extend(SMALL_TURNS_RAD.iter().map(|d| wrap_angle(yaw + d)));
        headings.push(goal_heading);
        let mut out = Vec::with_capacity(headings.len() * self.speeds.len());
        for heading in headings {
            for s in &self.speeds {
                out.push(Plan { heading, speed: s * v_max });
            }
        }
        out
    }

    /// The yaw rate that turns from `yaw` toward `heading` within one step.
    fn turn(heading: f64, yaw: f64, w_max: f64, dt: f64) -> f64 {
        (wrap_angle(heading - yaw) / dt).clamp(-w_max, w_max)
    }

    /// Stage 3: the cost of robot `i` following `plan` (lower is better).
    pub fn score(&self, world: &World, i: usize, pred: &Prediction, plan: Plan) -> f64 {
        let r = &world.robots[i];
        let dt = world.config.dt;
        let me = pred.robot_slot[i];
        let (mut pos, mut yaw) = (r.pos, r.yaw);
        let mut cost = 0.0;
        let h = self.horizon_steps;
        for k in 0..h {
            let w = Self::turn(plan.heading, yaw, r.w_max, dt);
            yaw = wrap_angle(yaw + w * dt);
            let d = [plan.speed * yaw.cos(), plan.speed * yaw.sin()];
            let d = scale(d, dt);
            let end = add(pos, d);
            let mut gap = f64::INFINITY;
            for (j, (p0, p1)) in pred.humans[k].iter().zip(&pred.humans[k + 1]).enumerate() {
                gap = gap.min(closest_approach(pos, d, *p0, sub(*p1, *p0)) - pred.human_radius[j] - r.radius);
            }
            for (j, (p0, p1)) in pred.robots[k].iter().zip(&pred.robots[k + 1]).enumerate() {
                if Some(j) != me {
                    gap = gap.min(closest_approach(pos, d, *p0, sub(*p1, *p0)) - pred.robot_radius[j] - r.radius);
                }
            }
            for o in &world.discs {
                gap = gap.min(closest_approach(pos, d, o.pos, [0.0, 0.0]) - o.radius - r.radius);
            }
            for wl in &world.walls {
                gap = gap.min(point_segment_distance(end, wl.a, wl.b).min(point_segment_distance(add(pos, scale(d, 0.5)), wl.a, wl.b)) - r.radius);
            }
            pos = end;
            if gap < self.contact_margin_m {
                // Contact: the sooner, the worse; nothing after it counts.
                return cost + self.contact_cost * (1.0 - 0.5 * k as f64 / h as f64) + norm(sub(r.goal, pos));
            }
            if gap < self.comfort_m {
                cost += self.comfort_weight * (self.comfort_m - gap) / self.comfort_m;
            }
            if norm(sub(end, r.goal)) < world.config.arrival_m {
                return cost + (k + 1) as f64 * dt;
            }
        }
        // Time spent plus the straight-line time still to go.
        let remaining = norm(sub(r.goal, pos)) / r.v_max.max(1e-6);
        let right = self.keep_right * wrap_angle(plan.heading - r.yaw).max(0.0);
        cost + h as f64 * dt + remaining + right
    }

    /// The expert's command for robot `i` given a prediction of the others.
    pub fn action_with(&self, world: &World, i: usize, pred: &Prediction) -> Action {
        let r = &world.robots[i];
        let dt = world.config.dt;
        let mut best = (f64::INFINITY, Plan { heading: r.yaw, speed: 0.0 });
        let to_goal = sub(r.goal, r.pos);
        for plan in self.candidates(r.yaw, to_goal[1].atan2(to_goal[0]), r.v_max) {
            let c = self.score(world, i, pred, plan);
            if c < best.0 {
                best = (c, plan);
            }
        }
        let plan = best.1;
        Action::Unicycle { v: plan.speed, w: Self::turn(plan.heading, r.yaw, r.w_max, dt) }
    }
}

impl Controller for PrivilegedExpert {
    fn actions(&mut self, world: &World) -> Vec<Action> {
        let pred = predict(world, self.horizon_steps);
        (0..world.robots.len())
            .map(|i| if world.robots[i].status == Status::Active { self.action_with(world, i, &pred) } else { Action::Unicycle { v: 0.0, w: 0.0 } })
            .collect()
    }
}
