//! The 2D mapper on a slice of the real ACES log (Radish), scored with the
//! relations metric against the log's ground-truth relations.

use std::path::PathBuf;

use sheepdog_localization::carmen::{read_flaser, read_relations};
use sheepdog_localization::relations::score_relations;
use sheepdog_localization::slam2d::{map_log, Slam2dConfig};

fn shared(rel: &str) -> PathBuf {
    let base = std::env::var_os("SHEEPDOG_SHARED").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let p = base.join(rel);
    assert!(p.exists(), "test data missing: {} (set SHEEPDOG_SHARED to the shared folder)", p.display());
    p
}

/// Scans in the slice: the first 90 s of the log (103 relations, among them the robot
/// spinning on the spot, where the odometry's yaw is degrees off per scan).
const SCANS: usize = 600;
/// Measured on this slice with the default configuration (deterministic),
/// re-measured when unlined map points got their point-to-point residual:
/// 0.0381 m and 0.327 degrees mean error (0.0375 m / 0.270 before; on the
/// first 2,000 scans the change went from 0.0359 m / 0.320 to 0.0343 m /
/// 0.316); the bounds leave 20-30 % for floating-point differences between machines.
const MEASURED_TRANSLATION_M: f64 = 0.0381;
const MEASURED_ROTATION_DEG: f64 = 0.327;

#[test]
fn the_first_part_of_aces_maps_within_the_measured_error() {
    let mut scans = read_flaser(&shared("data/radish/aces.clf.bz2")).unwrap();
    scans.truncate(SCANS);
    let relations = read_relations(&shared("data/radish/aces.relations")).unwrap();
    let slam = map_log(&scans, Slam2dConfig::default()).unwrap();
    let traj = slam.trajectory();
    let s = score_relations(&traj, &relations, 1e-3);
    let odo: Vec<(f64, [f64; 3])> = scans.iter().map(|s| (s.time_s, s.odom)).collect();
    let o = score_relations(&odo, &relations, 1e-3);
    eprintln!("mapping {s:?}\nodometry {o:?}\n{:?}", slam.report);
    assert_eq!(s.relations, o.relations);
    assert_eq!(s.relations, 103, "{s:?}");
    assert!(s.translation_error_m.mean < 1.2 * MEASURED_TRANSLATION_M, "{s:?}");
    assert!(s.rotation_error_deg.mean < 1.3 * MEASURED_ROTATION_DEG, "{s:?}");
    // The spin at the start comes back to where it began: loops close.
    assert!(slam.report.loop_closures >= 1, "{:?}", slam.report);
}
