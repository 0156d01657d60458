//! The mapper's keyframes against the simulator's truth on a short patrol
//! (20 s of seed 3, about 11 m, no pedestrians): scan-to-map NDT from the
//! drifting odometry through the same driver, deskew and mapper as `sim
//! --build-map`. The keyframes must stay where the robot was. Before the
//! match was solved planar, z and pitch fitted the single keyframe's ring
//! pattern and took x along: each keyframe landed about a centimetre
//! further along the route than the truth (0.066 m ahead after 20 s, mean
//! +0.037 m along the track), and the localiser inherited that bias.

use sheepdog_engine::Device;
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::map_builder::MapBuilder;
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, RobotConfig};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::{Scenario, Sim};

#[test]
fn the_mappers_keyframes_stay_on_the_true_path() {
    let seconds = 20.0;
    let scn = Scenario { seed: 3, duration_s: seconds, crowd: CrowdConfig { count: 0, ..Default::default() }, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let cfg = RobotConfig { start_pose: scn.start, patrol: scn.world.patrol.clone(), patrol_speed_mps: scn.patrol_speed_mps, ..Default::default() };
    let rig = sim.cameras().to_vec();
    let mut control = ControlLoop::new(LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None));
    let mut builder = MapBuilder::new(&Device::Cpu, scn.start, cfg.robot_from_lidar(), Default::default());
    let steps = (seconds / scn.step_s).round() as u64;
    let mut k = 0u64;
    // Per keyframe: its error along the true heading and across it, metres.
    let mut errors: Vec<(f64, f64)> = Vec::new();
    let mut odometry_error = 0.0f64;
    drive(&mut sim, &mut control, |sim, _, obs, _| {
        k += 1;
        let truth = sim.truth().pose_world;
        if let Some(step) = builder.observe(obs, &[]).unwrap() {
            if step.keyframe {
                let p = step.pose_world_from_robot;
                let (dx, dy) = (p[0] - truth.x, p[1] - truth.y);
                let (s, c) = truth.yaw.sin_cos();
                errors.push((c * dx + s * dy, -s * dx + c * dy));
            }
        }
        if let Some(s) = &obs.state {
            let raw = sheepdog_mission::stages::compose(scn.start, s.pose_odom_from_robot);
            odometry_error = (raw.x - truth.x).hypot(raw.y - truth.y);
        }
        k < steps
    })
    .unwrap();
    let n = errors.len() as f64;
    let along = errors.iter().map(|e| e.0).sum::<f64>() / n;
    let worst = errors.iter().map(|e| e.0.hypot(e.1)).fold(0.0, f64::max);
    let last = errors.last().map_or(f64::NAN, |e| e.0.hypot(e.1));
    eprintln!("{} keyframes: mean along the track {along:+.4} m, worst {worst:.4} m, last {last:.4} m; odometry {odometry_error:.3} m off at the end", errors.len());
    assert!(errors.len() >= 10, "{} keyframes", errors.len());
    // Measured after the fix: mean -0.011 m (the sweep is deskewed to its
    // last firing, 0.01 s before the state it is matched with, and the
    // simulator casts each 0.01 s step's firings from the step's end: a
    // lag of about 6 + 3 mm at 0.6 m/s), worst 0.017 m; before it +0.037 / 0.066 m.
    assert!(along.abs() < 0.02, "the keyframes lie {along:+.4} m along the track from the truth on average");
    assert!(worst < 0.03, "a keyframe lies {worst:.4} m from the truth");
    // The odometry alone drifts far more: the bound says something.
    assert!(odometry_error > 3.0 * worst, "odometry only {odometry_error} m off");
}
