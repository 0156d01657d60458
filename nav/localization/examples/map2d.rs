//! The 2D NDT mapper on a Radish log, scored with the relations metric
//! (what `sheepdog eval map2d` runs, without the CLI): for tuning runs.
//!
//! cargo run -p sheepdog-localization --example map2d -- LOG.clf.bz2 FILE.relations [SCANS]

use sheepdog_engine::Device;
use sheepdog_localization::carmen::{read_flaser, read_relations};
use sheepdog_localization::relations::score_relations;
use sheepdog_localization::slam2d::{map_log, Slam2dConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(log), Some(rel)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: map2d LOG.clf[.bz2] FILE.relations [SCANS]");
        std::process::exit(2);
    };
    let mut scans = read_flaser(log.as_ref()).expect("log");
    if let Some(n) = args.get(3).and_then(|s| s.parse().ok()) {
        scans.truncate(n);
    }
    let relations = read_relations(rel.as_ref()).expect("relations");
    let t = std::time::Instant::now();
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut config = Slam2dConfig::default();
    if let Some(v) = env("MAXC") {
        config.max_correction_m = v;
    }
    if let Some(v) = env("MAXR") {
        config.max_correction_rad = v.to_radians();
    }
    if let Some(v) = env("FINE") {
        config.ndt.resolutions_m = vec![2.0 * v, v];
    }
    if let Some(v) = env("LOCAL") {
        config.local_keyframes = v as usize;
    }
    if let Some(v) = env("KFD") {
        config.keyframe_distance_m = v;
    }
    if let Some(v) = env("RANGE") {
        config.max_range_m = v as f32;
    }
    let (traj, report) = map_log(&scans, &Device::Cpu, config).expect("mapping");
    let s = score_relations(&traj, &relations, 1e-3);
    println!("{s:?}\n{report:?}\n{:.1} s", t.elapsed().as_secs_f64());
    if let Some(path) = args.get(4) {
        let text: String = traj.iter().map(|(t, p)| format!("{t:.6} {:.5} {:.5} {:.6}\n", p[0], p[1], p[2])).collect();
        std::fs::write(path, text).expect("trajectory");
    }
}
