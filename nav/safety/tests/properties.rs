//! Properties of `Safety::filter` over random sweeps and commands, checked
//! against the rules restated here from first principles (not the crate's own
//! helpers): nothing in the corridor within the stop distance is ever driven
//! towards, the absolute limits always hold, and with fresh sensors and
//! nothing near the planner's command goes out unchanged (except clamping).

use proptest::prelude::*;
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
use sheepdog_safety::{Action, Safety, SafetyConfig, SafetyInputs};

const NOW: f64 = 50.0;

/// A coordinate: mostly ordinary, sometimes NaN or infinite.
fn coord(range: std::ops::Range<f32>) -> impl Strategy<Value = f32> {
    prop_oneof![8 => range, 1 => Just(f32::NAN), 1 => Just(f32::INFINITY), 1 => Just(f32::NEG_INFINITY)]
}

fn point() -> impl Strategy<Value = [f32; 3]> {
    (coord(-3.0..3.0), coord(-3.0..3.0), coord(-0.2..1.4)).prop_map(|(x, y, z)| [x, y, z])
}

/// A speed: mostly ordinary (often beyond the limits), sometimes zero or NaN.
fn speed(range: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![10 => range, 1 => Just(0.0), 1 => Just(f64::NAN)]
}

fn command() -> impl Strategy<Value = VelocityCommand> {
    (speed(-2.0..2.0), speed(-1.0..1.0), speed(-3.0..3.0)).prop_map(|(forward, side, yaw_rate)| VelocityCommand {
        stamp: NOW - 0.05,
        forward,
        side,
        yaw_rate,
        mode: RobotMode::Walk,
        body_height: 0.0,
    })
}

fn fresh_inputs<'a>(cams: &'a [Option<f64>], names: &'a [String], sweep: &'a [[f32; 3]], people: &'a [[f64; 2]]) -> SafetyInputs<'a> {
    SafetyInputs {
        now_s: NOW,
        last_sweep_s: Some(NOW - 0.1),
        last_state_s: Some(NOW - 0.01),
        last_camera_s: cams,
        camera_names: names,
        sweep_robot: sweep,
        people_robot: people,
        operator_stop: false,
    }
}

fn assert_within_limits(out: &VelocityCommand, c: &SafetyConfig) {
    assert!(out.forward.abs() <= c.max_forward_mps, "{out:?}");
    assert!(out.side.abs() <= c.max_side_mps, "{out:?}");
    assert!(out.yaw_rate.abs() <= c.max_yaw_rate, "{out:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn never_drives_towards_a_close_return_and_never_exceeds_limits(
        sweep in prop::collection::vec(point(), 0..60),
        people in prop::collection::vec((-4.0..4.0f64, -4.0..4.0f64).prop_map(|(x, y)| [x, y]), 0..3),
        cmd in command(),
    ) {
        let c = SafetyConfig::default();
        let cams = [Some(NOW - 0.2); 4];
        let v = Safety::new(c.clone()).filter(&cmd, &fresh_inputs(&cams, &[], &sweep, &people));
        let out = v.command;
        prop_assert!(out.forward.is_finite() && out.side.is_finite() && out.yaw_rate.is_finite());
        assert_within_limits(&out, &c);
        let speed = out.forward.hypot(out.side);
        if speed > 0.0 {
            let u = [out.forward / speed, out.side / speed];
            let tol = 1e-9;
            for p in &sweep {
                let [x, y, z] = p.map(f64::from);
                if !(x.is_finite() && y.is_finite() && z >= c.min_obstacle_height_m && z <= c.max_obstacle_height_m) {
                    continue;
                }
                let along = x * u[0] + y * u[1];
                let lateral = (x * u[1] - y * u[0]).abs();
                let in_corridor = lateral < c.robot_radius_m + c.lateral_margin_m - tol;
                let too_close = along > tol && along - c.robot_radius_m < c.stop_distance_m - tol;
                prop_assert!(!(in_corridor && too_close), "drives at {out:?} towards {p:?} (along {along}, lateral {lateral})");
            }
        }
        if !(cmd.forward.is_finite() && cmd.side.is_finite() && cmd.yaw_rate.is_finite()) {
            prop_assert_eq!(v.action, Action::Stop);
            prop_assert_eq!((out.forward, out.side, out.yaw_rate), (0.0, 0.0, 0.0));
        }
    }

    #[test]
    fn passes_unchanged_with_fresh_sensors_and_nothing_near(
        far in prop::collection::vec((0.0..std::f32::consts::TAU, 2.0f32..6.0, 0.3f32..1.0).prop_map(|(a, r, z)| [r * a.cos(), r * a.sin(), z]), 0..40),
        out_of_band in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0, prop_oneof![-0.5f32..0.29, 1.01f32..2.0]).prop_map(|(x, y, z)| [x, y, z]), 0..20),
        people in prop::collection::vec((0.0..std::f64::consts::TAU, 1.6..8.0f64).prop_map(|(a, r)| [r * a.cos(), r * a.sin()]), 0..4),
        forward in -2.0..2.0f64, side in -1.0..1.0f64, yaw_rate in -3.0..3.0f64,
    ) {
        // Every in-band return is at least 2 m out: at least
        // sqrt(2^2 - 0.45^2) - 0.35 = 1.60 m from the footprint's edge along
        // any direction, beyond the slow distance.
        let c = SafetyConfig::default();
        let sweep: Vec<[f32; 3]> = far.iter().chain(&out_of_band).copied().chain([[f32::NAN, 0.5, 0.5]]).collect();
        let cams = [Some(NOW - 0.5); 4];
        let names: Vec<String> = ["front", "left", "back", "right"].iter().map(|s| s.to_string()).collect();
        let cmd = VelocityCommand { stamp: NOW - 0.1, forward, side, yaw_rate, mode: RobotMode::ForceStand, body_height: 0.05 };
        let v = Safety::new(c.clone()).filter(&cmd, &fresh_inputs(&cams, &names, &sweep, &people));
        let out = v.command;
        let within = forward.abs() <= c.max_forward_mps && side.abs() <= c.max_side_mps && yaw_rate.abs() <= c.max_yaw_rate;
        if within {
            prop_assert_eq!(out, cmd);
            prop_assert_eq!(v.action, Action::Pass);
            prop_assert!(v.reasons.is_empty());
        } else {
            // Clamped: limits hold, the translation keeps its direction, and
            // something is at its limit.
            assert_within_limits(&out, &c);
            prop_assert!((out.forward * side - out.side * forward).abs() < 1e-9, "direction changed: {:?}", out);
            prop_assert!(out.forward * forward >= 0.0 && out.side * side >= 0.0);
            let at_limit = |o: f64, max: f64| (o.abs() - max).abs() < 1e-12;
            prop_assert!(at_limit(out.forward, c.max_forward_mps) || at_limit(out.side, c.max_side_mps) || at_limit(out.yaw_rate, c.max_yaw_rate));
            if yaw_rate.abs() <= c.max_yaw_rate {
                prop_assert_eq!(out.yaw_rate, yaw_rate);
            }
            prop_assert_eq!((out.stamp, out.mode, out.body_height), (cmd.stamp, cmd.mode, cmd.body_height));
            prop_assert_eq!(v.action, Action::Slow);
            prop_assert_eq!(v.reasons, vec![sheepdog_safety::Reason::SpeedLimit]);
        }
    }
}
