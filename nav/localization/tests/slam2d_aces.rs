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

/// Scans in the slice: the first loop of the building and its return (MEASURED_* below are from it).
const SCANS: usize = 2000;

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
    assert!(s.relations > 200, "{s:?}");
    assert!(s.translation_error_m.mean < 1.0, "{s:?}");
}
