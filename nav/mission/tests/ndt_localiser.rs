//! The NDT localiser in the one control loop on the simulated campus: the
//! map ray-cast from poses along the patrol (as a mapping run would record
//! it), the simulated Laikago's odometry drifting (slip, yaw bias, noise),
//! pedestrians walking through the sweeps. The estimate stays within 5 cm
//! and half a degree of the simulator's true pose while the raw odometry
//! drifts away by far more.

use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::testing::{accumulate, poses_along, SweepPattern};
use sheepdog_localization::{voxel_grid, NdtMap, NdtMapConfig, PointCloud};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::{compose, wrap_angle, WaypointPatrol};
use sheepdog_mission::{drive, ControlLoop, NdtLocaliser, NdtLocaliserConfig, RobotConfig};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::world::World;
use sheepdog_robot_io::sim::{Scenario, Sim};

fn campus_map(scn: &Scenario) -> NdtMap {
    let world = World::new(scn.world.clone());
    let mut path = vec![[scn.start.x, scn.start.y]];
    path.extend(scn.world.patrol.iter().copied());
    let pattern = SweepPattern { azimuth_steps: 900, ..Default::default() };
    let raw = accumulate(&world, &poses_along(&path, 2.0), &pattern);
    let cloud = voxel_grid(&PointCloud::from_points(raw), 0.1).unwrap();
    NdtMap::build(&cloud.points, &NdtMapConfig::default()).unwrap()
}

struct Errors {
    max_m: f64,
    max_yaw_rad: f64,
    odometry_max_m: f64,
    divergences: u64,
    sweeps: u64,
    median_ms: f64,
}

fn patrol_with_ndt(kind: BackendKind, seconds: f64) -> Errors {
    let scn = Scenario { seed: 21, duration_s: seconds, crowd: CrowdConfig { count: 25, ..Default::default() }, ..Default::default() };
    let map = campus_map(&scn);
    let mut sim = Sim::new(&scn).unwrap();
    let cfg = RobotConfig { start_pose: scn.start, patrol: scn.world.patrol.clone(), patrol_speed_mps: scn.patrol_speed_mps, ..Default::default() };
    let device = Device::new(kind).unwrap_or_else(|e| panic!("{kind:?} backend needs a device (lavapipe in CI): {e}"));
    let localiser = NdtLocaliser::new(&map, &device, scn.start, cfg.robot_from_lidar(), NdtLocaliserConfig::default()).unwrap();
    let rig = sim.cameras().to_vec();
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None);
    parts.localiser = Box::new(localiser);
    let mut control = ControlLoop::new(parts);
    let steps = (seconds / scn.step_s).round() as u64;
    let (mut k, mut max_m, mut max_yaw_rad, mut odometry_max_m) = (0u64, 0.0f64, 0.0f64, 0.0f64);
    drive(&mut sim, &mut control, |sim, _, obs, out| {
        k += 1;
        let truth = sim.truth().pose_world;
        // After the first sweep the estimate is the matcher's.
        if obs.time_s > 0.3 {
            let e = out.pose.pose_world_from_robot;
            max_m = max_m.max((e.x - truth.x).hypot(e.y - truth.y));
            max_yaw_rad = max_yaw_rad.max(wrap_angle(e.yaw - truth.yaw).abs());
        }
        if let Some(s) = &obs.state {
            let raw = compose(scn.start, s.pose_odom_from_robot);
            odometry_max_m = odometry_max_m.max((raw.x - truth.x).hypot(raw.y - truth.y));
        }
        k < steps
    })
    .unwrap();
    let report = control.report();
    assert!(sim.report(1.0).robot_distance_m > 0.4 * seconds * scn.patrol_speed_mps, "{:?}", sim.report(1.0));
    let l = report.localiser;
    Errors { max_m, max_yaw_rad, odometry_max_m, divergences: l.divergences, sweeps: l.sweeps, median_ms: l.ms_quantile(0.5).unwrap_or(f64::NAN) }
}

#[test]
fn the_ndt_localiser_holds_the_true_pose_while_odometry_drifts_cpu() {
    let e = patrol_with_ndt(BackendKind::Cpu, 50.0);
    eprintln!("cpu: max {:.3} m, {:.2} deg; odometry {:.3} m; {} sweeps, {} divergences, {:.1} ms median", e.max_m, e.max_yaw_rad.to_degrees(), e.odometry_max_m, e.sweeps, e.divergences, e.median_ms);
    assert!(e.sweeps >= 490, "{}", e.sweeps);
    assert!(e.max_m < 0.05 && e.max_yaw_rad < 0.5f64.to_radians(), "max error {} m, {} deg", e.max_m, e.max_yaw_rad.to_degrees());
    assert!(e.odometry_max_m > 0.3 && e.odometry_max_m > 6.0 * e.max_m, "odometry drifted only {} m", e.odometry_max_m);
    assert_eq!(e.divergences, 0);
}

#[test]
fn the_ndt_localiser_holds_the_true_pose_on_the_gpu_adapter() {
    // Short: a sweep takes seconds on lavapipe (a software adapter) on this machine.
    let e = patrol_with_ndt(BackendKind::Gpu, 4.0);
    eprintln!("gpu: max {:.3} m, {:.2} deg; odometry {:.3} m; {} sweeps, {} divergences, {:.1} ms median", e.max_m, e.max_yaw_rad.to_degrees(), e.odometry_max_m, e.sweeps, e.divergences, e.median_ms);
    assert!(e.max_m < 0.05 && e.max_yaw_rad < 0.5f64.to_radians(), "max error {} m, {} deg", e.max_m, e.max_yaw_rad.to_degrees());
    assert_eq!(e.divergences, 0);
}

/// The simulator carries the robot 5 m away at 6 s (its odometry does not
/// notice): the localiser refuses the matches from the odometry's prior,
/// declares itself lost within a second, re-localises by the correlative
/// search and NDT within five, and holds the true pose afterwards.
#[test]
fn a_kidnapped_robot_is_noticed_within_a_second_and_found_again_within_five() {
    let scn = Scenario { seed: 22, duration_s: 14.0, crowd: CrowdConfig { count: 10, ..Default::default() }, ..Default::default() };
    let map = campus_map(&scn);
    let faults = sheepdog_robot_io::sim::parse_faults("kidnap@6+0:5", &[]).unwrap();
    let mut sim = Sim::with_faults(&scn, faults).unwrap();
    let cfg = RobotConfig { start_pose: scn.start, patrol: scn.world.patrol.clone(), patrol_speed_mps: scn.patrol_speed_mps, ..Default::default() };
    let localiser = NdtLocaliser::new(&map, &Device::Cpu, scn.start, cfg.robot_from_lidar(), NdtLocaliserConfig::default()).unwrap();
    let stats = localiser.stats();
    let rig = sim.cameras().to_vec();
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None);
    parts.localiser = Box::new(localiser);
    let mut control = ControlLoop::new(parts);
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let (mut k, mut noticed, mut found, mut jumped, mut after_max) = (0u64, None, None, 0.0f64, 0.0f64);
    let mut last_truth = scn.start;
    drive(&mut sim, &mut control, |sim, _, obs, out| {
        k += 1;
        let truth = sim.truth().pose_world;
        jumped = jumped.max((truth.x - last_truth.x).hypot(truth.y - last_truth.y));
        last_truth = truth;
        let e = out.pose.pose_world_from_robot;
        let d = (e.x - truth.x).hypot(e.y - truth.y);
        let t = obs.time_s;
        if t > 6.0 && noticed.is_none() && !out.pose.healthy {
            noticed = Some(t - 6.0);
        }
        if noticed.is_some() && found.is_none() && out.pose.healthy && d < 0.1 {
            found = Some(t - 6.0);
        }
        if found.is_some() {
            after_max = after_max.max(d);
        }
        k < steps
    })
    .unwrap();
    let s = stats.lock().unwrap().clone();
    eprintln!("kidnap: jumped {jumped:.2} m, noticed after {noticed:?} s, found after {found:?} s, then at most {after_max:.3} m; {s:?}");
    assert!(jumped > 4.9, "the simulator moved the robot only {jumped} m in a step");
    assert!(noticed.is_some_and(|t| t <= 1.0), "noticed after {noticed:?} s");
    assert!(found.is_some_and(|t| t <= 5.0), "found after {found:?} s");
    assert!(after_max < 0.08, "after the recovery the estimate strayed {after_max} m");
    assert!(s.lost >= 1 && s.recoveries >= 1 && s.episodes.iter().all(|e| e.1.is_some()), "{s:?}");
}
