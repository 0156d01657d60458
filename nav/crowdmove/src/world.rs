//! The 2-D training and evaluation world: disc robots and pedestrians,
//! static disc obstacles (trees, poles) and wall segments, stepped at a
//! fixed time step with no rendering and no packets. Pedestrians walk by
//! ORCA toward their goals; robots move by the commands they are given.
//! Collisions are checked along each step's motion, not only at its end.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::geometry::{add, closest_approach, norm, normalize, point_segment_distance, scale, sub, V2};
use crate::orca::{orca_velocity, Neighbor, OrcaParams};
use crate::scan::{laser_scan, ScanConfig};

/// How a robot moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Kinematics {
    /// Any planar velocity up to its top speed (CrowdNav's default robot).
    Holonomic,
    /// Forward speed along its heading and a yaw rate (the legged robot).
    Unicycle,
}

/// A robot's command for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Forward speed m/s and yaw rate rad/s.
    Unicycle { v: f64, w: f64 },
    /// World-frame velocity m/s.
    Holonomic { vx: f64, vy: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Status {
    Active,
    Arrived { time_s: f64 },
    Collided { time_s: f64 },
}

#[derive(Clone, Debug)]
pub struct Human {
    pub pos: V2,
    pub vel: V2,
    pub goal: V2,
    pub radius: f64,
    pub v_pref: f64,
}

#[derive(Clone, Debug)]
pub struct Robot {
    pub pos: V2,
    pub yaw: f64,
    /// World-frame velocity of the last step.
    pub vel: V2,
    /// Forward speed and yaw rate of the last step (the policy's input).
    pub v: f64,
    pub w: f64,
    pub radius: f64,
    pub v_max: f64,
    pub w_max: f64,
    pub start: V2,
    pub goal: V2,
    pub kinematics: Kinematics,
    pub status: Status,
    /// The last three normalised scans, oldest first.
    pub scans: Vec<Vec<f32>>,
}

impl Robot {
    pub fn new(start: V2, goal: V2, kinematics: Kinematics) -> Self {
        let d = sub(goal, start);
        Self {
            pos: start,
            yaw: d[1].atan2(d[0]),
            vel: [0.0, 0.0],
            v: 0.0,
            w: 0.0,
            radius: 0.3,
            v_max: 1.0,
            w_max: 1.0,
            start,
            goal,
            kinematics,
            status: Status::Active,
            scans: Vec::new(),
        }
    }
}

/// A vertical cylinder: tree, pole, bollard.
#[derive(Clone, Copy, Debug)]
pub struct Disc {
    pub pos: V2,
    pub radius: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct Wall {
    pub a: V2,
    pub b: V2,
}

/// What pedestrians do at their goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GoalMode {
    /// Stand there (CrowdNav's circle crossing).
    Stop,
    /// Walk on to a new random goal in the box `[min, max]`.
    Wander { min: V2, max: V2 },
}

#[derive(Clone, Debug)]
pub struct WorldConfig {
    pub dt: f64,
    /// Whether pedestrians see (and avoid) robots; CrowdNav's benchmark
    /// makes the robot invisible.
    pub humans_see_robots: bool,
    pub orca: OrcaParams,
    pub goal_mode: GoalMode,
    pub scan: ScanConfig,
    /// A robot whose centre is within this of its goal has arrived, metres.
    pub arrival_m: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self { dt: POLICY_DT_S, humans_see_robots: false, orca: OrcaParams::default(), goal_mode: GoalMode::Stop, scan: ScanConfig::default(), arrival_m: 0.3 }
    }
}

/// One robot's outcome of one step.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepOutcome {
    /// Reduction of the distance to the goal, metres.
    pub progress_m: f64,
    pub arrived: bool,
    pub collided: bool,
    /// Smallest gap to a pedestrian during the step (centre distance minus
    /// both radii), metres; infinity with no pedestrian.
    pub min_gap_human_m: f64,
    /// Smallest gap to anything during the step, metres.
    pub min_gap_m: f64,
    pub yaw_rate: f64,
}

pub struct World {
    pub config: WorldConfig,
    pub time_s: f64,
    pub humans: Vec<Human>,
    pub robots: Vec<Robot>,
    pub discs: Vec<Disc>,
    pub walls: Vec<Wall>,
    rng: ChaCha8Rng,
}

impl World {
    pub fn new(config: WorldConfig, rng: ChaCha8Rng) -> Self {
        Self { config, time_s: 0.0, humans: Vec::new(), robots: Vec::new(), discs: Vec::new(), walls: Vec::new(), rng }
    }

    /// Fills every robot's scan history with its current scan (three
    /// copies, as the policy sees a robot that has just started).
    pub fn reset_scans(&mut self) {
        for i in 0..self.robots.len() {
            let s = self.scan_of(i);
            self.robots[i].scans = vec![s.clone(), s.clone(), s];
        }
    }

    /// The normalised scan robot `i` sees now.
    pub fn scan_of(&self, i: usize) -> Vec<f32> {
        let r = &self.robots[i];
        let mut discs: Vec<Disc> = self.humans.iter().map(|h| Disc { pos: h.pos, radius: h.radius }).collect();
        discs.extend(self.discs.iter().copied());
        discs.extend(self.robots.iter().enumerate().filter(|(j, o)| *j != i && o.status == Status::Active).map(|(_, o)| Disc { pos: o.pos, radius: o.radius }));
        laser_scan(r.pos, r.yaw, &discs, &self.walls, &self.config.scan)
    }

    pub fn all_done(&self) -> bool {
        self.robots.iter().all(|r| r.status != Status::Active)
    }

    /// Advances the world by one step with one action per robot (ignored
    /// for robots that are no longer active).
    pub fn step(&mut self, actions: &[Action]) -> Vec<StepOutcome> {
        let dt = self.config.dt;
        let human_vel = self.human_velocities();
        let robot_vel: Vec<(V2, f64, f64, f64)> = self.robots.iter().zip(actions).map(|(r, a)| robot_motion(r, a, dt)).collect();
        let outcomes = self.check_robots(&human_vel, &robot_vel);
        for (h, v) in self.humans.iter_mut().zip(&human_vel) {
            h.vel = *v;
            h.pos = add(h.pos, scale(*v, dt));
        }
        self.retarget_humans();
        for (i, (r, (vel, yaw, v, w))) in self.robots.iter_mut().zip(&robot_vel).enumerate() {
            if r.status != Status::Active {
                continue;
            }
            r.pos = add(r.pos, scale(*vel, dt));
            (r.vel, r.yaw, r.v, r.w) = (*vel, *yaw, *v, *w);
            let o = &outcomes[i];
            if o.collided {
                r.status = Status::Collided { time_s: self.time_s + dt };
            } else if o.arrived {
                r.status = Status::Arrived { time_s: self.time_s + dt };
            }
        }
        self.time_s += dt;
        for i in 0..self.robots.len() {
            if self.robots[i].status == Status::Active {
                let s = self.scan_of(i);
                let scans = &mut self.robots[i].scans;
                scans.push(s);
                if scans.len() > 3 {
                    scans.remove(0);
                }
            }
        }
        outcomes
    }

    /// ORCA velocities of every pedestrian toward its goal.
    fn human_velocities(&self) -> Vec<V2> {
        let robots: Vec<Neighbor> = if self.config.humans_see_robots {
            self.robots.iter().filter(|r| r.status == Status::Active).map(|r| Neighbor { pos: r.pos, vel: r.vel, radius: r.radius, responsibility: 0.5 }).collect()
        } else {
            Vec::new()
        };
        pedestrian_velocities(&self.humans, &robots, &self.discs, &self.walls, &self.config)
    }

    fn retarget_humans(&mut self) {
        let GoalMode::Wander { min, max } = self.config.goal_mode else { return };
        for h in &mut self.humans {
            if norm(sub(h.goal, h.pos)) < 0.3 {
                h.goal = [self.rng.gen_range(min[0]..max[0]), self.rng.gen_range(min[1]..max[1])];
            }
        }
    }

    /// Collision, arrival and clearance of every active robot for the
    /// motion about to be applied.
    fn check_robots(&self, human_vel: &[V2], robot_vel: &[(V2, f64, f64, f64)]) -> Vec<StepOutcome> {
        let dt = self.config.dt;
        self.robots
            .iter()
            .enumerate()
            .map(|(i, r)| {
                if r.status != Status::Active {
                    return StepOutcome { min_gap_human_m: f64::INFINITY, min_gap_m: f64::INFINITY, ..Default::default() };
                }
                let d = scale(robot_vel[i].0, dt);
                let end = add(r.pos, d);
                let gap_h = self
                    .humans
                    .iter()
                    .zip(human_vel)
                    .map(|(h, hv)| closest_approach(r.pos, d, h.pos, scale(*hv, dt)) - h.radius - r.radius)
                    .fold(f64::INFINITY, f64::min);
                let gap_r = self
                    .robots
                    .iter()
                    .enumerate()
                    .filter(|(j, o)| *j != i && o.status == Status::Active)
                    .map(|(j, o)| closest_approach(r.pos, d, o.pos, scale(robot_vel[j].0, dt)) - o.radius - r.radius)
                    .fold(f64::INFINITY, f64::min);
                let gap_s = self
                    .discs
                    .iter()
                    .map(|o| closest_approach(r.pos, d, o.pos, [0.0, 0.0]) - o.radius - r.radius)
                    .chain(self.walls.iter().map(|w| point_segment_distance(end, w.a, w.b).min(point_segment_distance(add(r.pos, scale(d, 0.5)), w.a, w.b)) - r.radius))
                    .fold(f64::INFINITY, f64::min);
                let min_gap = gap_h.min(gap_r).min(gap_s);
                let progress = norm(sub(r.goal, r.pos)) - norm(sub(r.goal, end));
                StepOutcome {
                    progress_m: progress,
                    collided: min_gap < 0.0,
                    arrived: norm(sub(end, r.goal)) < self.config.arrival_m,
                    min_gap_human_m: gap_h,
                    min_gap_m: min_gap,
                    yaw_rate: robot_vel[i].3,
                }
            })
            .collect()
    }
}

/// The ORCA velocity of every pedestrian in `humans` toward its goal, with
/// the robots it sees (`robots`, already as ORCA neighbours) and the static
/// obstacles: the world's pedestrian model, also used by the privileged
/// expert to predict the pedestrians' next steps.
pub fn pedestrian_velocities(humans: &[Human], robots: &[Neighbor], discs: &[Disc], walls: &[Wall], config: &WorldConfig) -> Vec<V2> {
    humans
        .iter()
        .enumerate()
        .map(|(i, h)| {
            let mut n: Vec<Neighbor> = humans
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, o)| Neighbor { pos: o.pos, vel: o.vel, radius: o.radius, responsibility: 0.5 })
                .collect();
            n.extend_from_slice(robots);
            n.extend(static_neighbors(h.pos, discs, walls));
            orca_velocity(h.pos, h.vel, h.radius, preferred_velocity(h.pos, h.goal, h.v_pref), h.v_pref, &n, &config.orca, config.dt)
        })
        .collect()
}

/// CrowdNav's preferred velocity: straight to the goal at `v_pref`,
/// slowing within the last metre.
pub fn preferred_velocity(pos: V2, goal: V2, v_pref: f64) -> V2 {
    let d = sub(goal, pos);
    let n = norm(d);
    if n > 1.0 { scale(d, v_pref / n) } else { scale(d, v_pref) }
}

/// Discs and the nearest points of walls as ORCA obstacles that do not move.
pub fn static_neighbors(pos: V2, discs: &[Disc], walls: &[Wall]) -> Vec<Neighbor> {
    let mut n: Vec<Neighbor> = discs.iter().map(|d| Neighbor { pos: d.pos, vel: [0.0, 0.0], radius: d.radius, responsibility: 1.0 }).collect();
    for w in walls {
        let ab = sub(w.b, w.a);
        let t = (crate::geometry::dot(sub(pos, w.a), ab) / crate::geometry::dot(ab, ab).max(1e-12)).clamp(0.0, 1.0);
        n.push(Neighbor { pos: add(w.a, scale(ab, t)), vel: [0.0, 0.0], radius: 0.02, responsibility: 1.0 });
    }
    n
}

/// The world velocity, heading, forward speed and yaw rate `action`
/// gives robot `r` for one step, within its limits.
fn robot_motion(r: &Robot, action: &Action, dt: f64) -> (V2, f64, f64, f64) {
    match (*action, r.kinematics) {
        (Action::Holonomic { vx, vy }, Kinematics::Holonomic) => {
            let mut v = [vx, vy];
            if norm(v) > r.v_max {
                v = scale(normalize(v), r.v_max);
            }
            let yaw = if norm(v) > 1e-6 { v[1].atan2(v[0]) } else { r.yaw };
            (v, yaw, norm(v), crate::geometry::wrap_angle(yaw - r.yaw) / dt)
        }
        (Action::Holonomic { vx, vy }, Kinematics::Unicycle) => {
            let (v, w) = unicycle_from_velocity([vx, vy], r.yaw, r.v_max, r.w_max, dt);
            unicycle(r, v, w, dt)
        }
        (Action::Unicycle { v, w }, _) => unicycle(r, v.clamp(0.0, r.v_max), w.clamp(-r.w_max, r.w_max), dt),
    }
}

fn unicycle(r: &Robot, v: f64, w: f64, dt: f64) -> (V2, f64, f64, f64) {
    let yaw = crate::geometry::wrap_angle(r.yaw + w * dt);
    ([v * yaw.cos(), v * yaw.sin()], yaw, v, w)
}

/// A planar velocity turned into a forward speed and yaw rate for a robot
/// heading `yaw`: turn toward it (at most `w_max`), walk at its speed
/// scaled by how well the robot faces it.
pub fn unicycle_from_velocity(vel: V2, yaw: f64, v_max: f64, w_max: f64, dt: f64) -> (f64, f64) {
    let speed = norm(vel).min(v_max);
    if speed < 1e-6 {
        return (0.0, 0.0);
    }
    let err = crate::geometry::wrap_angle(vel[1].atan2(vel[0]) - yaw);
    let w = (err / dt).clamp(-w_max, w_max);
    let v = speed * (err - w * dt).cos().max(0.0);
    (v, w)
}

/// The policy's time step: one command and one scan per 0.25 s, as
/// CrowdNav's benchmark steps its world.
pub const POLICY_DT_S: f64 = 0.25;
