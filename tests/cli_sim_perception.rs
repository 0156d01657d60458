//! `sheepdog sim` with the perception cycle riding along: the report counts
//! its cycles and what it saw, and the bird's-eye PNG shows the tracks, the
//! social graph's edges and the crowds over the run (compared with the same
//! run's picture without perception, pixel for pixel).

use std::process::Command;

fn sim(dir: &std::path::Path, name: &str, extra: &[&str]) -> (serde_json::Value, image::RgbImage) {
    let (json, png) = (dir.join(format!("{name}.json")), dir.join(format!("{name}.png")));
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog"))
        .args(["sim", "--duration", "5", "--backend", "cpu", "--out"])
        .arg(&json)
        .arg("--png")
        .arg(&png)
        .args(extra)
        .output()
        .expect("run sheepdog sim");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report = serde_json::from_slice(&std::fs::read(&json).expect("report")).expect("json");
    (report, image::open(&png).expect("png").to_rgb8())
}

#[test]
fn sim_picture_shows_tracks_graph_and_crowds() {
    let dir = std::env::temp_dir().join(format!("sheepdog-sim-perception-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (with, img) = sim(&dir, "with", &[]);
    let (without, plain) = sim(&dir, "without", &["--perception-range", "0"]);
    let p = &with["perception"];
    // One cycle per sweep of the 10 Hz LiDAR.
    assert_eq!(p["cycles"].as_u64(), with["lidar_sweeps"].as_u64(), "{p}");
    assert!(p["most_people_in_graph"].as_u64().unwrap_or(0) >= 5, "{p}");
    assert!(p["crowds_seen"].as_u64().unwrap_or(0) >= 2, "{p}");
    assert!(without.get("perception").is_none());
    // The same run (same seed) without perception gives the same world
    // picture; the differences are the overlay, in its colours.
    assert_eq!(img.dimensions(), plain.dimensions());
    let count = |c: [u8; 3]| img.pixels().zip(plain.pixels()).filter(|(a, b)| a != b && a.0 == c).count();
    let range_circle = count([90, 90, 200]);
    let nodes = count([30, 60, 200]);
    let edges = count([235, 190, 0]) + count([220, 0, 0]);
    assert!(range_circle > 300, "working-range circle: {range_circle} px");
    assert!(nodes > 50, "track nodes: {nodes} px");
    // At 5 s (seed 1) the last cycle has pairs standing too close: crowds
    // (two with the simulator's hot-spot crowds, one before them).
    let last = &p["last_cycle"];
    assert!(last["edges_warning_or_danger"].as_u64().unwrap_or(0) >= 1, "{last}");
    let crowds = last["crowds"].as_array().cloned().unwrap_or_default();
    assert!(!crowds.is_empty() && crowds.iter().all(|c| c["members"].as_array().map_or(0, |m| m.len()) >= 2), "{last}");
    assert!(edges > 5, "edges drawn: {edges} px ({last})");
    assert!(count([150, 60, 170]) > 20, "crowd boxes drawn ({last})");
    std::fs::remove_dir_all(&dir).ok();
}
