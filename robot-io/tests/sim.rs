//! Simulator: geometry against hand-computed values, the simulated sensors
//! decoded by the real drivers, determinism, pedestrian behaviour.

use std::net::SocketAddr;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::laikago::{LaikagoLink, LinkConfig};
use sheepdog_robot_io::rs16::Rs16Decoder;
use sheepdog_robot_io::sim::camera::{render, SimCameraConfig};
use sheepdog_robot_io::sim::lidar::{SimLidar, SimLidarConfig};
use sheepdog_robot_io::sim::peds::{Crowd, CrowdConfig, Pedestrian, Trajectories};
use sheepdog_robot_io::sim::odometry::OdometryDrift;
use sheepdog_robot_io::sim::robot::{SimLaikago, SimRobotConfig};
use sheepdog_robot_io::sim::world::{ObstacleKind, ObstacleSpec, World, WorldSpec};
use sheepdog_robot_io::sim::{Scenario, Sim, SimReport};
use sheepdog_robot_io::types::{default_camera_rig, Pose2, RobotMode, VelocityCommand};

fn bare_world(obstacles: Vec<ObstacleSpec>) -> World {
    World::new(WorldSpec { half_extent_m: 50.0, obstacles, path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] })
}

fn ped(id: u32, x: f64, y: f64) -> Pedestrian {
    Pedestrian::at(id, [x, y])
}

#[test]
fn world_rays_hit_parry_shapes_where_geometry_says() {
    let w = bare_world(vec![
        ObstacleSpec::Box { kind: ObstacleKind::Building, center: [10.0, 0.0], size: [2.0, 2.0, 2.0], yaw_deg: 0.0 },
        ObstacleSpec::Cylinder { kind: ObstacleKind::LampPost, center: [0.0, 10.0], radius: 0.5, height: 4.0 },
    ]);
    let t = w.cast_ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 100.0).unwrap();
    assert!((t - 9.0).abs() < 1e-4, "{t}");
    let t = w.cast_ray([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 100.0).unwrap();
    assert!((t - 9.5).abs() < 1e-4, "{t}");
    // over the 2 m box
    assert!(w.cast_ray([0.0, 0.0, 2.5], [1.0, 0.0, 0.0], 100.0).is_none());
    assert!((w.clearance([7.0, 0.0]) - 2.0).abs() < 1e-6);
}

/// One full revolution from `pose`, decoded by the real driver.
fn one_sweep(world: &World, peds: &[Pedestrian], pose: Pose2, noise: f64) -> Vec<sheepdog_robot_io::types::LidarPoint> {
    let mut lidar = SimLidar::new(SimLidarConfig { range_noise_m: noise, dropout: 0.0, ..Default::default() });
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut pkts = Vec::new();
    lidar.emit(0.1, pose, world, peds, &mut rng, &mut pkts);
    let mut dec = Rs16Decoder::default();
    let mut done = Vec::new();
    for p in &pkts {
        dec.push_packet(p, &mut done).unwrap();
    }
    assert!(done.is_empty(), "one revolution only");
    dec.flush().unwrap().points
}

#[test]
fn simulated_lidar_sees_the_ground_ring_at_the_right_range() {
    let pts = one_sweep(&bare_world(vec![]), &[], Pose2::default(), 0.0);
    // 0.1 s at 55.5 us per firing: 1801 firings; the 8 downward channels see the ground
    let ring0: Vec<_> = pts.iter().filter(|p| p.ring == 0).collect();
    assert!(ring0.len() >= 1790, "{}", ring0.len());
    // -15 deg from 0.75 m: horizontal range 0.75 / tan 15 = 2.799 m (+ lens offset)
    for p in &ring0 {
        let r = (p.x as f64).hypot(p.y as f64);
        assert!((r - (0.75 / 15f64.to_radians().tan() + 0.03825)).abs() < 0.01, "{r}");
        assert!((p.z as f64 + 0.75).abs() < 0.01, "{}", p.z);
    }
    // upward rings see nothing in an empty world
    assert!(pts.iter().all(|p| p.ring < 8));
}

#[test]
fn simulated_lidar_sees_a_wall_and_a_pedestrian() {
    let w = bare_world(vec![ObstacleSpec::Box { kind: ObstacleKind::Wall, center: [10.1, 0.0], size: [0.2, 40.0, 5.0], yaw_deg: 0.0 }]);
    // robot turned by 90 degrees: the wall at +x world is to its right (-y sensor)
    let pts = one_sweep(&w, &[ped(0, 0.0, 5.0)], Pose2 { x: 0.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_2 }, 0.0);
    let wall: Vec<_> = pts.iter().filter(|p| p.intensity == ObstacleKind::Wall.intensity()).collect();
    assert!(wall.len() > 1000);
    for p in &wall {
        assert!((p.y as f64 + 10.0).abs() < 0.02, "wall point y {}", p.y);
    }
    // the pedestrian 5 m ahead: capsule front surface at 4.75 m
    let person: Vec<_> = pts.iter().filter(|p| p.intensity == 100).collect();
    assert!(person.len() > 20, "{}", person.len());
    let nearest = person.iter().map(|p| p.x).fold(f32::MAX, f32::min);
    assert!((nearest - 4.75).abs() < 0.03, "{nearest}");
    assert!(person.iter().all(|p| p.y.abs() < 0.3));
}

#[test]
fn simulated_laikago_integrates_commands_with_latency_and_limits() {
    let w = bare_world(vec![]);
    // Perfect odometry here: the test is about latency and limits.
    let config = SimRobotConfig { odometry: OdometryDrift::none(), ..Default::default() };
    let mut robot = SimLaikago::bind(config, Pose2::default()).unwrap();
    let local: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut link = LaikagoLink::bind(local, robot.local_addr().unwrap(), LinkConfig::default()).unwrap();
    let dt = 0.01;
    for k in 1..=200 {
        let t = k as f64 * dt;
        robot.step(t, dt, &w).unwrap();
        link.receive(t).unwrap();
        link.command(VelocityCommand { forward: 0.5, mode: RobotMode::Walk, stamp: t, ..Default::default() }, t);
        link.tick(t).unwrap();
    }
    // command reaches the robot one step late, then 30 ms latency, then a
    // 0.5 s ramp at 1 m/s^2: x = 0.5 (2 - 0.05 - 0.5) + 0.125
    let x = robot.pose_world.x;
    assert!((x - 0.85).abs() < 0.03, "{x}");
    let st = link.last_state.unwrap();
    assert!((st.forward - 0.5).abs() < 1e-3);
    assert!((st.pose_odom_from_robot.x - x).abs() < 0.02);
    // planner goes silent: after 200 ms the link sends zero and the robot stops
    for k in 201..=400 {
        let t = k as f64 * dt;
        robot.step(t, dt, &w).unwrap();
        link.tick(t).unwrap();
    }
    assert!(robot.velocity[0].abs() < 1e-9, "{}", robot.velocity[0]);
    let stopped_at = robot.pose_world.x;
    // 0.2 s watchdog + latency + 0.5 s ramp down: about 0.1 + 0.125 m further
    assert!(stopped_at - x > 0.2 && stopped_at - x < 0.3, "{}", stopped_at - x);
}

#[test]
fn camera_boxes_follow_the_pinhole_model_and_occlusion() {
    let cfg = SimCameraConfig::ideal();
    let rig = default_camera_rig();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let frames = render(&cfg, 0.0, Pose2::default(), &rig, &bare_world(vec![]), &[ped(7, 5.0, 0.0)], None, &mut rng);
    assert_eq!(frames.len(), 4);
    assert_eq!(frames[0].truth_boxes.len(), 1, "front camera sees the person");
    assert!(frames[1..].iter().all(|f| f.truth_boxes.is_empty()));
    let b = frames[0].truth_boxes[0].bbox_px;
    let fx = 320.0 / 40f64.to_radians().tan();
    assert!(((b[0] + b[2]) / 2.0 - 320.0).abs() < 1.0, "{b:?}");
    // top of head 1.2 m above the 0.5 m camera at 4.75..5.25 m
    let top = 240.0 - fx * 1.2 / 4.75;
    assert!((b[1] - top).abs() < 1.0, "{} vs {top}", b[1]);
    assert!((b[2] - b[0] - 2.0 * fx * 0.25 / 4.75).abs() < 3.0);
    // a wall in between hides the person
    let wall = bare_world(vec![ObstacleSpec::Box { kind: ObstacleKind::Wall, center: [2.5, 0.0], size: [0.2, 4.0, 3.0], yaw_deg: 0.0 }]);
    let frames = render(&cfg, 0.0, Pose2::default(), &rig, &wall, &[ped(7, 5.0, 0.0)], None, &mut rng);
    assert!(frames[0].truth_boxes.is_empty());
    // the robot turned left: now the right camera sees the person
    let frames = render(&cfg, 0.0, Pose2 { x: 0.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_2 }, &rig, &bare_world(vec![]), &[ped(7, 5.0, 0.0)], None, &mut rng);
    assert_eq!(frames[3].camera.name, "right");
    assert_eq!(frames[3].truth_boxes.len(), 1);
}

#[test]
fn head_on_pedestrians_avoid_each_other() {
    let w = bare_world(vec![]);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut crowd = Crowd::new(CrowdConfig { count: 0, ..Default::default() }, &w, &mut rng).unwrap();
    let mut a = ped(0, -5.0, 0.0);
    a.goal = [5.0, 0.05];
    let mut b = ped(1, 5.0, 0.0);
    b.goal = [-5.0, -0.05];
    crowd.peds = vec![a, b];
    let mut min_d = f64::MAX;
    for k in 0..300 {
        crowd.step(k as f64 * 0.04, 0.04, &w, Some(([100.0, 100.0], 0.35)), &mut rng);
        let d = (crowd.peds[0].pos[0] - crowd.peds[1].pos[0]).hypot(crowd.peds[0].pos[1] - crowd.peds[1].pos[1]);
        min_d = min_d.min(d);
    }
    assert!(min_d > 0.5, "came within {min_d} m");
    // and both made progress past each other
    assert!(crowd.peds[0].pos[0] > 0.0 && crowd.peds[1].pos[0] < 0.0);
}

#[test]
fn groups_gather_and_stand_close() {
    let w = World::new(WorldSpec::default());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cfg = CrowdConfig { count: 6, group_fraction: 1.0, group_size: [3, 3], walk_s: [1.0, 2.0], stand_s: [1000.0, 1001.0], ..Default::default() };
    let mut crowd = Crowd::new(cfg, &w, &mut rng).unwrap();
    assert_eq!(crowd.groups.len(), 2);
    for k in 0..2000 {
        crowd.step(k as f64 * 0.04, 0.04, &w, Some(([100.0, 100.0], 0.35)), &mut rng);
    }
    for g in &crowd.groups {
        assert!(matches!(g.phase, sheepdog_robot_io::sim::peds::GroupPhase::Standing { .. }), "{:?}", g.phase);
        for &i in &g.members {
            for &j in &g.members {
                let d = (crowd.peds[i].pos[0] - crowd.peds[j].pos[0]).hypot(crowd.peds[i].pos[1] - crowd.peds[j].pos[1]);
                assert!(d < 1.6, "members {i},{j} {d} m apart");
            }
        }
    }
}

#[test]
fn eth_ucy_trajectories_replay_from_shared_data() {
    let path = sheepdog_robot_io::shared_dir().join("data/eth-ucy/biwi_eth.txt");
    assert!(path.exists(), "missing shared data file {}", path.display());
    let tr = Trajectories::load(&path).unwrap();
    assert!(tr.tracks.len() > 300, "{}", tr.tracks.len());
    // first row of the file: frame 780 (t = 0), ped 1 at (8.46, 3.59)
    let p1 = &tr.tracks[&1];
    assert_eq!(p1[0], (0.0, 8.46, 3.59));
    // next frame 790 (t = 0.4 s) at (9.57, 3.79): halfway is the mean
    let (pos, vel) = Trajectories::position(p1, 0.2).unwrap();
    assert!((pos[0] - (8.46 + 9.57) / 2.0).abs() < 1e-9);
    assert!((vel[0] - (9.57 - 8.46) / 0.4).abs() < 1e-9);
    let w = World::new(WorldSpec::default());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut crowd = Crowd::new(CrowdConfig { replay: Some(path.display().to_string()), replay_offset: [1.0, 2.0], ..Default::default() }, &w, &mut rng).unwrap();
    crowd.step(0.2, 0.04, &w, Some(([0.0, 0.0], 0.35)), &mut rng);
    let c1 = crowd.peds.iter().find(|p| p.id == 1).unwrap();
    assert!(c1.active);
    assert!((c1.pos[0] - (pos[0] + 1.0)).abs() < 1e-9 && (c1.pos[1] - (pos[1] + 2.0)).abs() < 1e-9);
    assert!(Trajectories::parse("garbage\n", Path::new("bad.txt")).is_err());
}

#[test]
fn scene_files_load_and_bad_ones_name_the_file() {
    let ok = r#"
half_extent_m = 20.0
path_points = [[0.0, 0.0], [5.0, 5.0]]
patrol = [[0.0, 0.0], [10.0, 0.0]]
[[obstacles]]
shape = "box"
kind = "building"
center = [5.0, -5.0]
size = [4.0, 4.0, 6.0]
[[obstacles]]
shape = "cylinder"
kind = "lamp_post"
center = [2.0, 2.0]
radius = 0.1
height = 4.0
"#;
    let s = WorldSpec::from_toml(ok, Path::new("scene.toml")).unwrap();
    assert_eq!(s.obstacles.len(), 2);
    let w = World::new(s);
    assert!((w.clearance([5.0, 0.0]) - 3.0).abs() < 1e-6);
    let bad = ok.replace("radius = 0.1", "radius = -1.0");
    let e = WorldSpec::from_toml(&bad, Path::new("scene.toml")).unwrap_err().to_string();
    assert!(e.contains("scene.toml") && e.contains("obstacle 1"), "{e}");
    let e = WorldSpec::from_toml("obstacles = 3", Path::new("x.toml")).unwrap_err().to_string();
    assert!(e.contains("x.toml"), "{e}");
}

/// Drives a simulator open loop for its scenario's duration: forward at
/// 0.3 m/s while nothing stands within 1.5 m ahead (the world's truth is
/// enough for a test driver), the way a test rig would.
fn drive(scn: &Scenario, png: Option<&Path>) -> SimReport {
    let mut sim = Sim::new(scn).unwrap();
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let mut cmd = VelocityCommand { forward: 0.3, mode: RobotMode::Walk, ..Default::default() };
    for _ in 0..steps {
        let obs = sim.step(scn.step_s, &cmd).unwrap();
        let truth = sim.truth();
        let p = truth.pose_world;
        let blocked = truth.pedestrians.iter().any(|q| {
            let (dx, dy) = (q.pos[0] - p.x, q.pos[1] - p.y);
            let ahead = p.yaw.cos() * dx + p.yaw.sin() * dy;
            q.active && ahead > 0.0 && dx.hypot(dy) < 1.5
        });
        cmd = VelocityCommand { stamp: obs.time_s, forward: if blocked { 0.0 } else { 0.3 }, ..cmd };
    }
    if let Some(png) = png {
        sim.draw(png, &[]).unwrap();
    }
    sim.report(1.0)
}

fn short(seed: u64) -> Scenario {
    Scenario { seed, duration_s: 4.0, crowd: CrowdConfig { count: 20, ..Default::default() }, ..Default::default() }
}

#[test]
fn runs_are_deterministic_for_a_seed_and_exercise_the_drivers() {
    let a = drive(&short(7), None);
    let b = drive(&short(7), None);
    let c = drive(&short(8), None);
    let strip = |mut r: SimReport| {
        r.wall_seconds = 0.0;
        r.realtime_factor = 0.0;
        r
    };
    assert_eq!(strip(a.clone()), strip(b));
    assert_ne!(strip(a.clone()), strip(c));
    // 4 s of 10 Hz sweeps through the decoder (the first is cut at 0 deg)
    assert!(a.lidar_sweeps >= 39 && a.lidar_sweeps <= 40, "{}", a.lidar_sweeps);
    assert!(a.lidar_points > 39 * 8_000);
    // 4 cameras at 10 Hz
    assert_eq!(a.camera_frames, 160);
    assert_eq!(a.dropped_packets, 0);
    assert!(a.robot_distance_m > 0.5, "{}", a.robot_distance_m);
    // 100 Hz commands, answered by the simulated robot
    assert!(a.commands_sent >= 399 && a.states_received >= 390, "{} {}", a.commands_sent, a.states_received);
}

#[test]
fn closed_form_casts_agree_with_parry() {
    use parry3d::query::{Ray, RayCast};
    use parry3d::shape::Capsule;
    use sheepdog_robot_io::sim::world::ray_upright_capsule;
    let w = bare_world(vec![ObstacleSpec::Cylinder { kind: ObstacleKind::Tree, center: [3.0, 1.0], radius: 0.4, height: 5.0 }]);
    let cap = Capsule::new(nalgebra::Point3::new(3.0, 1.0, 0.25), nalgebra::Point3::new(3.0, 1.0, 1.45), 0.25);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut hits = 0;
    for _ in 0..2000 {
        use rand::Rng;
        let o: [f64; 3] = [rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0), rng.gen_range(0.0..7.0)];
        let tgt: [f64; 3] = [3.0 + rng.gen_range(-0.6..0.6), 1.0 + rng.gen_range(-0.6..0.6), rng.gen_range(-0.5..6.0)];
        let v = [tgt[0] - o[0], tgt[1] - o[1], tgt[2] - o[2]];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let d = [v[0] / n, v[1] / n, v[2] / n];
        let ray = Ray::new(nalgebra::Point3::new(o[0] as f32, o[1] as f32, o[2] as f32), nalgebra::Vector3::new(d[0] as f32, d[1] as f32, d[2] as f32));
        let ob = &w.obstacles[0];
        let (a, b) = (ob.cast_ray(&ray, 100.0), ob.cast_ray_parry(&ray, 100.0));
        if a.is_some() != b.is_some() {
            let sdf = |p: [f64; 3]| {
                let dxy = (p[0] - 3.0).hypot(p[1] - 1.0) - 0.4;
                let dz = (-p[2]).max(p[2] - 5.0);
                dxy.max(dz).min(0.0) + dxy.max(0.0).hypot(dz.max(0.0))
            };
            let gap = closest_approach(o, d, sdf);
            assert!(gap.abs() < 1e-2, "cylinder {o:?} {d:?}: {a:?} {b:?}, closest approach {gap}");
            continue;
        }
        if let (Some(a), Some(b)) = (a, b) {
            // parry casts cylinders by GJK, to its own tolerance
            assert!((a - b).abs() < 3e-3, "{a} {b}");
            hits += 1;
        }
        let a = ray_upright_capsule(o, d, [3.0, 1.0], 0.25, 0.0, 1.7);
        let b = cap.cast_ray(&nalgebra::Isometry3::identity(), &ray, 100.0, true);
        if a.is_some() != b.is_some() {
            // Only a graze may disagree: parry's GJK decides those within its
            // tolerance. Sample the ray's closest approach to the surface.
            let gap = closest_approach(o, d, |p| {
                let zc = p[2].clamp(0.25, 1.45);
                ((p[0] - 3.0).powi(2) + (p[1] - 1.0).powi(2) + (p[2] - zc).powi(2)).sqrt() - 0.25
            });
            assert!(gap.abs() < 1e-2, "capsule {o:?} {d:?}: {a:?} {b:?}, closest approach {gap}");
            continue;
        }
        if let (Some(a), Some(b)) = (a, b) {
            // The closed form's hit lies exactly on the surface ...
            let p = [o[0] + a * d[0], o[1] + a * d[1], o[2] + a * d[2]];
            let zc = p[2].clamp(0.25, 1.45);
            let dist = ((p[0] - 3.0).powi(2) + (p[1] - 1.0).powi(2) + (p[2] - zc).powi(2)).sqrt();
            assert!((dist - 0.25).abs() < 1e-9 || a == 0.0, "off surface by {}", dist - 0.25);
            // ... and parry's GJK, which stops at its own tolerance, agrees to a centimetre.
            assert!((a as f32 - b).abs() < 1e-2, "{a} {b}");
        }
    }
    assert!(hits > 500, "{hits}");
}

/// Smallest signed distance to a surface along a ray, sampled every mm.
fn closest_approach(o: [f64; 3], d: [f64; 3], sdf: impl Fn([f64; 3]) -> f64) -> f64 {
    (0..20_000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            sdf([o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]])
        })
        .fold(f64::MAX, f64::min)
}

#[test]
fn a_pedestrian_stuck_behind_a_wall_gives_up_its_goal() {
    // A wall across the way and the goal right behind it.
    let w = World::new(WorldSpec {
        half_extent_m: 50.0,
        obstacles: vec![ObstacleSpec::Box { kind: ObstacleKind::Wall, center: [0.0, 0.0], size: [0.4, 30.0, 2.0], yaw_deg: 0.0 }],
        path_points: vec![[-10.0, 20.0], [-10.0, -20.0]],
        patrol: vec![[0.0, 0.0]],
    });
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut crowd = Crowd::new(CrowdConfig { count: 0, ..Default::default() }, &w, &mut rng).unwrap();
    let mut p = ped(0, -3.0, 0.0);
    p.goal = [3.0, 0.0];
    crowd.peds = vec![p];
    for k in 0..250 {
        crowd.step(k as f64 * 0.04, 0.04, &w, Some(([100.0, 100.0], 0.35)), &mut rng);
    }
    // after ~4 s pressed against the wall it heads for a path point instead
    let g = crowd.peds[0].goal;
    assert!(g[0] < -7.0 && g[1].abs() > 17.0, "goal {g:?}");
    assert!(crowd.peds[0].pos[0] < -0.2 - 0.25 + 0.05, "never crosses the wall: {:?}", crowd.peds[0].pos);
}

#[test]
fn scenario_files_override_defaults_and_bad_values_are_named() {
    let dir = std::env::temp_dir().join(format!("sheepdog-scn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("scene.toml"), "patrol = [[1.0, 2.0]]\npath_points = [[0.0, 0.0]]\nhalf_extent_m = 30.0\n").unwrap();
    std::fs::write(dir.join("s.toml"), "seed = 42\nduration_s = 12.5\nworld_file = \"scene.toml\"\n[crowd]\ncount = 7\n[lidar]\nrange_noise_m = 0.0\n").unwrap();
    let s = Scenario::load(&dir.join("s.toml")).unwrap();
    assert_eq!((s.seed, s.duration_s, s.crowd.count), (42, 12.5, 7));
    assert_eq!(s.lidar.range_noise_m, 0.0);
    assert_eq!(s.lidar.rpm, 600.0, "unset fields keep defaults");
    assert_eq!(s.world.patrol, vec![[1.0, 2.0]]);
    assert_eq!(s.world.half_extent_m, 30.0);
    std::fs::write(dir.join("bad.toml"), "step_s = 0.5\n").unwrap();
    let e = Scenario::load(&dir.join("bad.toml")).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("step_s"), "{e}");
    std::fs::write(dir.join("typo.toml"), "seed = \"x\"\n").unwrap();
    assert!(Scenario::load(&dir.join("typo.toml")).unwrap_err().to_string().contains("typo.toml"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn lidar_mount_matches_the_simulated_sensor() {
    use sheepdog_robot_io::types::{robot_from_lidar, LIDAR_HEIGHT_M};
    assert_eq!(SimLidarConfig::default().height_m, LIDAR_HEIGHT_M);
    // a ground return in the lidar frame lands on z = 0 in the robot frame
    let pts = one_sweep(&bare_world(vec![]), &[], Pose2::default(), 0.0);
    let p = robot_from_lidar() * nalgebra::Point3::new(pts[0].x as f64, pts[0].y as f64, pts[0].z as f64);
    assert!(p.z.abs() < 0.01, "{}", p.z);
}

#[test]
fn the_shipped_example_scenario_loads_and_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/small-plaza.toml");
    let mut s = Scenario::load(&path).unwrap();
    assert_eq!((s.seed, s.crowd.count, s.world.obstacles.len(), s.world.patrol.len()), (7, 25, 4, 4));
    s.duration_s = 3.0;
    let r = drive(&s, None);
    assert_eq!(r.pedestrians, 25);
    assert_eq!(r.camera_frames, 120);
    assert!(r.lidar_sweeps >= 29);
}

#[test]
fn birds_eye_png_shows_obstacles_and_the_robot_path() {
    let dir = std::env::temp_dir().join(format!("sheepdog-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("run.png");
    let s = Scenario { duration_s: 3.0, crowd: CrowdConfig { count: 5, ..Default::default() }, ..Default::default() };
    drive(&s, Some(&png));
    let img = image::open(&png).unwrap().to_rgb8();
    // 100 m at 10 px/m
    assert_eq!(img.dimensions(), (1000, 1000));
    // building centre (-28, 28) is building grey; the start (0, -2) is on the red robot path
    assert_eq!(img.get_pixel(220, 220).0, [120, 120, 130]);
    let (x, y) = (500, 520);
    let red = (-3i32..=3).flat_map(|dy| (-3i32..=3).map(move |dx| (dx, dy))).any(|(dx, dy)| img.get_pixel((x + dx) as u32, (y + dy) as u32).0 == [220, 30, 30]);
    assert!(red, "robot path at the start pose");
    std::fs::remove_dir_all(&dir).ok();
}

/// Walks open loop on an empty field (forward at 0.6 m/s, a slow left
/// curve): returns the true pose, the HighState odometry (start frame) and
/// the true distance walked.
fn open_loop_walk(seed: u64, odometry: OdometryDrift, seconds: f64) -> (Pose2, Pose2, f64) {
    let world = WorldSpec { half_extent_m: 100.0, obstacles: vec![], path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] };
    let scn = Scenario { seed, world, crowd: CrowdConfig { count: 0, ..Default::default() }, start: Pose2::default(), robot: SimRobotConfig { odometry, ..Default::default() }, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let mut odo = None;
    let steps = (seconds / scn.step_s).round() as usize;
    for k in 0..steps {
        let cmd = VelocityCommand { stamp: k as f64 * scn.step_s, forward: 0.6, yaw_rate: 0.02, mode: RobotMode::Walk, ..Default::default() };
        let obs = sim.step(scn.step_s, &cmd).unwrap();
        if let Some(s) = obs.state {
            odo = Some(s.pose_odom_from_robot);
        }
    }
    let distance = sim.report(1.0).robot_distance_m;
    (sim.truth().pose_world, odo.unwrap(), distance)
}

#[test]
fn the_laikago_odometry_drifts_like_a_legged_robots_and_the_truth_does_not() {
    let seconds = 40.0;
    let (truth, perfect, _) = open_loop_walk(3, OdometryDrift::none(), seconds);
    // Without drift the HighState pose is the true one (start at the origin; f32 on the wire).
    assert!((truth.x - perfect.x).abs() < 1e-3 && (truth.y - perfect.y).abs() < 1e-3 && (truth.yaw - perfect.yaw).abs() < 1e-4, "{truth:?} {perfect:?}");
    for seed in [3, 4] {
        let (t, odo, distance) = open_loop_walk(seed, OdometryDrift::default(), seconds);
        // The drift changes what the robot is told, never where it is.
        assert_eq!(t, truth, "seed {seed}");
        let odo_distance = odo.x.hypot(odo.y);
        let chord = t.x.hypot(t.y);
        let rel = odo_distance / chord - 1.0;
        assert!(distance > 20.0, "{distance}");
        assert!(rel > 0.015 && rel < 0.06, "seed {seed}: distance error {rel}");
        let yaw_deg_per_min = (odo.yaw - t.yaw).to_degrees().abs() / (seconds / 60.0);
        assert!(yaw_deg_per_min > 0.3 && yaw_deg_per_min < 6.0, "seed {seed}: {yaw_deg_per_min} deg/min");
    }
    // Deterministic per seed, different between seeds.
    assert_eq!(open_loop_walk(4, OdometryDrift::default(), 5.0), open_loop_walk(4, OdometryDrift::default(), 5.0));
    assert_ne!(open_loop_walk(4, OdometryDrift::default(), 5.0).1, open_loop_walk(5, OdometryDrift::default(), 5.0).1);
}
