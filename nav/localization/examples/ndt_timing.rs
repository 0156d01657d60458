//! One NDT alignment timed on both backends on a realistic synthetic case:
//! a map of about a million points accumulated from 16-beam sweeps along
//! the simulator campus's patrol, a sweep voxel-filtered to 0.2 m (about
//! 7,000 points), an initial guess 0.94 m / 4 degrees off (the case PCL's
//! peer README quotes). Prints one JSON line per backend.
//!
//! cargo run --release -p sheepdog-localization --example ndt_timing --features testing

use std::time::Instant;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::ndt_score::{isometry_to_pose, pose_to_isometry};
use sheepdog_localization::testing::{accumulate, poses_along, sweep, SweepPattern};
use sheepdog_localization::{voxel_grid, NdtAlignConfig, NdtAligner, NdtMap, NdtMapConfig, PointCloud, Pose6};
use sheepdog_robot_io::sim::world::{default_campus, World};

fn main() {
    let world = World::new(default_campus());
    let t0 = Instant::now();
    let patrol = [[0.0, 0.0], [0.0, 35.0], [0.0, 0.0], [35.0, 0.0], [0.0, 0.0], [0.0, -35.0], [0.0, 0.0], [-35.0, 0.0], [0.0, 0.0]];
    let raw_map = accumulate(&world, &poses_along(&patrol, 4.0), &SweepPattern::default());
    let leaf: f32 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0.04);
    let map_cloud = voxel_grid(&PointCloud::from_points(raw_map), leaf).unwrap();
    let t1 = Instant::now();
    let map = NdtMap::build(&map_cloud.points, &NdtMapConfig::default()).unwrap();
    let build_ms = t1.elapsed().as_secs_f64() * 1e3;
    let truth: Pose6 = [3.0, 12.0, 0.75, 0.0, 0.0, 0.4];
    let raw = sweep(&world, &pose_to_isometry(&truth), &SweepPattern::default());
    let scan = voxel_grid(&PointCloud::from_points(raw.clone()), 0.2).unwrap().points;
    let off = [0.94 * 0.6, 0.94 * 0.8, 0.0, 0.0, 0.0, 4f64.to_radians()];
    let init = isometry_to_pose(&(pose_to_isometry(&truth) * pose_to_isometry(&off)));
    eprintln!("map {} points (leaf {leaf} m), {} voxels at {:?} m, built in {build_ms:.0} ms (scene {:.1} s); scan {} raw, {} filtered",
        map_cloud.len(), map.layers.iter().map(|l| l.voxels.len()).sum::<usize>(), map.config.resolutions_m, t1.duration_since(t0).as_secs_f64(), raw.len(), scan.len());
    if std::env::var("NDT_EVAL_TIMES").is_ok() {
        use sheepdog_localization::NdtScorer;
        for (layer, kind) in map.layers.iter().flat_map(|l| [(l, BackendKind::Cpu), (l, BackendKind::Gpu)]) {
            let device = Device::new(kind).expect("device");
            let mut s = sheepdog_localization::EngineScorer::new(&device, layer, 0.55, Default::default(), scan.len()).expect("scorer");
            s.set_scan(&scan).expect("scan");
            for hess in [false, true] {
                let t = Instant::now();
                for _ in 0..20 {
                    s.derivatives(&truth, hess).expect("score");
                }
                eprintln!("{kind:?} res {} hessian {hess}: {:.2} ms per evaluation", layer.resolution_m, t.elapsed().as_secs_f64() * 1e3 / 20.0);
            }
            let t = Instant::now();
            s.nvtl(&truth);
            eprintln!("nvtl {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        }
    }
    // For the PCL peer: the map and the raw sweep as PCD, and the poses.
    if let Ok(dir) = std::env::var("NDT_WRITE_PCD") {
        let dir = std::path::Path::new(&dir);
        sheepdog_localization::write_pcd(&dir.join("map.pcd"), &map_cloud, sheepdog_localization::PcdEncoding::Binary).expect("map.pcd");
        sheepdog_localization::write_pcd(&dir.join("scan.pcd"), &PointCloud::from_points(raw.clone()), sheepdog_localization::PcdEncoding::Binary).expect("scan.pcd");
        let csv = |p: &Pose6| p.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(",");
        eprintln!("wrote {}: truth {} init {}", dir.display(), csv(&truth), csv(&init));
    }
    if std::env::var("NDT_BASIN").is_ok() {
        basin(&map, &scan, &truth);
    }
    for kind in [BackendKind::Cpu, BackendKind::Gpu] {
        let device = Device::new(kind).expect("device");
        let mut aligner = NdtAligner::new(&map, &device, scan.len(), NdtAlignConfig::default()).expect("aligner");
        let mut times = Vec::new();
        let mut result = None;
        for _ in 0..5 {
            let t = Instant::now();
            let r = aligner.align(&scan, &init).expect("align");
            times.push(t.elapsed().as_secs_f64() * 1e3);
            result = Some(r);
        }
        times.sort_by(f64::total_cmp);
        let r = result.expect("ran");
        let d = pose_to_isometry(&r.pose).inverse() * pose_to_isometry(&truth);
        println!(
            "{{\"backend\": \"{}\", \"adapter\": \"{}\", \"map_points\": {}, \"scan_points\": {}, \"align_ms\": {:.2}, \"iterations\": {}, \"layer_iterations\": {:?}, \"converged\": {}, \"error_m\": {:.4}, \"error_deg\": {:.4}, \"nvtl\": {:.3}, \"degenerate_directions\": {:?}, \"sigma_xy_yaw\": [{:.4}, {:.4}, {:.5}]}}",
            device.backend_name(), device.adapter_name(), map_cloud.len(), scan.len(), times[2], r.iterations, r.layer_iterations, r.converged, d.translation.vector.norm(), d.rotation.angle().to_degrees(), r.nvtl, r.degenerate_directions, r.covariance[0][0].sqrt(), r.covariance[1][1].sqrt(), r.covariance[5][5].sqrt()
        );
    }
}

/// Success rate (error < 5 cm and 0.5 degrees) from initial guesses offset
/// by a distance in a random horizontal direction and a yaw of random sign.
fn basin(map: &NdtMap, scan: &[[f32; 3]], truth: &Pose6) {
    let mut aligner = NdtAligner::new(map, &Device::Cpu, scan.len(), NdtAlignConfig::default()).expect("aligner");
    let cases = [(0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0), (0.0, 5.0), (0.0, 10.0), (0.0, 20.0), (0.0, 30.0), (2.0, 20.0)];
    let trials = 12;
    for (m, deg) in cases {
        let mut ok = 0;
        for t in 0..trials {
            let dir = t as f64 / trials as f64 * std::f64::consts::TAU + 0.3;
            let sign = if t % 2 == 0 { 1.0 } else { -1.0 };
            let off = [m * dir.cos(), m * dir.sin(), 0.0, 0.0, 0.0, sign * f64::to_radians(deg)];
            let init = isometry_to_pose(&(pose_to_isometry(truth) * pose_to_isometry(&off)));
            let r = aligner.align(scan, &init).expect("align");
            let d = pose_to_isometry(&r.pose).inverse() * pose_to_isometry(truth);
            if d.translation.vector.norm() < 0.05 && d.rotation.angle().to_degrees() < 0.5 {
                ok += 1;
            }
        }
        println!("{{\"offset_m\": {m}, \"offset_deg\": {deg}, \"trials\": {trials}, \"success\": {:.2}}}", ok as f64 / trials as f64);
    }
}
