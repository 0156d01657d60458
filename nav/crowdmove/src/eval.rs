//! The benchmarks, as library functions returning typed reports: CrowdNav's
//! circle crossing, CrowdMove's multi-robot circle and the room. Episode
//! `k` of a run with seed `s` is built from its own generator, so any
//! controller sees the same scenes, and none of them is a training scene
//! (training draws from another stream, see [`train_stream`]).

use rand::Rng;

use crate::controller::Controller;
use crate::expert::PrivilegedExpert;
use crate::geometry::{norm, sub};
use crate::scenes::{free_point, multi_robot_circle, room, CircleCrossing};
use crate::world::{Status, World, WorldConfig};

const EVAL_SALT: u64 = 0x6576_616c_7561_7465;
const TRAIN_SALT: u64 = 0x7472_6169_6e69_6e67;

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// The generator seed of evaluation episode `k` of a run with `seed`.
pub fn eval_stream(seed: u64, k: u64) -> u64 {
    splitmix(splitmix(seed ^ EVAL_SALT).wrapping_add(k))
}

/// The generator seed of training scene `k` of a run with `seed`.
pub fn train_stream(seed: u64, k: u64) -> u64 {
    splitmix(splitmix(seed ^ TRAIN_SALT).wrapping_add(k))
}

/// CrowdNav's figures for one controller.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CrowdNavReport {
    pub episodes: usize,
    pub success: f64,
    pub collision: f64,
    pub timeout: f64,
    /// Mean time to goal over the successful episodes, seconds.
    pub time_s: f64,
    /// Fraction of all steps with a pedestrian closer than the discomfort
    /// distance (CrowdNav's "frequency of being in danger").
    pub discomfort: f64,
    /// Mean smallest gap to a pedestrian per episode, metres.
    pub min_gap_m: f64,
}

/// How one robot's episode ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ending {
    Arrived { time_s: f64 },
    Collided,
    Timeout,
}

/// Runs `world` until every robot is done or `time_limit_s`; returns each
/// robot's ending, the steps with a pedestrian within `discomfort_m`, the
/// steps run and the smallest gap to a pedestrian.
pub fn run_episode(world: &mut World, controller: &mut dyn Controller, time_limit_s: f64, discomfort_m: f64) -> (Vec<Ending>, usize, usize, f64) {
    let (mut close, mut steps, mut min_gap) = (0, 0, f64::INFINITY);
    while !world.all_done() && world.time_s < time_limit_s - 1e-9 {
        let actions = controller.actions(world);
        let out = world.step(&actions);
        let gap = out.iter().map(|o| o.min_gap_human_m).fold(f64::INFINITY, f64::min);
        min_gap = min_gap.min(gap);
        close += usize::from(gap < discomfort_m);
        steps += 1;
    }
    let endings = world
        .robots
        .iter()
        .map(|r| match r.status {
            Status::Arrived { time_s } => Ending::Arrived { time_s },
            Status::Collided { .. } => Ending::Collided,
            Status::Active => Ending::Timeout,
        })
        .collect();
    (endings, close, steps, min_gap)
}

/// `episodes` circle-crossing episodes of `scenario` with `controller`.
pub fn crowdnav(scenario: &CircleCrossing, episodes: usize, seed: u64, controller: &mut dyn Controller, progress: &dyn Fn()) -> CrowdNavReport {
    let config = WorldConfig::default();
    let (mut succ, mut coll, mut tout, mut time, mut close, mut steps, mut gaps) = (0, 0, 0, 0.0, 0, 0, 0.0);
    for k in 0..episodes {
        let mut rng = crate::rng(eval_stream(seed, k as u64));
        let mut world = scenario.build(&mut rng, &config);
        let (endings, c, s, g) = run_episode(&mut world, controller, scenario.time_limit_s, scenario.discomfort_m);
        match endings.first() {
            Some(Ending::Arrived { time_s }) => {
                succ += 1;
                time += time_s;
            }
            Some(Ending::Collided) => coll += 1,
            _ => tout += 1,
        }
        close += c;
        steps += s;
        gaps += g.min(10.0);
        progress();
    }
    let n = episodes.max(1) as f64;
    CrowdNavReport {
        episodes,
        success: succ as f64 / n,
        collision: coll as f64 / n,
        timeout: tout as f64 / n,
        time_s: if succ > 0 { time / succ as f64 } else { f64::NAN },
        discomfort: close as f64 / steps.max(1) as f64,
        min_gap_m: gaps / n,
    }
}

/// The multi-robot circle's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CircleReport {
    pub robots: usize,
    pub radius_m: f64,
    pub success: f64,
    pub collision: f64,
    /// Mean arrival time minus the straight line at top speed, over the
    /// robots that arrived, seconds.
    pub extra_time_s: f64,
}

/// `n` robots on a circle of `radius_m`, all driven by `controller`.
pub fn robot_circle(n: usize, radius_m: f64, time_limit_s: f64, controller: &mut dyn Controller) -> CircleReport {
    let mut world = multi_robot_circle(n, radius_m, &WorldConfig::default(), 0);
    let (endings, ..) = run_episode(&mut world, controller, time_limit_s, 0.0);
    let straight = 2.0 * radius_m / world.robots.first().map_or(1.0, |r| r.v_max);
    let arrived: Vec<f64> = endings.iter().filter_map(|e| if let Ending::Arrived { time_s } = e { Some(*time_s) } else { None }).collect();
    let collided = endings.iter().filter(|e| **e == Ending::Collided).count();
    CircleReport {
        robots: n,
        radius_m,
        success: arrived.len() as f64 / n as f64,
        collision: collided as f64 / n as f64,
        extra_time_s: if arrived.is_empty() { f64::NAN } else { arrived.iter().map(|t| t - straight).sum::<f64>() / arrived.len() as f64 },
    }
}

/// The room's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RoomReport {
    pub minutes: f64,
    /// Times the robot came into contact with a pedestrian or a wall.
    pub collisions: usize,
    /// The smallest gap to anything over the run, metres.
    pub min_clearance_m: f64,
    /// Times the robot reached the moving target.
    pub target_reached: usize,
}

/// The robot follows a target that drifts through a 4 m x 4 m room with
/// `pedestrians` walking in it for `minutes` simulated minutes; contact
/// does not end the run (it is counted once per contact).
pub fn room_run(minutes: f64, pedestrians: usize, seed: u64, controller: &mut dyn Controller) -> RoomReport {
    let mut rng = crate::rng(eval_stream(seed, u64::MAX));
    let mut world = room(pedestrians, &mut rng, &WorldConfig::default());
    let (lo, hi) = ([-1.5, -1.5], [1.5, 1.5]);
    let mut target = free_point(&world, &mut rng, lo, hi, 1.0).unwrap_or([1.0, 1.0]);
    let mut waypoint = target;
    let (mut collisions, mut in_contact, mut reached, mut min_gap) = (0, false, 0, f64::INFINITY);
    let steps = (minutes * 60.0 / world.config.dt).round() as usize;
    for _ in 0..steps {
        // The target walks slowly toward a waypoint of its own.
        if norm(sub(waypoint, target)) < 0.1 {
            waypoint = [rng.gen_range(lo[0]..hi[0]), rng.gen_range(lo[1]..hi[1])];
        }
        let d = sub(waypoint, target);
        target = crate::geometry::add(target, crate::geometry::scale(crate::geometry::normalize(d), 0.2 * world.config.dt));
        world.robots[0].goal = target;
        let actions = controller.actions(&world);
        let out = world.step(&actions);
        let o = out.first().copied().unwrap_or_default();
        min_gap = min_gap.min(o.min_gap_m);
        if o.collided && !in_contact {
            collisions += 1;
        }
        in_contact = o.collided;
        let r = &mut world.robots[0];
        if r.status != Status::Active {
            if matches!(r.status, Status::Arrived { .. }) {
                reached += 1;
                target = free_point(&world, &mut rng, lo, hi, 1.0).unwrap_or(target);
                waypoint = target;
            }
            world.robots[0].status = Status::Active;
        }
    }
    RoomReport { minutes, collisions, min_clearance_m: min_gap, target_reached: reached }
}

/// One scenario with every controller's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScenarioResult {
    pub scenario: CircleCrossing,
    pub policies: std::collections::BTreeMap<String, CrowdNavReport>,
}

/// One row of the multi-robot circle.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CircleRow {
    pub robots: usize,
    pub crowdmove: CircleReport,
    pub orca: CircleReport,
    /// The privileged expert (it knows every robot's true state).
    pub privileged_expert: CircleReport,
}

/// The whole CrowdNav run: the configuration itself, its unicycle and
/// 20-human variants, and the multi-robot circle.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchmarkReport {
    pub seed: u64,
    pub scenario: CircleCrossing,
    pub policies: std::collections::BTreeMap<String, CrowdNavReport>,
    pub variants: std::collections::BTreeMap<String, ScenarioResult>,
    pub multi_robot: Vec<CircleRow>,
}

/// Runs every scenario for `crowdmove`, the ORCA robot and the privileged
/// expert (which sees every agent's true state: a reference, not a
/// competitor; the policy sees only its scans).
pub fn benchmark(episodes: usize, seed: u64, crowdmove: &mut dyn Controller, progress: &dyn Fn()) -> BenchmarkReport {
    let mut orca = crate::controller::OrcaController::baseline();
    let mut expert = PrivilegedExpert::default();
    let mut both = |sc: &CircleCrossing, cm: &mut dyn Controller| {
        let mut p = std::collections::BTreeMap::new();
        p.insert("crowdmove".to_string(), crowdnav(sc, episodes, seed, cm, progress));
        p.insert("orca".to_string(), crowdnav(sc, episodes, seed, &mut orca, progress));
        p.insert("privileged_expert".to_string(), crowdnav(sc, episodes, seed, &mut expert, progress));
        p
    };
    let base = CircleCrossing::default();
    let policies = both(&base, &mut *crowdmove);
    let mut variants = std::collections::BTreeMap::new();
    for (name, sc) in [
        ("unicycle", CircleCrossing { kinematics: crate::world::Kinematics::Unicycle, ..Default::default() }),
        ("humans20", CircleCrossing { humans: 20, ..Default::default() }),
    ] {
        let policies = both(&sc, &mut *crowdmove);
        variants.insert(name.to_string(), ScenarioResult { scenario: sc, policies });
    }
    let multi_robot = [4, 10, 20]
        .into_iter()
        .map(|n| {
            let r = crate::scenes::circle_radius_for(n);
            let row = CircleRow {
                robots: n,
                crowdmove: robot_circle(n, r, 60.0, &mut *crowdmove),
                orca: robot_circle(n, r, 60.0, &mut crate::controller::OrcaController::keep_right()),
                privileged_expert: robot_circle(n, r, 60.0, &mut PrivilegedExpert::default()),
            };
            progress();
            row
        })
        .collect();
    BenchmarkReport { seed, scenario: base, policies, variants, multi_robot }
}

/// Progress units [`benchmark`] reports for `episodes`.
pub fn benchmark_units(episodes: usize) -> u64 {
    (9 * episodes + 3) as u64
}
