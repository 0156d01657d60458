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
    assert!(f("rmse_m") < 0.05 && f("max_error_m") < 0.1 && f("yaw_rmse_deg") < 0.5, "{r}");
    // The raw odometry of the same run drifts more than that (20 s: a few percent of 8 m).
    assert!(f("odometry_max_error_m") > 0.1 && f("odometry_max_error_m") > 2.0 * f("max_error_m"), "{r}");
    assert_eq!(r["divergences"], 0, "{r}");
    assert!(r["sweeps"].as_u64().unwrap() >= 195, "{r}");
    let ms = &r["ms_per_scan"];
    assert!(ms["median"].as_f64().unwrap() > 0.0 && ms["p99"].as_f64().unwrap() >= ms["median"].as_f64().unwrap(), "{r}");
    assert_eq!(r["backend"], "cpu");
    assert!(f("robot_distance_m") > 8.0, "{r}");
    // The same map drives `sheepdog sim` with the NDT localiser.
    let json = dir.join("sim.json");
    let sim = sheepdog().args(["sim", "--seed", "4", "--duration", "8", "--perception-range", "0", "--backend", "cpu", "--localiser", "ndt", "--map"]).arg(&map).arg("--json").arg(&json).arg("--png").arg(dir.join("sim.png")).output().unwrap();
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
