//! The simulated cameras' detector errors, each against what its setting
//! says: the calibration error's size and that it is fixed per camera, the
//! rate of false boxes, edge noise proportional to the box, and boxes cut to
//! the visible part of a partly hidden body.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::sim::camera::{render, SimCameraConfig, FALSE_POSITIVE_ID};
use sheepdog_robot_io::sim::peds::Pedestrian;
use sheepdog_robot_io::sim::world::{ObstacleKind, ObstacleSpec, World, WorldSpec};
use sheepdog_robot_io::types::{default_camera_rig, Pose2};

fn world(obstacles: Vec<ObstacleSpec>) -> World {
    World::new(WorldSpec { half_extent_m: 50.0, obstacles, path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] })
}

#[test]
fn calibration_error_is_fixed_per_camera_and_of_the_configured_size() {
    let cfg = SimCameraConfig::detector_like();
    let rig = default_camera_rig();
    let calibrated = rig[0].camera_from_robot;
    let truth = cfg.true_camera_from_robot(0, &calibrated);
    assert_eq!(truth, cfg.true_camera_from_robot(0, &calibrated), "drawn once, not per frame");
    let error = calibrated.inverse() * truth;
    assert!((error.rotation.angle() - 1f64.to_radians()).abs() < 1e-9, "{}", error.rotation.angle());
    assert!((error.translation.vector.norm() - 0.02).abs() < 1e-9);
    let other = rig[1].camera_from_robot.inverse() * cfg.true_camera_from_robot(1, &rig[1].camera_from_robot);
    assert_ne!(other.rotation, error.rotation, "each camera has its own error");
    assert_eq!(SimCameraConfig::ideal().true_camera_from_robot(0, &calibrated), calibrated);
    assert_eq!(SimCameraConfig::default().true_camera_from_robot(0, &calibrated), calibrated);
}

#[test]
fn false_boxes_come_at_the_configured_rate() {
    let cfg = SimCameraConfig { false_positives_per_frame: 0.3, ..SimCameraConfig::ideal() };
    let (rig, w) = (default_camera_rig(), world(vec![]));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let frames = 500;
    let mut n = 0usize;
    for k in 0..frames {
        for f in render(&cfg, k as f64 * 0.1, Pose2::default(), &rig, &w, &[], None, &mut rng) {
            assert!(f.truth_boxes.iter().all(|b| b.person_id == FALSE_POSITIVE_ID && b.bbox_px[2] > b.bbox_px[0] && b.bbox_px[3] > b.bbox_px[1]));
            n += f.truth_boxes.len();
        }
    }
    let rate = n as f64 / (frames * rig.len()) as f64;
    assert!((rate - 0.3).abs() < 0.04, "{rate} false boxes per frame");
}

#[test]
fn edge_noise_is_proportional_to_the_box() {
    let cfg = SimCameraConfig { noise_fraction: 0.03, ..SimCameraConfig::ideal() };
    let (rig, w) = (default_camera_rig(), world(vec![]));
    for x in [3.0, 12.0] {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut s, mut s2, mut h, n) = (0.0, 0.0, 0.0, 400);
        for _ in 0..n {
            let f = render(&cfg, 0.0, Pose2::default(), &rig, &w, &[Pedestrian::at(1, [x, 0.0])], None, &mut rng);
            let b = f[0].truth_boxes[0].bbox_px;
            s += b[0];
            s2 += b[0] * b[0];
            h += b[3] - b[1];
        }
        let (m, h) = (s / n as f64, h / n as f64);
        let sd = (s2 / n as f64 - m * m).sqrt();
        assert!((sd / h - 0.03).abs() < 0.005, "at {x} m: edge sd {sd} px on a {h} px box");
    }
}

#[test]
fn a_low_wall_cuts_the_box_above_the_hidden_legs() {
    let rig = default_camera_rig();
    let person = [Pedestrian::at(1, [6.0, 0.0])];
    let open = world(vec![]);
    // 0.6 m high, between the robot and the person: the knees are hidden, the chest is not.
    let wall = world(vec![ObstacleSpec::Box { kind: ObstacleKind::Wall, center: [4.0, 0.0], size: [0.1, 3.0, 0.6], yaw_deg: 0.0 }]);
    let boxed = |cfg: &SimCameraConfig, w: &World| {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        render(cfg, 0.0, Pose2::default(), &rig, w, &person, None, &mut rng)[0].truth_boxes[0].bbox_px
    };
    let cut = SimCameraConfig { truncate_occluded: true, ..SimCameraConfig::ideal() };
    let full = boxed(&cut, &open);
    let hidden = boxed(&cut, &wall);
    let h = full[3] - full[1];
    assert_eq!(full, boxed(&SimCameraConfig::ideal(), &open), "nothing hidden, nothing cut");
    assert!((hidden[1] - full[1]).abs() < 1e-9 && (full[3] - hidden[3] - 0.35 * h).abs() < 1e-6, "{full:?} -> {hidden:?}");
    // Without truncation the box keeps the whole body.
    assert_eq!(boxed(&SimCameraConfig::ideal(), &wall), full);
}
