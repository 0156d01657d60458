//! Scene generators: CrowdNav's circle crossing, the multi-robot circle,
//! random obstacles, corridors and the 4 m x 4 m room. Every scene is a
//! function of its random generator alone, so a seed fixes it.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::geometry::{norm, sub, V2};
use crate::world::{Disc, GoalMode, Human, Kinematics, Robot, Wall, World, WorldConfig};

/// CrowdNav's circle-crossing configuration.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CircleCrossing {
    pub humans: usize,
    pub circle_radius_m: f64,
    pub human_radius_m: f64,
    pub v_pref_mps: f64,
    pub robot_radius_m: f64,
    /// The discomfort distance, also the spawn clearance, metres.
    pub discomfort_m: f64,
    pub time_limit_s: f64,
    pub dt: f64,
    pub robot_visible: bool,
    pub kinematics: Kinematics,
}

impl Default for CircleCrossing {
    fn default() -> Self {
        Self {
            humans: 5,
            circle_radius_m: 4.0,
            human_radius_m: 0.3,
            v_pref_mps: 1.0,
            robot_radius_m: 0.3,
            discomfort_m: 0.2,
            time_limit_s: 25.0,
            dt: 0.25,
            robot_visible: false,
            kinematics: Kinematics::Holonomic,
        }
    }
}

impl CircleCrossing {
    /// The robot at `(0, -r)` bound for `(0, r)`; humans placed as
    /// CrowdNav's `generate_circle_crossing_human` does: a random angle on
    /// the circle plus uniform noise of `v_pref / 2`, goal opposite, away
    /// from everyone's positions and goals.
    pub fn build(&self, rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
        let r = self.circle_radius_m;
        let mut config = world_config.clone();
        config.dt = self.dt;
        config.humans_see_robots = self.robot_visible;
        config.goal_mode = GoalMode::Stop;
        config.arrival_m = self.robot_radius_m;
        let mut world = World::new(config, crate::rng(rng.gen()));
        let mut robot = Robot::new([0.0, -r], [0.0, r], self.kinematics);
        robot.radius = self.robot_radius_m;
        robot.v_max = self.v_pref_mps;
        world.robots.push(robot);
        let mut taken: Vec<(V2, f64)> = vec![([0.0, -r], self.robot_radius_m), ([0.0, r], self.robot_radius_m)];
        for _ in 0..self.humans {
            let pos = loop {
                let a = rng.gen_range(0.0..std::f64::consts::TAU);
                let noise = [(rng.gen::<f64>() - 0.5) * self.v_pref_mps, (rng.gen::<f64>() - 0.5) * self.v_pref_mps];
                let p = [r * a.cos() + noise[0], r * a.sin() + noise[1]];
                let clear = |q: V2| taken.iter().all(|(t, tr)| norm(sub(q, *t)) >= self.human_radius_m + tr + self.discomfort_m);
                if clear(p) && clear([-p[0], -p[1]]) {
                    break p;
                }
            };
            taken.push((pos, self.human_radius_m));
            taken.push(([-pos[0], -pos[1]], self.human_radius_m));
            world.humans.push(Human { pos, vel: [0.0, 0.0], goal: [-pos[0], -pos[1]], radius: self.human_radius_m, v_pref: self.v_pref_mps });
        }
        world.reset_scans();
        world
    }
}

/// CrowdMove's own benchmark: `n` robots evenly on a circle, each bound
/// for the opposite point, all running the same policy.
pub fn multi_robot_circle(n: usize, radius_m: f64, world_config: &WorldConfig, seed: u64) -> World {
    let mut world = World::new(world_config.clone(), crate::rng(seed));
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        let p = [radius_m * a.cos(), radius_m * a.sin()];
        world.robots.push(Robot::new(p, [-p[0], -p[1]], Kinematics::Unicycle));
    }
    world.reset_scans();
    world
}

/// The circle's radius for `n` robots: 4 m, or wider so that neighbours
/// start at least 1.2 m apart.
pub fn circle_radius_for(n: usize) -> f64 {
    (1.2 * n as f64 / std::f64::consts::TAU).max(4.0)
}

/// The share of a stage's training scenes that are circle crossings when
/// the run does not set one: half of stage 1, 40 % of stage 2.
pub fn default_crossing_share(stage: u8) -> f64 {
    if stage <= 1 {
        0.5
    } else {
        0.4
    }
}

/// A random training scene of the given stage with the stage's default mix
/// ([`training_scene_mixed`]).
pub fn training_scene(stage: u8, rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
    training_scene_mixed(stage, default_crossing_share(stage), rng, world_config)
}

/// A random training scene of the given stage: stage 1 has few agents in
/// open circles (circle crossings with 1-5 blind humans, robot circles of
/// 2-6 with a few walkers); stage 2 is harder and mixed: crossings with up
/// to 20 humans, robot circles of up to 20 robots, random obstacles and
/// corridors. `crossing_share` of the scenes are crossings; the rest of
/// stage 2 is robot circles, obstacles and corridors as 2 : 1 : 1.
///
/// A scene yields one sample per robot per step, so a robot circle of 10
/// outweighs a one-robot crossing tenfold in the samples: the share is
/// what balances the benchmark's scene against the rest.
pub fn training_scene_mixed(stage: u8, crossing_share: f64, rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
    let kind = if rng.gen::<f64>() < crossing_share {
        0
    } else if stage <= 1 {
        1
    } else {
        match rng.gen_range(0..4) {
            0 | 1 => 1,
            2 => 2,
            _ => 3,
        }
    };
    match kind {
        0 => {
            let humans = if stage <= 1 || rng.gen_range(0..10) < 7 { rng.gen_range(1..=if stage <= 1 { 5 } else { 6 }) } else { rng.gen_range(7..=20) };
            let cc = CircleCrossing { humans, dt: world_config.dt, kinematics: Kinematics::Unicycle, ..Default::default() };
            cc.build(rng, world_config)
        }
        1 => {
            let n = if stage <= 1 { rng.gen_range(2..=6) } else { rng.gen_range(2..=20) };
            let mut w = multi_robot_circle(n, circle_radius_for(n) + rng.gen_range(0.0..1.0), world_config, rng.gen());
            let walkers = rng.gen_range(0..=if stage <= 1 { 2 } else { 4 });
            add_wanderers(&mut w, rng, walkers, 4.0);
            w.reset_scans();
            w
        }
        2 => random_obstacles(rng, world_config),
        _ => corridor(rng, world_config),
    }
}

/// Pedestrians walking to random goals in a square of half-size `half_m`
/// (they see the robots).
fn add_wanderers(world: &mut World, rng: &mut ChaCha8Rng, count: usize, half_m: f64) {
    world.config.humans_see_robots = true;
    world.config.goal_mode = GoalMode::Wander { min: [-half_m, -half_m], max: [half_m, half_m] };
    for _ in 0..count {
        if let Some(pos) = free_point(world, rng, [-half_m, -half_m], [half_m, half_m], 0.8) {
            let goal = [rng.gen_range(-half_m..half_m), rng.gen_range(-half_m..half_m)];
            world.humans.push(Human { pos, vel: [0.0, 0.0], goal, radius: 0.3, v_pref: rng.gen_range(0.5..1.2) });
        }
    }
}

/// A point in the box at least `clear_m` from every agent, obstacle and
/// robot goal, or none after many tries.
pub fn free_point(world: &World, rng: &mut ChaCha8Rng, min: V2, max: V2, clear_m: f64) -> Option<V2> {
    (0..200).find_map(|_| {
        let p = [rng.gen_range(min[0]..max[0]), rng.gen_range(min[1]..max[1])];
        let ok = world.humans.iter().all(|h| norm(sub(p, h.pos)) > clear_m)
            && world.robots.iter().all(|r| norm(sub(p, r.pos)) > clear_m && norm(sub(p, r.goal)) > clear_m)
            && world.discs.iter().all(|d| norm(sub(p, d.pos)) > clear_m + d.radius)
            && world.walls.iter().all(|w| crate::geometry::point_segment_distance(p, w.a, w.b) > clear_m);
        ok.then_some(p)
    })
}

fn random_obstacles(rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
    let mut world = World::new(world_config.clone(), crate::rng(rng.gen()));
    let half = 5.0;
    for _ in 0..rng.gen_range(4..12) {
        if let Some(p) = free_point(&world, rng, [-half, -half], [half, half], 1.0) {
            world.discs.push(Disc { pos: p, radius: rng.gen_range(0.1..0.6) });
        }
    }
    for _ in 0..rng.gen_range(1..5) {
        let (Some(s), Some(g)) = (free_point(&world, rng, [-half, -half], [half, half], 1.0), free_point(&world, rng, [-half, -half], [half, half], 1.0)) else { continue };
        if norm(sub(s, g)) > 3.0 {
            world.robots.push(Robot::new(s, g, Kinematics::Unicycle));
        }
    }
    if world.robots.is_empty() {
        world.robots.push(Robot::new([-half, 0.0], [half, 0.0], Kinematics::Unicycle));
    }
    let walkers = rng.gen_range(0..5);
    add_wanderers(&mut world, rng, walkers, half);
    world.reset_scans();
    world
}

fn corridor(rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
    let mut world = World::new(world_config.clone(), crate::rng(rng.gen()));
    let (len, half_w) = (12.0, rng.gen_range(1.2..2.0));
    world.walls.push(Wall { a: [-len / 2.0, half_w], b: [len / 2.0, half_w] });
    world.walls.push(Wall { a: [-len / 2.0, -half_w], b: [len / 2.0, -half_w] });
    for k in 0..rng.gen_range(1..4) {
        let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
        let y = rng.gen_range(-half_w + 0.5..half_w - 0.5);
        let s = [-dir * (len / 2.0 - 1.0), y];
        if world.robots.iter().all(|r| norm(sub(r.pos, s)) > 0.8) {
            world.robots.push(Robot::new(s, [dir * (len / 2.0 - 1.0), rng.gen_range(-half_w + 0.5..half_w - 0.5)], Kinematics::Unicycle));
        }
    }
    world.config.humans_see_robots = true;
    world.config.goal_mode = GoalMode::Wander { min: [-len / 2.0, -half_w + 0.4], max: [len / 2.0, half_w - 0.4] };
    for _ in 0..rng.gen_range(1..6) {
        if let Some(pos) = free_point(&world, rng, [-len / 2.0 + 1.0, -half_w + 0.4], [len / 2.0 - 1.0, half_w - 0.4], 0.8) {
            let gx = if rng.gen::<bool>() { len / 2.0 } else { -len / 2.0 };
            world.humans.push(Human { pos, vel: [0.0, 0.0], goal: [gx, pos[1]], radius: 0.3, v_pref: rng.gen_range(0.5..1.2) });
        }
    }
    world.reset_scans();
    world
}

/// The paper's lab test: a 4 m x 4 m room, `pedestrians` walking to random
/// goals inside it (they see the robot), the robot at the centre.
pub fn room(pedestrians: usize, rng: &mut ChaCha8Rng, world_config: &WorldConfig) -> World {
    let h = 2.0;
    let mut world = World::new(world_config.clone(), crate::rng(rng.gen()));
    for (a, b) in [([-h, -h], [h, -h]), ([h, -h], [h, h]), ([h, h], [-h, h]), ([-h, h], [-h, -h])] {
        world.walls.push(Wall { a, b });
    }
    world.robots.push(Robot::new([0.0, 0.0], [1.0, 0.0], Kinematics::Unicycle));
    let inner = h - 0.4;
    world.config.humans_see_robots = true;
    world.config.goal_mode = GoalMode::Wander { min: [-inner, -inner], max: [inner, inner] };
    for _ in 0..pedestrians {
        if let Some(pos) = free_point(&world, rng, [-inner, -inner], [inner, inner], 0.7) {
            let goal = [rng.gen_range(-inner..inner), rng.gen_range(-inner..inner)];
            world.humans.push(Human { pos, vel: [0.0, 0.0], goal, radius: 0.25, v_pref: rng.gen_range(0.4..0.9) });
        }
    }
    world.reset_scans();
    world
}
