//! The 2D mapper on a Radish log, scored with the relations metric (what
//! `sheepdog eval map2d` runs, without the CLI): for tuning runs. Settings
//! from the environment (KFD, KFA degrees, LOCAL, RANGE, PRIOR_M, PRIOR_DEG,
//! LOOPS=0, LSCORE, LRADIUS, LWIN, LDEG, LNEIGH, LDEGEN, LPHI; the refinement:
//! REFINE rounds, RRAD, RCAND, RINL, RRMS, RMAXD, RWIN, RWDEG, RCORR; UNLINED=0,
//! FLAT for the line map); prints the
//! score over all relations, short (<= 10 s) and long ones, and from T0 on.
//!
//! cargo run -p sheepdog-localization --example map2d -- LOG.clf.bz2 FILE.relations [SCANS] [T0] [TRAJ.txt] [CHECKS.json]

use sheepdog_localization::carmen::{read_flaser, read_relations, Relation};
use sheepdog_localization::relations::score_relations;
use sheepdog_localization::slam2d::{map_log, Slam2dConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(log), Some(rel)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: map2d LOG.clf[.bz2] FILE.relations [SCANS] [T0] [TRAJ.txt] [CHECKS.json]");
        std::process::exit(2);
    };
    let mut scans = read_flaser(log.as_ref()).expect("log");
    if let Some(n) = args.get(3).and_then(|s| s.parse().ok()).filter(|&n: &usize| n > 0) {
        scans.truncate(n);
    }
    let relations = read_relations(rel.as_ref()).expect("relations");
    let t0: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(f64::NEG_INFINITY);
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let mut c = Slam2dConfig::default();
    if let Some(v) = env("KFD") { c.keyframe_distance_m = v; }
    if let Some(v) = env("KFA") { c.keyframe_angle_rad = v.to_radians(); }
    if let Some(v) = env("LOCAL") { c.local_keyframes = v as usize; }
    if let Some(v) = env("RANGE") { c.max_range_m = v as f32; }
    if let Some(v) = env("PRIOR_M") { c.prior_sigma_m = v; }
    if let Some(v) = env("PRIOR_DEG") { c.prior_sigma_rad = v.to_radians(); }
    if let Some(v) = env("PRIOR_F") { c.prior_sigma_fraction = v; }
    if let Some(v) = env("VOXEL") { c.line_map.voxel_m = v; }
    if let Some(v) = env("NRAD") { c.line_map.normal_radius_m = v; }
    if env("UNLINED") == Some(0.0) { c.line_map.keep_unlined = false; }
    if let Some(v) = env("FLAT") { c.line_map.max_flatness = v; }
    if let Some(v) = env("HUBER") { c.icp.huber_m = v; }
    if let Some(v) = env("MAXD") { c.icp.max_distance_m = v; }
    if let Some(v) = env("ODOM_M") { c.odom_sigma_m = v; }
    if let Some(v) = env("ODOM_DEG") { c.odom_sigma_rad = v.to_radians(); }
    if env("SEARCH") == Some(0.0) { c.scan_window = None; }
    if env("SEARCH") == Some(1.0) { c.search_first = false; }
    if let Some(v) = env("OPTEVERY") { c.optimise_every = v as usize; }
    if let Some(v) = env("MININL") { c.min_inlier_fraction = v; }
    if env("LOOPS") == Some(0.0) { c.loops.enabled = false; }
    if let Some(v) = env("LSCORE") { c.loops.min_score = v; }
    if let Some(v) = env("LRADIUS") { c.loops.radius_m = v; }
    if let Some(v) = env("LWIN") { c.loops.window.half_xy_m = v; }
    if let Some(v) = env("LDEG") { c.loops.window.half_yaw_rad = v.to_radians(); }
    if let Some(v) = env("LNEIGH") { c.loops.neighbourhood = v as usize; }
    if let Some(v) = env("LDEGEN") { c.loops.min_degeneracy = v; }
    if let Some(v) = env("LPHI") { c.loops.dcs_phi = v; }
    if let Some(v) = env("LSIG_M") { c.loops.sigma_m = v; }
    if let Some(v) = env("LDRIFT") { c.loops.drift_fraction = v; }
    if let Some(v) = env("REFINE") { c.refine.rounds = v as usize; }
    if let Some(v) = env("RRAD") { c.refine.radius_m = v; }
    if let Some(v) = env("RCAND") { c.refine.max_candidates = v as usize; }
    if let Some(v) = env("RINL") { c.refine.min_inlier_fraction = v; }
    if let Some(v) = env("RRMS") { c.refine.max_rms_m = v; }
    if let Some(v) = env("RMAXD") { c.refine.max_distance_m = v; }
    if let Some(v) = env("RNEIGH") { c.refine.neighbourhood = v as usize; }
    if let Some(v) = env("RSIG_M") { c.refine.sigma_m = v; }
    if let Some(v) = env("RPHI") { c.refine.dcs_phi = v; }
    if let Some(v) = env("RDEGEN") { c.refine.min_degeneracy = v; }
    if let Some(v) = env("RWIN").filter(|v| *v > 0.0) {
        c.refine.window = Some(sheepdog_localization::SearchWindow { half_xy_m: v, half_yaw_rad: env("RWDEG").unwrap_or(5.0).to_radians(), yaw_step_rad: 0.5f64.to_radians() });
    }
    if let Some(v) = env("RREF") { c.refine.max_refinement_m = v; }
    if let Some(v) = env("RCORR") { c.refine.max_correction_m = v; }
    if let Some(v) = env("RSIG_DEG") { c.refine.sigma_rad = v.to_radians(); }
    let t = std::time::Instant::now();
    let slam = map_log(&scans, c).expect("mapping");
    let secs = t.elapsed().as_secs_f64();
    let traj = slam.trajectory();
    let show = |name: &str, rels: Vec<Relation>| {
        let s = score_relations(&traj, &rels, 1e-3);
        println!("{name:>10}: n {:4} (unmatched {:4})  t {:.4} +- {:.4} m  r {:.3} +- {:.3} deg", s.relations, s.unmatched, s.translation_error_m.mean, s.translation_error_m.std, s.rotation_error_deg.mean, s.rotation_error_deg.std);
    };
    let end = scans.last().map_or(0.0, |s| s.time_s) + 1e-3;
    let inside: Vec<Relation> = relations.iter().copied().filter(|r| r.t2 <= end).collect();
    show("all", inside.clone());
    show("short", inside.iter().copied().filter(|r| r.t2 - r.t1 <= 10.0).collect());
    show("long", inside.iter().copied().filter(|r| r.t2 - r.t1 > 10.0).collect());
    show("from T0", inside.iter().copied().filter(|r| r.t1 >= t0).collect());
    println!("{:?}\n{secs:.1} s", slam.report);
    let mut outcomes = std::collections::BTreeMap::new();
    for c in &slam.loop_checks {
        *outcomes.entry(format!("{:?}", c.outcome)).or_insert(0) += 1;
    }
    println!("loop checks: {outcomes:?}");
    if let Some(path) = args.get(5) {
        let text: String = traj.iter().map(|(t, p)| format!("{t:.6} {:.5} {:.5} {:.6}\n", p[0], p[1], p[2])).collect();
        std::fs::write(path, text).expect("trajectory");
    }
    if let Some(path) = args.get(6) {
        std::fs::write(path, serde_json::to_string(&(&slam.loop_checks, &slam.matches, &slam.refine_checks)).unwrap()).expect("checks");
    }
}
