//! Scenario and robot configuration as a careless user (or a crafted file)
//! writes it: negative, NaN and infinite limits, empty and infinite random
//! ranges, tiny and non-finite worlds. Every `validate` names the field;
//! the code paths themselves never panic on such values (they fail safe:
//! a bad limit stops that motion).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::laikago::{CommandScheduler, FullScale, LinkConfig, VelocityLimits};
use sheepdog_robot_io::sim::camera::SimCameraConfig;
use sheepdog_robot_io::sim::lidar::SimLidarConfig;
use sheepdog_robot_io::sim::peds::{Crowd, CrowdConfig, SocialForceParams};
use sheepdog_robot_io::sim::robot::{SimLaikago, SimRobotConfig};
use sheepdog_robot_io::sim::world::{World, WorldSpec};
use sheepdog_robot_io::sim::Scenario;
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

fn err_of(r: Result<(), String>) -> String {
    r.expect_err("a bad value must be an error")
}

fn bare_spec(h: f64) -> WorldSpec {
    WorldSpec { half_extent_m: h, obstacles: vec![], path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] }
}

#[test]
fn defaults_are_valid() {
    let s = Scenario::default();
    s.link.validate().unwrap();
    s.robot.validate().unwrap();
    s.crowd.validate().unwrap();
    s.world.validate().unwrap();
    s.lidar.validate().unwrap();
    s.camera.validate().unwrap();
}

#[test]
fn link_config_names_the_field() {
    let with = |f: &dyn Fn(&mut LinkConfig)| {
        let mut c = LinkConfig::default();
        f(&mut c);
        err_of(c.validate())
    };
    assert_eq!(with(&|c| c.watchdog_s = f64::INFINITY), "link.watchdog_s: inf must be finite");
    assert_eq!(with(&|c| c.watchdog_s = f64::NAN), "link.watchdog_s: NaN must be finite");
    assert!(with(&|c| c.watchdog_s = 0.0).starts_with("link.watchdog_s: 0 is outside"));
    assert!(with(&|c| c.watchdog_s = 0.005).starts_with("link.watchdog_s"));
    assert!(with(&|c| { c.rate_hz = 10.0; c.watchdog_s = 0.05 }).contains("shorter than one command period"));
    assert!(with(&|c| c.rate_hz = 0.0).starts_with("link.rate_hz"));
    assert!(with(&|c| c.limits.forward_max_mps = -0.5).starts_with("link.limits.forward_max_mps: -0.5 is outside"));
    assert_eq!(with(&|c| c.limits.side_max_mps = f64::NAN), "link.limits.side_max_mps: NaN must be finite");
    assert!(with(&|c| c.full_scale.forward_mps = 0.0).starts_with("link.full_scale.forward_mps"));
    assert!(with(&|c| c.full_scale.yaw_rate_rps = f64::NEG_INFINITY).starts_with("link.full_scale.yaw_rate_rps"));
}

#[test]
fn bad_limits_stop_the_motion_instead_of_panicking() {
    let cmd = VelocityCommand { forward: 0.5, side: -0.2, yaw_rate: 0.7, body_height: 0.05, mode: RobotMode::Walk, stamp: 0.0 };
    for bad in [-1.0, f64::NAN, f64::NEG_INFINITY] {
        let lim = VelocityLimits { forward_max_mps: bad, backward_max_mps: bad, side_max_mps: bad, yaw_rate_max_rps: bad, body_height_max_m: bad };
        let c = lim.clamp(&cmd);
        assert_eq!((c.forward, c.side, c.yaw_rate, c.body_height), (0.0, 0.0, 0.0, 0.0), "limit {bad}");
    }
    // An infinite limit is not a limit either: it counts as 0.
    let lim = VelocityLimits { forward_max_mps: f64::INFINITY, ..Default::default() };
    assert_eq!(lim.clamp(&cmd).forward, 0.0, "an infinite limit counts as not set");
}

#[test]
fn a_non_finite_watchdog_still_zeroes_a_silent_planner() {
    let walk = VelocityCommand { forward: 0.4, mode: RobotMode::Walk, ..Default::default() };
    for w in [f64::INFINITY, f64::NAN] {
        let mut s = CommandScheduler::new(LinkConfig { watchdog_s: w, ..Default::default() });
        s.set_command(walk, 1.0);
        // NaN used to stop the robot for ever, inf to never stop it: both act as the default 0.2 s.
        assert_eq!(s.effective(1.1).forward, 0.4, "watchdog {w}");
        assert_eq!(s.effective(1.25).forward, 0.0, "watchdog {w}");
        assert!(s.watchdog_tripped);
    }
    let mut s = CommandScheduler::new(LinkConfig { watchdog_s: 1e9, ..Default::default() });
    s.set_command(walk, 0.0);
    assert_eq!(s.effective(2.5).forward, 0.0, "a huge watchdog is held at 2 s");
    let mut s = CommandScheduler::new(LinkConfig { rate_hz: f64::NAN, ..Default::default() });
    assert!(s.poll(0.0).is_some() && s.poll(0.005).is_none() && s.poll(0.0101).is_some(), "a NaN rate runs at the default 100 Hz");
}

#[test]
fn robot_config_names_the_field_and_steps_without_panicking() {
    let with = |f: &dyn Fn(&mut SimRobotConfig)| {
        let mut c = SimRobotConfig::default();
        f(&mut c);
        err_of(c.validate())
    };
    assert!(with(&|c| c.max_accel_mps2 = -1.0).starts_with("robot.max_accel_mps2: -1 is outside"));
    assert_eq!(with(&|c| c.max_yaw_accel_rps2 = f64::NAN), "robot.max_yaw_accel_rps2: NaN must be finite");
    assert!(with(&|c| c.latency_s = 5.0).starts_with("robot.latency_s"));
    assert!(with(&|c| c.radius_m = 0.0).starts_with("robot.radius_m"));
    assert!(with(&|c| c.command_timeout_s = f64::INFINITY).starts_with("robot.command_timeout_s"));
    assert!(with(&|c| c.limits.forward_max_mps = -2.0).starts_with("robot.limits.forward_max_mps"));
    assert!(with(&|c| c.full_scale = FullScale { side_mps: 0.0, ..Default::default() }).starts_with("robot.full_scale.side_mps"));

    // The same values in a running simulated robot: no panic, no motion.
    let world = World::new(bare_spec(20.0));
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let cfg = SimRobotConfig { max_accel_mps2: bad, max_yaw_accel_rps2: bad, latency_s: bad, command_timeout_s: bad, ..Default::default() };
        let mut r = SimLaikago::bind(cfg, Pose2::default()).unwrap();
        for k in 1..=20 {
            r.step(k as f64 * 0.01, 0.01, &world).unwrap();
        }
        assert_eq!(r.velocity, [0.0; 3]);
    }
}

#[test]
fn crowd_config_names_the_field() {
    let with = |f: &dyn Fn(&mut CrowdConfig)| {
        let mut c = CrowdConfig::default();
        f(&mut c);
        err_of(c.validate())
    };
    assert_eq!(with(&|c| c.walk_s = [0.0, f64::INFINITY]), "crowd.walk_s: upper bound inf must be finite");
    assert_eq!(with(&|c| c.stand_s = [f64::NAN, 3.0]), "crowd.stand_s: lower bound NaN must be finite");
    assert_eq!(with(&|c| c.walk_s = [-5.0, 3.0]), "crowd.walk_s: lower bound -5 is outside 0..=1000000");
    assert_eq!(with(&|c| c.stand_s = [10.0, 1.0]), "crowd.stand_s: range [10, 1] is empty (lower bound above upper)");
    assert_eq!(with(&|c| c.count = 1_000_000), "crowd.count: 1000000 is more than 10000");
    assert!(with(&|c| c.group_size = [5, 2]).starts_with("crowd.group_size"));
    assert!(with(&|c| c.group_fraction = f64::NAN).starts_with("crowd.group_fraction"));
    assert!(with(&|c| c.replay_offset = [f64::INFINITY, 0.0]).starts_with("crowd.replay_offset"));
    assert!(with(&|c| c.params = SocialForceParams { relaxation_s: 0.0, ..Default::default() }).starts_with("crowd.params.relaxation_s"));
    assert!(with(&|c| c.params.lambda = 2.0).starts_with("crowd.params.lambda"));
    // Crowd::new refuses them as errors (an infinite range used to panic in gen_range).
    let world = World::new(bare_spec(20.0));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cfg = CrowdConfig { walk_s: [0.0, f64::INFINITY], ..Default::default() };
    let e = Crowd::new(cfg, &world, &mut rng).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("crowd.walk_s"), "{e}");
}

#[test]
fn world_spec_names_the_field_and_a_tiny_world_does_not_panic() {
    assert_eq!(err_of(bare_spec(f64::NAN).validate()), "world.half_extent_m: NaN must be finite");
    assert_eq!(err_of(bare_spec(0.1).validate()), "world.half_extent_m: 0.1 is outside 10..=500");
    assert_eq!(err_of(bare_spec(1e9).validate()), "world.half_extent_m: 1000000000 is outside 10..=500");
    let mut s = bare_spec(20.0);
    s.patrol.push([f64::NAN, 1.0]);
    assert_eq!(err_of(s.validate()), "world.patrol[1]: [NaN, 1.0] must be finite");
    let mut s = bare_spec(20.0);
    s.path_points = vec![[25.0, 0.0]];
    assert!(err_of(s.validate()).starts_with("world.path_points[0]: [25.0, 0.0] lies outside the world"));
    // A world smaller than a pedestrian (built directly, past validation): pedestrians step without a panic.
    let world = World::new(bare_spec(0.1));
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut crowd = Crowd::new(CrowdConfig { count: 5, ..Default::default() }, &world, &mut rng).unwrap();
    for k in 1..=10 {
        crowd.step(k as f64 * 0.04, 0.04, &world, Some(([0.0, 0.0], 0.35)), &mut rng);
    }
    assert!(crowd.peds.iter().all(|p| p.pos == [0.0, 0.0]), "pinned at the centre");
}

#[test]
fn sensor_configs_name_the_field() {
    let lidar = |f: &dyn Fn(&mut SimLidarConfig)| {
        let mut c = SimLidarConfig::default();
        f(&mut c);
        err_of(c.validate())
    };
    assert!(lidar(&|c| c.rpm = 0.0).starts_with("lidar.rpm: 0 is outside"));
    assert_eq!(lidar(&|c| c.rpm = f64::INFINITY), "lidar.rpm: inf must be finite");
    assert!(lidar(&|c| c.dropout = 1.5).starts_with("lidar.dropout"));
    assert!(lidar(&|c| c.range_noise_m = -0.1).starts_with("lidar.range_noise_m"));
    assert!(lidar(&|c| c.height_m = f64::NAN).starts_with("lidar.height_m"));
    let camera = |f: &dyn Fn(&mut SimCameraConfig)| {
        let mut c = SimCameraConfig::default();
        f(&mut c);
        err_of(c.validate())
    };
    assert_eq!(camera(&|c| c.rate_hz = f64::NAN), "camera.rate_hz: NaN must be finite");
    assert!(camera(&|c| c.miss_probability = -1.0).starts_with("camera.miss_probability"));
    assert!(camera(&|c| c.noise_px = f64::INFINITY).starts_with("camera.noise_px"));
    assert!(camera(&|c| c.max_range_m = 0.0).starts_with("camera.max_range_m"));
}

#[test]
fn scenario_toml_with_inf_and_nan_parses_and_each_part_rejects_it() {
    // TOML spells them `inf` and `nan`: they reach the structs unless validated.
    let cases = [
        ("[link]\nwatchdog_s = inf\n", "link.watchdog_s"),
        ("[link.limits]\nforward_max_mps = -1.0\n", "link.limits.forward_max_mps"),
        ("[robot]\nmax_accel_mps2 = -2.0\n", "robot.max_accel_mps2"),
        ("[crowd]\nwalk_s = [0.0, inf]\n", "crowd.walk_s"),
        ("[world]\nhalf_extent_m = 0.5\n", "world.half_extent_m"),
        ("[lidar]\nrpm = nan\n", "lidar.rpm"),
        ("[camera]\nmiss_probability = 3.0\n", "camera.miss_probability"),
    ];
    for (text, field) in cases {
        let s: Scenario = toml::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let all = [s.link.validate(), s.robot.validate(), s.crowd.validate(), s.world.validate(), s.lidar.validate(), s.camera.validate()];
        let errs: Vec<String> = all.into_iter().filter_map(|r| r.err()).collect();
        assert_eq!(errs.len(), 1, "{text}: {errs:?}");
        assert!(errs[0].starts_with(field), "{text}: {errs:?}");
    }
}
