//! The local-planner adapter: scan resampling, the sub-goal, the fallback.

use sheepdog_crowdmove::planner::{lookahead, resample};
use sheepdog_crowdmove::scan::{laser_scan, ScanConfig};
use sheepdog_crowdmove::world::Disc;
use sheepdog_localization::scan2d::Scan2d;

#[test]
fn a_scan2d_resampled_equals_the_world_scan_of_the_same_scene() {
    // A 720-beam Scan2d of a disc 2 m ahead and a disc behind-left, made by
    // the world's own ray caster at the finer resolution.
    let discs = [Disc { pos: [2.0, 0.0], radius: 0.3 }, Disc { pos: [-1.0, 1.5], radius: 0.4 }];
    let fine = ScanConfig { beams: 720, range_max_m: 30.0, ..Default::default() };
    let ranges = sheepdog_crowdmove::scan::raw_ranges([0.0, 0.0], 0.0, &discs, &[], &fine);
    let scan = Scan2d {
        angle_min_rad: -std::f32::consts::PI,
        angle_increment_rad: std::f32::consts::TAU / 720.0,
        ranges_m: ranges.iter().map(|&r| if r >= 30.0 { f32::INFINITY } else { r as f32 }).collect(),
        range_max_m: 30.0,
    };
    let got = resample(&scan, &ScanConfig::default());
    let want = laser_scan([0.0, 0.0], 0.0, &discs, &[], &ScanConfig::default());
    assert_eq!(got.len(), 512);
    // Each policy bin takes the nearest return in its bin: within the
    // range change across one bin of the disc's edge.
    let worst = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0.0f32, f32::max);
    let mean = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).sum::<f32>() / 512.0;
    assert!(mean < 0.005 && worst < 0.2, "mean {mean} worst {worst}");
    // Straight ahead reads the disc's near edge, 1.7 m.
    assert!(((got[256] + 0.5) * 4.0 - 1.7).abs() < 0.02, "{}", got[256]);
}

#[test]
fn lookahead_walks_along_the_path() {
    let path = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]];
    assert_eq!(lookahead(&path, [0.1, 0.0], 3.0), Some([2.0, 1.0]));
    assert_eq!(lookahead(&path, [0.0, 0.0], 10.0), Some([2.0, 2.0]));
    assert_eq!(lookahead(&[], [0.0, 0.0], 1.0), None);
}
