//! The rules assembled: each rule through `Safety::filter`, with values.


use sheepdog_robot_io::types::{RobotMode, VelocityCommand};

use super::*;

const NOW: f64 = 100.0;

/// Sensor times, all fresh, and what the scene holds.
struct Scene {
    cams: Vec<Option<f64>>,
    names: Vec<String>,
    sweep: Vec<[f32; 3]>,
    people: Vec<[f64; 2]>,
    last_sweep_s: Option<f64>,
    last_state_s: Option<f64>,
    operator_stop: bool,
}

impl Scene {
    fn fresh() -> Self {
        Self {
            cams: vec![Some(NOW - 0.05); 4],
            names: ["front", "left", "back", "right"].iter().map(|s| s.to_string()).collect(),
            sweep: Vec::new(),
            people: Vec::new(),
            last_sweep_s: Some(NOW - 0.1),
            last_state_s: Some(NOW - 0.02),
            operator_stop: false,
        }
    }
    fn with_sweep(sweep: &[[f32; 3]]) -> Self {
        Self { sweep: sweep.to_vec(), ..Self::fresh() }
    }
    fn inputs(&self) -> SafetyInputs<'_> {
        SafetyInputs {
            now_s: NOW,
            last_sweep_s: self.last_sweep_s,
            last_state_s: self.last_state_s,
            last_camera_s: &self.cams,
            camera_names: &self.names,
            sweep_robot: &self.sweep,
            people_robot: &self.people,
            operator_stop: self.operator_stop,
        }
    }
}

fn walk(forward: f64, side: f64, yaw_rate: f64) -> VelocityCommand {
    VelocityCommand { stamp: NOW - 0.05, forward, side, yaw_rate, mode: RobotMode::Walk, body_height: 0.0 }
}

fn filter_once(cmd: &VelocityCommand, scene: &Scene) -> Verdict {
    Safety::new(SafetyConfig::default()).filter(cmd, &scene.inputs())
}

fn assert_stopped(v: &Verdict, reason: Reason) {
    assert_eq!(v.action, Action::Stop);
    assert!(v.reasons.contains(&reason), "{:?}", v.reasons);
    assert_eq!((v.command.forward, v.command.side, v.command.yaw_rate), (0.0, 0.0, 0.0));
    assert_eq!(v.command.mode, RobotMode::Walk, "a stop is zero velocity, not Idle");
}

#[test]
fn fresh_sensors_and_a_clear_corridor_pass_unchanged() {
    let cmd = walk(0.6, 0.0, 0.4);
    let v = filter_once(&cmd, &Scene::with_sweep(&[[3.0, 0.0, 0.5], [0.8, 0.0, 0.1], [-0.6, 0.0, 0.5], [0.8, 1.0, 0.5]]));
    assert_eq!(v, Verdict { command: cmd, action: Action::Pass, reasons: vec![], clearance_m: v.clearance_m });
    assert!((v.clearance_m.unwrap() - 2.65).abs() < 1e-6);
}

#[test]
fn obstacle_at_one_metre_halves_the_speed_exactly() {
    // Radius 0.25 so the f32 return at 1.25 m is exactly 1.0 m from the edge.
    let config = SafetyConfig { robot_radius_m: 0.25, ..Default::default() };
    let v = Safety::new(config).filter(&walk(0.6, 0.0, 0.2), &Scene::with_sweep(&[[1.25, 0.0, 0.5]]).inputs());
    assert_eq!((v.command.forward, v.command.side, v.command.yaw_rate), (0.3, 0.0, 0.2));
    assert_eq!((v.action, v.reasons.as_slice(), v.clearance_m), (Action::Slow, &[Reason::ObstacleSlow][..], Some(1.0)));
    // The default footprint: the same return 1.35 m out, 1.0 m from its edge.
    let v = filter_once(&walk(0.4, 0.3, 0.0), &Scene::with_sweep(&[[1.08, 0.81, 0.5]]));
    assert!((v.command.forward - 0.2).abs() < 1e-6 && (v.command.side - 0.15).abs() < 1e-6, "{:?}", v.command);
}

#[test]
fn obstacle_inside_stop_distance_zeroes_translation_but_not_rotation() {
    let v = filter_once(&walk(0.6, 0.0, 0.7), &Scene::with_sweep(&[[0.7, 0.1, 0.5]]));
    assert_eq!((v.command.forward, v.command.side, v.command.yaw_rate, v.command.mode), (0.0, 0.0, 0.7, RobotMode::Walk));
    assert_eq!((v.action, v.reasons.as_slice()), (Action::Stop, &[Reason::ObstacleStop][..]));
    assert!((v.clearance_m.unwrap() - 0.35).abs() < 1e-6);
}

#[test]
fn robot_may_back_away_or_move_aside_from_an_obstacle() {
    let scene = Scene::with_sweep(&[[0.6, 0.0, 0.5]]);
    let back = walk(-0.3, 0.0, 0.0);
    assert_eq!(filter_once(&back, &scene).command, back);
    let aside = walk(0.0, -0.3, 0.0);
    assert_eq!(filter_once(&aside, &scene).action, Action::Pass);
    // The same return stops a sideways step towards it once it is on that side.
    let v = filter_once(&walk(0.0, 0.3, 0.0), &Scene::with_sweep(&[[0.0, 0.6, 0.5]]));
    assert_eq!((v.action, v.command.side), (Action::Stop, 0.0));
}

#[test]
fn kerbs_and_overhangs_do_not_stop_the_robot() {
    let cmd = walk(0.5, 0.0, 0.0);
    assert_eq!(filter_once(&cmd, &Scene::with_sweep(&[[0.6, 0.0, 0.25], [0.6, 0.0, 1.1], [f32::NAN, 0.0, 0.5]])).action, Action::Pass);
}

#[test]
fn person_nearby_caps_the_speed() {
    let scene = Scene { people: vec![[1.0, -0.5], [5.0, 0.0]], ..Scene::fresh() };
    let v = filter_once(&walk(0.48, -0.36, 0.5), &scene);
    assert!((v.command.forward - 0.24).abs() < 1e-12 && (v.command.side + 0.18).abs() < 1e-12 && v.command.yaw_rate == 0.5, "{:?}", v.command);
    assert_eq!((v.action, v.reasons.as_slice()), (Action::Slow, &[Reason::PersonNear][..]));
    let slow = walk(0.2, 0.0, 0.0);
    assert_eq!(filter_once(&slow, &scene).command, slow, "already slow enough: no intervention");
}

#[test]
fn each_watchdog_stops_the_robot() {
    let cmd = walk(0.5, 0.0, 0.3);
    assert_stopped(&filter_once(&cmd, &Scene { last_sweep_s: None, ..Scene::fresh() }), Reason::LidarTimeout);
    assert_stopped(&filter_once(&cmd, &Scene { last_sweep_s: Some(NOW - 0.31), ..Scene::fresh() }), Reason::LidarTimeout);
    assert_stopped(&filter_once(&cmd, &Scene { last_state_s: Some(NOW - 0.5), ..Scene::fresh() }), Reason::StateTimeout);
    let mut scene = Scene::fresh();
    scene.cams[2] = Some(NOW - 1.2);
    let v = filter_once(&cmd, &scene);
    assert_stopped(&v, Reason::CameraTimeout);
    assert_eq!(v.reasons, [Reason::CameraTimeout]);
    scene.cams[2] = Some(NOW - 0.9);
    assert_eq!(filter_once(&cmd, &scene).action, Action::Pass);
}

#[test]
fn stale_invalid_or_operator_stopped_commands_stop() {
    let scene = Scene::fresh();
    assert_stopped(&filter_once(&VelocityCommand { stamp: NOW - 0.4, ..walk(0.5, 0.0, 0.0) }, &scene), Reason::CommandTimeout);
    let v = filter_once(&walk(f64::NAN, 0.0, 0.3), &scene);
    assert_stopped(&v, Reason::InvalidCommand);
    assert_eq!(v.clearance_m, None);
    assert_stopped(&filter_once(&walk(0.2, 0.0, f64::INFINITY), &scene), Reason::InvalidCommand);
    let v = filter_once(&walk(0.3, 0.0, 0.3), &Scene { operator_stop: true, ..Scene::fresh() });
    assert_stopped(&v, Reason::OperatorStop);
    assert_eq!(v.reasons, [Reason::OperatorStop]);
}

#[test]
fn absolute_limits_clamp_and_say_so() {
    let v = filter_once(&walk(1.6, 0.2, -2.0), &Scene::fresh());
    assert_eq!((v.command.forward, v.command.side, v.command.yaw_rate), (0.8, 0.1, -1.5));
    assert_eq!((v.action, v.reasons.as_slice()), (Action::Slow, &[Reason::SpeedLimit][..]));
}

#[test]
fn every_applying_rule_is_listed() {
    let mut scene = Scene::with_sweep(&[[0.6, 0.0, 0.5]]);
    scene.last_sweep_s = None;
    scene.people = vec![[0.5, 0.5]];
    let v = filter_once(&walk(1.6, 0.0, 0.0), &scene);
    assert_eq!(v.reasons, [Reason::ObstacleStop, Reason::PersonNear, Reason::LidarTimeout, Reason::SpeedLimit]);
    assert_stopped(&v, Reason::LidarTimeout);
}

#[test]
fn report_counts_episodes_across_ticks() {
    let mut safety = Safety::new(SafetyConfig::default());
    let cmd = walk(0.6, 0.0, 0.0);
    let near = Scene::with_sweep(&[[0.7, 0.0, 0.5]]);
    let mid = Scene::with_sweep(&[[1.35, 0.0, 0.5]]);
    let clear = Scene::fresh();
    let mut silent = Scene::fresh();
    silent.cams[1] = None;
    let run = [&clear, &mid, &mid, &near, &near, &near, &clear, &silent, &silent, &clear, &silent, &near];
    for scene in run {
        safety.filter(&cmd, &scene.inputs());
    }
    let r = safety.report();
    // Stop runs: near x3, silent x2, silent then near; one slow run: mid x2.
    assert_eq!((r.stops, r.slowdowns, r.ticks, r.stop_ticks, r.slow_ticks), (3, 1, 12, 7, 2));
    assert_eq!(r.interventions_by_reason.get("obstacle_stop"), Some(&2));
    assert_eq!(r.interventions_by_reason.get("camera_timeout"), Some(&2));
    assert_eq!(r.interventions_by_reason.get("obstacle_slow"), Some(&1));
    assert_eq!(r.ticks_by_reason.get("camera_timeout"), Some(&3));
    assert!((r.min_clearance_m.unwrap() - 0.35).abs() < 1e-6);
}

