//! The localisation commands end to end: `sheepdog eval localize` builds a
//! map from another seed's patrol and scores the NDT localiser against the
//! simulator's true pose; `sheepdog sim --localiser ndt --map` runs the loop
//! on that map.

use std::path::PathBuf;
use std::process::Command;

fn sheepdog() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sheepdog"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-localize-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn eval_localize_scores_the_ndt_localiser_on_a_self_built_map() {
    let dir = temp_dir("eval");
    let map = dir.join("map.pcd");
    let out = sheepdog().args(["eval", "localize", "--seed", "3", "--duration", "20", "--backend", "cpu", "--json", "--write-map"]).arg(&map).output().expect("sheepdog eval localize");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {r}"));
    // The map came from another seed's patrol, and says so.
    assert!(r["map_source"].as_str().unwrap().contains("seed 1003"), "{r}");
    assert!(r["map_points"].as_u64().unwrap() > 20_000, "{r}");
    // The mapping run's own poses stayed near the truth while its odometry drifted.
    let b = &r["map_build"];
    assert_eq!(b["seed"], 1003, "{r}");
    assert_eq!(b["people"], "sim-truth", "{r}");
    // Measured (people masked from the simulator's pedestrians, standing
    // crowds; the match solved planar): keyframes 0.012 m mean / 0.015 m
    // max from the truth, the mapper's pose 0.017 m at most and 0.011 m at
    // the end of its 30 s (with z and pitch free in the match: 0.098 /
    // 0.142 m, a drift along the route).
    assert!(b["keyframes"].as_u64().unwrap() >= 8 && b["max_pose_error_m"].as_f64().unwrap() < 0.04 && b["final_pose_error_m"].as_f64().unwrap() < 0.035, "{r}");
    assert!(b["final_odometry_error_m"].as_f64().unwrap() > 2.0 * b["final_pose_error_m"].as_f64().unwrap(), "{r}");
    // Measured 0.0132 m RMSE / max 0.023 m / yaw 0.015 deg (before the
    // planar match: 0.095 m, +0.090 m along the track). What is left is
    // mostly a lag along the track (-0.013 m): the sweep is deskewed to its
    // last firing, 0.01 s before the state it is paired with, and the
    // simulator casts a step's firings from the step's end.
    assert!(f("rmse_m") < 0.03 && f("max_error_m") < 0.05 && f("yaw_rmse_deg") < 0.1, "{r}");
    assert!(f("along_track_mean_m").abs() < 0.025 && f("cross_track_mean_m").abs() < 0.01, "{r}");
    // About 16 % of a sweep's returns fell on people (26 % at most) and were masked.
    let people = r["points_on_people"]["mean"].as_f64().unwrap();
    assert!(people > 0.08 && people < 0.3 && r["people"] == "sim-truth", "{r}");
    // The raw odometry of the same run drifts (20 s: 0.13 m).
    assert!(f("odometry_max_error_m") > 0.1, "{r}");
    assert_eq!(r["divergences"], 0, "{r}");
    assert!(r["sweeps"].as_u64().unwrap() >= 195, "{r}");
    let ms = &r["ms_per_scan"];
    assert!(ms["median"].as_f64().unwrap() > 0.0 && ms["p99"].as_f64().unwrap() >= ms["median"].as_f64().unwrap(), "{r}");
    assert_eq!(r["backend"], "cpu");
    assert!(f("robot_distance_m") > 8.0, "{r}");
    // On a perfect map (the same patrol's keyframes at the true poses) the
    // matcher itself is 3.4 mm RMSE, 13 mm at most (measured): the error
    // above is the map's.
    let perfect = sheepdog().args(["eval", "localize", "--seed", "3", "--duration", "20", "--backend", "cpu", "--map-poses", "truth", "--json"]).output().unwrap();
    assert!(perfect.status.success(), "{}", String::from_utf8_lossy(&perfect.stderr));
    let p: serde_json::Value = serde_json::from_slice(&perfect.stdout).unwrap();
    assert!(p["map_source"].as_str().unwrap().contains("true poses"), "{p}");
    assert!(p["rmse_m"].as_f64().unwrap() < 0.01 && p["max_error_m"].as_f64().unwrap() < 0.03 && p["divergences"] == 0, "{p}");
    // The same map drives `sheepdog sim` with the NDT localiser.
    let json = dir.join("sim.json");
    let sim = sheepdog().args(["sim", "--seed", "4", "--duration", "8", "--perception-range", "0", "--backend", "cpu", "--localiser", "ndt", "--map"]).arg(&map).arg("--out").arg(&json).arg("--png").arg(dir.join("sim.png")).output().unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(s["localiser"]["kind"], "ndt", "{s}");
    assert!(s["localiser"]["matched"].as_u64().unwrap() >= 70, "{s}");
    assert_eq!(s["localiser"]["divergences"], 0, "{s}");
    // `sim --build-map` maps its own patrol and writes a PCD that reads back.
    let built = dir.join("built.pcd");
    let b = sheepdog().args(["sim", "--seed", "6", "--duration", "6", "--perception-range", "0", "--backend", "cpu", "--build-map"]).arg(&built).arg("--png").arg(dir.join("b.png")).output().unwrap();
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    assert!(String::from_utf8_lossy(&b.stderr).contains("keyframes"), "{}", String::from_utf8_lossy(&b.stderr));
    let header = String::from_utf8_lossy(&std::fs::read(&built).unwrap()[..200]).to_string();
    let points: usize = header.lines().find_map(|l| l.strip_prefix("POINTS ")).and_then(|n| n.trim().parse().ok()).unwrap_or(0);
    assert!(points > 10_000, "{header}");
    // A map is never built on the run it scores; no map file is an error naming it.
    let same = sheepdog().args(["eval", "localize", "--seed", "3", "--map-seed", "3", "--duration", "1"]).output().unwrap();
    assert!(!same.status.success() && String::from_utf8_lossy(&same.stderr).contains("never built on the run it scores"));
    let missing = sheepdog().args(["sim", "--duration", "1", "--localiser", "ndt", "--map", "/nonexistent/map.pcd"]).output().unwrap();
    assert!(!missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/map.pcd"));
    std::fs::remove_dir_all(&dir).ok();
}

/// A small scene as ASCII PCD: the ground and the 3 m walls of three boxes, points every 10 cm.
fn scene() -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    let step = 0.1;
    for i in 0..200 {
        for j in 0..200 {
            pts.push([-10.0 + i as f64 * step, -10.0 + j as f64 * step, 0.0]);
        }
    }
    for (cx, cy, sx, sy) in [(4.0, 3.0, 2.0, 1.0), (-3.0, 5.0, 1.0, 3.0), (2.0, -5.0, 3.0, 1.5)] {
        for k in 0..30 {
            let z = k as f64 * step;
            for t in 0..((2.0 * (sx + sy) / step) as usize) {
                let s = t as f64 * step;
                let (x, y) = if s < sx { (cx - sx / 2.0 + s, cy - sy / 2.0) } else if s < sx + sy { (cx + sx / 2.0, cy - sy / 2.0 + s - sx) } else if s < 2.0 * sx + sy { (cx + sx / 2.0 - (s - sx - sy), cy + sy / 2.0) } else { (cx - sx / 2.0, cy + sy / 2.0 - (s - 2.0 * sx - sy)) };
                pts.push([x, y, z]);
            }
        }
    }
    pts
}

fn write_ascii_pcd(path: &std::path::Path, pts: &[[f64; 3]]) {
    let mut s = format!("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA ascii\n", pts.len(), pts.len());
    for p in pts {
        s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn ndt_align_recovers_a_known_pose_and_occupancy_writes_the_grid() {
    let dir = temp_dir("align");
    let (map, scan) = (dir.join("map.pcd"), dir.join("scan.pcd"));
    let world = scene();
    write_ascii_pcd(&map, &world);
    // The scan: the scene around the truth, in the scan frame of truth (x 1, y 0.5, yaw 0.1).
    let (tx, ty, yaw) = (1.0f64, 0.5f64, 0.1f64);
    let (s, c) = yaw.sin_cos();
    // The ground thinned (a sweep's rings are sparse far out), the walls whole.
    let local: Vec<[f64; 3]> = world.iter().enumerate().filter(|(i, p)| (p[2] > 0.0 || i % 4 == 0) && (p[0] - tx).hypot(p[1] - ty) < 9.0).map(|(_, p)| {
        let (dx, dy) = (p[0] - tx, p[1] - ty);
        [c * dx + s * dy, -s * dx + c * dy, p[2]]
    }).collect();
    write_ascii_pcd(&scan, &local);
    let out = sheepdog().args(["ndt", "align", "--backend", "cpu", "--json", "--init", "1.3,0.3,0.05,0,0,0.05", "--map"]).arg(&map).arg("--scan").arg(&scan).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pose: Vec<f64> = r["pose"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((pose[0] - tx).abs() < 0.03 && (pose[1] - ty).abs() < 0.03 && pose[2].abs() < 0.03 && (pose[5] - yaw).abs() < 0.5f64.to_radians(), "{r}");
    assert_eq!(r["converged"], true);
    assert!(r["iterations"].as_u64().unwrap() > 0 && r["align_ms"].as_f64().unwrap() > 0.0 && r["nvtl"].as_f64().unwrap() > 0.0, "{r}");
    assert_eq!(r["backend"], "cpu");
    // A bad --init is refused, naming it.
    let bad = sheepdog().args(["ndt", "align", "--init", "1,2,x", "--map"]).arg(&map).arg("--scan").arg(&scan).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--init"));
    // The occupancy grid: the boxes' walls are occupied cells, the ground free.
    let png = dir.join("grid.png");
    let occ = sheepdog().args(["occupancy", "--map"]).arg(&map).arg("-o").arg(&png).output().unwrap();
    assert!(occ.status.success(), "{}", String::from_utf8_lossy(&occ.stderr));
    let yaml = std::fs::read_to_string(dir.join("grid.yaml")).unwrap();
    assert!(yaml.contains("image: grid.pgm") && yaml.contains("resolution: 0.1"), "{yaml}");
    // The map is the map_server pair; the PNG is its picture, one pixel a cell.
    let grid = sheepdog_localization::read_map_server(&dir.join("grid.yaml")).unwrap();
    let (w, h) = (grid.width as u32, grid.height as u32);
    assert!(w > 190 && h > 190, "{w} x {h}");
    assert_eq!(image::open(&png).unwrap().to_rgb8().dimensions(), (w, h), "the picture has a pixel per cell");
    let occupied = grid.cells.iter().filter(|c| **c == sheepdog_localization::Cell::Occupied).count();
    let free = grid.cells.iter().filter(|c| **c == sheepdog_localization::Cell::Free).count();
    // Box perimeters: 6 + 8 + 9 m of wall at 0.1 m cells, about 230 cells (one or two cells thick).
    assert!(occupied > 150 && occupied < 1200, "{occupied} occupied cells");
    // Cells the scans crossed (20,327 when this was written; the PNG count
    // this replaced took map_server's unknown grey, 205, for free as well).
    let unknown = grid.cells.iter().filter(|c| **c == sheepdog_localization::Cell::Unknown).count();
    assert!(free > 15_000, "{free} free cells");
    assert_eq!(occupied + free + unknown, (w * h) as usize);
    assert!(unknown > 0, "the corners the scans never reached are unknown");
    assert!(dir.join("grid.pgm").exists());
    std::fs::remove_dir_all(&dir).ok();
}

fn shared(rel: &str) -> PathBuf {
    let base = std::env::var_os("SHEEPDOG_SHARED").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    let p = base.join(rel);
    assert!(p.exists(), "test data missing: {} (set SHEEPDOG_SHARED to the shared folder)", p.display());
    p
}

/// A small `bench ndt` (one scan, one trial per basin offset, PCL looked
/// for where it is not): the report's schema, ours converging from PCL's
/// quoted offset, and PCL named as absent with the places looked at.
#[test]
fn bench_ndt_reports_its_schema_and_names_an_absent_peer() {
    let dir = temp_dir("bench");
    let out = dir.join("bench-ndt.json");
    let run = sheepdog()
        .args(["bench", "ndt", "--scans", "1", "--runs", "1", "--basin-trials", "1", "--map-spacing", "12", "--no-gpu", "--pcl", "/nonexistent/pcl_ndt", "--json", "--out"])
        .arg(&out)
        .env_remove("SHEEPDOG_PCL_NDT")
        .env("CARGO_TARGET_DIR", &dir)
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert!(r["pcl"].as_str().unwrap().contains("absent") && r["pcl"].as_str().unwrap().contains("/nonexistent/pcl_ndt"), "{r}");
    assert!(r["map_points"].as_u64().unwrap() > 50_000 && r["scans"] == 1 && r["timing_offset_m"] == 0.94, "{r}");
    let s = &r["summary"][0];
    assert_eq!(s["method"], "ours-cpu");
    assert!(s["median_align_ms"].as_f64().unwrap() > 0.0 && s["runs"] == 1 && s["converged"] == 1, "{r}");
    assert!(s["median_error_m"].as_f64().unwrap() < 0.05 && s["median_error_deg"].as_f64().unwrap() < 0.5, "{r}");
    let basin = r["basin"].as_array().unwrap();
    assert_eq!(basin.len(), 9, "{r}");
    assert!(basin.iter().all(|b| b["method"] == "ours-cpu" && b["trials"] == 1 && (0.0..=1.0).contains(&b["success"].as_f64().unwrap())), "{r}");
    assert!(basin.iter().any(|b| b["offset_m"] == 2.0 && b["offset_deg"] == 20.0), "{r}");
    assert!(r["speedup_cpu_vs_pcl"].is_null(), "{r}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The first 600 scans of the real ACES log: the relations inside them are
/// scored, the mapper's error is small, and the odometry is scored beside it.
#[test]
fn eval_map2d_scores_the_aces_log_with_the_relations_metric() {
    let out = sheepdog().args(["eval", "map2d", "--scans", "600", "--score-from", "120", "--json", "--clf"]).arg(shared("data/radish/aces.clf.bz2")).arg("--relations").arg(shared("data/radish/aces.relations")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let n = r["relations"].as_u64().unwrap();
    assert!(n >= 50 && r["unmatched"].as_u64().unwrap() > 0, "{r}");
    let t = r["translation_error_m"]["mean"].as_f64().unwrap();
    let d = r["rotation_error_deg"]["mean"].as_f64().unwrap();
    // Measured on these 600 scans: 0.0381 m and 0.327 degrees (deterministic); 20-30 % margin.
    assert!(t > 0.0 && t < 1.2 * 0.0381 && d < 1.3 * 0.327, "{r}");
    assert!(r["short"]["mapping"]["relations"].as_u64().unwrap() == n, "{r}");
    assert!(r["odometry"]["relations"].as_u64().unwrap() == n, "{r}");
    assert!(r["mapping"]["keyframes"].as_u64().unwrap() > 20, "{r}");
    // The held-out part: the relations from 120 s on, a part of all of them, scored apart.
    let held = r["held_out"]["relations"]["mapping"]["relations"].as_u64().unwrap();
    assert!(held > 0 && held < n, "{r}");
    assert_eq!(r["held_out"]["short"]["mapping"]["relations"].as_u64().unwrap() + r["held_out"]["long"]["mapping"]["relations"].as_u64().unwrap(), held, "{r}");
    // A relations file with a bad line is an error naming the line.
    let dir = temp_dir("map2d");
    let bad = dir.join("bad.relations");
    std::fs::write(&bad, "1.0 2.0 0.5\n").unwrap();
    let e = sheepdog().args(["eval", "map2d", "--scans", "10", "--clf"]).arg(shared("data/radish/aces.clf.bz2")).arg("--relations").arg(&bad).output().unwrap();
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("line 1"), "{}", String::from_utf8_lossy(&e.stderr));
    std::fs::remove_dir_all(&dir).ok();
}

/// `sim --record` then `map --record`: the recorded packets through the
/// driver, the recorded state as odometry; the map's keyframes stay near
/// the recorded truth and the PCD reads back.
#[test]
fn map_from_a_recording_writes_a_pcd_near_the_truth() {
    let dir = temp_dir("map");
    let rec = dir.join("run.mcap");
    let sim = sheepdog().args(["sim", "--seed", "6", "--duration", "10", "--perception-range", "0", "--backend", "cpu", "--raw-packets", "--record"]).arg(&rec).arg("--png").arg(dir.join("s.png")).output().unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let pcd = dir.join("map.pcd");
    let out = sheepdog().args(["map", "--backend", "cpu", "--json", "--record"]).arg(&rec).arg("-o").arg(&pcd).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(r["sweeps"].as_u64().unwrap() >= 90 && r["keyframes"].as_u64().unwrap() >= 3 && r["points"].as_u64().unwrap() > 10_000, "{r}");
    let after = r["keyframe_error_after_loops_m"].as_array().unwrap();
    assert!(after[1].as_f64().unwrap() < 0.2, "{r}");
    let header = String::from_utf8_lossy(&std::fs::read(&pcd).unwrap()[..200]).to_string();
    assert!(header.contains("DATA binary"), "{header}");
    // A file that is not a recording is an error naming it.
    let bad = sheepdog().args(["map", "-o"]).arg(dir.join("x.pcd")).arg("--record").arg(&pcd).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("map.pcd"), "{}", String::from_utf8_lossy(&bad.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
