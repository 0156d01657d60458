//! NDT alignment on the campus of the simulator, on both backends: a
//! 16-beam sweep (voxel-filtered to 0.2 m) against a map accumulated from
//! sweeps along the patrol, from initial guesses 0.94 m / 4 degrees off (where PCL's NDT at 1 m
//! resolution stops, per its peer's README) and 1 m / 10 degrees off.
//! Both recover the truth within 2 cm / 0.2 degrees and agree with each
//! other within a millimetre.

use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::ndt_score::{isometry_to_pose, pose_to_isometry};
use sheepdog_localization::testing::{accumulate, poses_along, sweep, SweepPattern};
use sheepdog_localization::{voxel_grid, NdtAlignConfig, NdtAligner, NdtMap, NdtMapConfig, PointCloud, Pose6};
use sheepdog_robot_io::sim::world::{default_campus, World};

fn errors(a: &Pose6, b: &Pose6) -> (f64, f64) {
    let d = pose_to_isometry(a).inverse() * pose_to_isometry(b);
    (d.translation.vector.norm(), d.rotation.angle())
}

#[test]
fn both_backends_recover_offsets_of_a_metre_and_up_to_ten_degrees_on_the_campus() {
    let world = World::new(default_campus());
    let map_pattern = SweepPattern { azimuth_steps: 900, ..Default::default() };
    let map_points = accumulate(&world, &poses_along(&[[0.0, -20.0], [0.0, 20.0], [20.0, 0.0], [0.0, 0.0]], 5.0), &map_pattern);
    let map = NdtMap::build(&map_points, &NdtMapConfig::default()).unwrap();
    let truth: Pose6 = [2.0, 7.5, 0.75, 0.0, 0.0, 0.3];
    let raw = sweep(&world, &pose_to_isometry(&truth), &SweepPattern::default());
    let scan = voxel_grid(&PointCloud::from_points(raw), 0.2).unwrap().points;
    assert!(scan.len() > 2000, "{}", scan.len());
    let mut poses = Vec::new();
    for kind in [BackendKind::Cpu, BackendKind::Gpu] {
        let device = Device::new(kind).unwrap_or_else(|e| panic!("{kind:?} backend needs a device (lavapipe in CI): {e}"));
        let mut aligner = NdtAligner::new(&map, &device, scan.len(), NdtAlignConfig::default()).unwrap();
        for (m, deg) in [(0.94, -4.0), (1.0, 10.0)] {
            let off = [m * 0.8, -m * 0.6, 0.0, 0.0, 0.0, f64::to_radians(deg)];
            let init = isometry_to_pose(&(pose_to_isometry(&truth) * pose_to_isometry(&off)));
            let r = aligner.align(&scan, &init).unwrap();
            let (et, er) = errors(&r.pose, &truth);
            assert!(r.converged, "{kind:?} from {m} m / {deg} deg: {r:?}");
            assert!(et < 0.02 && er < 0.2f64.to_radians(), "{kind:?} from {m} m / {deg} deg: {et} m, {} deg after {} iterations", er.to_degrees(), r.iterations);
            assert!(r.nvtl > 0.2, "{kind:?}: nvtl {}", r.nvtl);
            poses.push(r.pose);
        }
    }
    for k in 0..2 {
        let (dt, dr) = errors(&poses[k], &poses[k + 2]);
        assert!(dt < 1e-3 && dr < 0.01f64.to_radians(), "CPU and GPU differ by {dt} m, {} deg", dr.to_degrees());
    }
}
