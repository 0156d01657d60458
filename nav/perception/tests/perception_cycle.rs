//! The assembled perception cycle on both backends: a person standing in
//! front of the front camera, seen by the LiDAR; bad boxes, NaN points, an
//! empty sweep and a camera that stopped delivering are absorbed, never
//! fatal; the person's position is the LiDAR's (or, without points, the
//! visual estimate's), and three cycles confirm a track.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sheepdog_engine::{BackendKind, Device};
use sheepdog_perception::perception::{CameraInput, CycleInput, PerceptionConfig, PerceptionCycle, RigCamera};
use sheepdog_perception::person_position::{PinholeCamera, PositionConfig, PositionSource};
use sheepdog_perception::Vec2;

fn device(kind: BackendKind) -> Device {
    match kind {
        BackendKind::Cpu => Device::Cpu,
        _ => Device::new(BackendKind::Gpu).unwrap_or_else(|e| panic!("GPU backend test needs an adapter (lavapipe in CI): {e}")),
    }
}

/// A camera 0.5 m up looking along robot yaw `yaw` (optical z forward, x right, y down).
fn camera(yaw: f64) -> PinholeCamera {
    let fwd = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let right = Vector3::new(yaw.sin(), -yaw.cos(), 0.0);
    let down = Vector3::new(0.0, 0.0, -1.0);
    let rot = Rotation3::from_basis_unchecked(&[right, down, fwd]);
    PinholeCamera {
        width_px: 640,
        height_px: 480,
        fx: 381.0,
        fy: 381.0,
        cx: 320.0,
        cy: 240.0,
        distortion: [0.0; 5],
        pose_robot_from_camera: Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::from_rotation_matrix(&rot)),
    }
}

/// Box of a 1.7 m tall, 0.5 m wide person at robot-frame (x, y) in the front camera.
fn person_box(cam: &PinholeCamera, x: f64, y: f64) -> [f64; 4] {
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for (dy, z) in [(0.25, 0.0), (-0.25, 0.0), (0.25, 1.7), (-0.25, 1.7)] {
        let (u, v) = cam.project_robot(Vector3::new(x, y + dy, z)).expect("in front");
        b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
    }
    b
}

/// LiDAR-frame points (LiDAR 0.75 m up, level) on the person's front
/// surface at robot x = `x`, plus a wall 10 m behind them, plus NaNs.
fn sweep(x: f64, y: f64) -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for i in 0..20 {
        for j in 0..16 {
            let (py, pz) = (y - 0.2 + 0.02 * i as f64, 0.1 + 0.1 * j as f64);
            pts.push([x as f32, py as f32, (pz - 0.75) as f32]);
            pts.push([(x + 10.0) as f32, (py * 2.0) as f32, (pz - 0.75) as f32]);
        }
    }
    pts.push([f32::NAN, 0.0, 0.0]);
    pts.push([1.0, f32::INFINITY, 0.0]);
    pts
}

fn check(kind: BackendKind) {
    let dev = device(kind);
    let rig = vec![RigCamera { camera: camera(0.0) }, RigCamera { camera: camera(std::f64::consts::PI) }];
    let cfg = PerceptionConfig { position: PositionConfig { body_depth_offset_m: 0.0, ..PositionConfig::default() }, ..PerceptionConfig::default() };
    let mut cycle = PerceptionCycle::new(&dev, rig, Isometry3::translation(0.0, 0.0, 0.75), None, None, cfg, 10_000).expect("cycle");
    let world_from_robot = Isometry3::translation(10.0, 5.0, 0.0);
    let (x, y) = (6.0, 0.5);
    let good = person_box(&camera(0.0), x, y);
    let boxes = vec![good, [f64::NAN, 1.0, 2.0, 3.0], [700.0, 10.0, 800.0, 100.0], [5.0, 5.0, 5.0, 50.0]];
    let points = sweep(x, y);
    for k in 0..3 {
        let input = CycleInput {
            time_s: 0.1 * k as f64,
            cameras: vec![CameraInput::Boxes(&boxes), CameraInput::Missing],
            sweep_lidar: &points,
            pose_world_from_robot: world_from_robot,
        };
        let out = cycle.run(&input).expect("a cycle with bad input still runs");
        assert_eq!(out.observations.len(), 4, "every box reported, in input order");
        let p = out.observations[0].position.as_ref().expect("the good box is located");
        assert_eq!(p.source, PositionSource::Lidar);
        assert!((p.position_world - Vec2::new(10.0 + x, 5.0 + y)).norm() < 0.1, "{:?} on {kind:?}", p.position_world);
        assert!(out.observations[1..].iter().all(|o| o.position.is_none() && o.track_id.is_none()));
        if k == 2 {
            // Confirmed after three hits: one person in the graph, no crowd.
            assert_eq!(out.graph.people.len(), 1);
            assert!((out.graph.people[0].position_world - Vec2::new(10.0 + x, 5.0 + y)).norm() < 0.1);
            assert!(out.crowds.is_empty());
            assert!(out.timings.total_ms >= out.timings.project_ms);
        }
    }
    // An empty sweep: the visual estimate (foot point and box height) still places the person.
    let out = cycle
        .run(&CycleInput { time_s: 0.3, cameras: vec![CameraInput::Boxes(&[good]), CameraInput::Missing], sweep_lidar: &[], pose_world_from_robot: world_from_robot })
        .expect("empty sweep");
    let p = out.observations[0].position.as_ref().expect("visual estimate");
    assert!(matches!(p.source, PositionSource::FootPoint | PositionSource::BoxHeight), "{:?}", p.source);
    assert!((p.position_world - Vec2::new(10.0 + x, 5.0 + y)).norm() < 0.3, "{:?}", p.position_world);
    assert_eq!(out.observations[0].track_id, Some(cycle.tracker().tracks()[0].id), "same track");
    // The wrong number of camera inputs is an error, not a panic.
    let err = cycle.run(&CycleInput { time_s: 0.4, cameras: vec![CameraInput::Missing], sweep_lidar: &[], pose_world_from_robot: world_from_robot });
    assert!(err.is_err_and(|e| e.to_string().contains("1 camera inputs for a rig of 2")));
}

#[test]
fn cycle_on_cpu() {
    check(BackendKind::Cpu);
}

#[test]
fn cycle_on_gpu() {
    check(BackendKind::Gpu);
}
