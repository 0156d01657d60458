//! `sheepdog sim` with the perception cycle riding along: the report counts
//! its cycles and what it saw, and the bird's-eye PNG shows the tracks, the
//! social graph's edges and the crowds over the run (compared with the same
//! run's picture without perception, pixel for pixel).

use std::process::Command;

use sheepdog_perception::draw::{CROWD, DANGER, WARNING};
/// The working range's circle (as `sheepdog sim` draws it).
const RANGE: image::Rgb<u8> = image::Rgb([90, 90, 200]);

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
    // picture; the differences are the overlay, in its colours. Counted in
    // the middle of the map, around the robot (at 5 s it is within 15 m of
    // the centre), so that the legend's samples of the same colours in the
    // corners do not count.
    assert_eq!(img.dimensions(), plain.dimensions());
    let middle = |x: u32, y: u32| (250..750).contains(&x) && (330..750).contains(&y);
    let count_if = |f: &dyn Fn([u8; 3]) -> bool| img.enumerate_pixels().zip(plain.pixels()).filter(|((x, y, a), b)| middle(*x, *y) && a != b && f(a.0)).count();
    let count = |c: image::Rgb<u8>| count_if(&|p| p == c.0);
    let range_circle = count(RANGE);
    let palette: Vec<[u8; 3]> = sheepdog_viz::palette::ULTRALYTICS.to_vec();
    let nodes = count_if(&|p| palette.contains(&p));
    let edges = count(WARNING) + count(DANGER);
    assert!(range_circle > 300, "working-range circle: {range_circle} px");
    assert!(nodes > 50, "track nodes and their ID labels: {nodes} px");
    // At 5 s (seed 1) the last cycle has pairs standing too close: crowds
    // (two with the simulator's hot-spot crowds, one before them).
    let last = &p["last_cycle"];
    assert!(last["edges_warning_or_danger"].as_u64().unwrap_or(0) >= 1, "{last}");
    let crowds = last["crowds"].as_array().cloned().unwrap_or_default();
    assert!(!crowds.is_empty() && crowds.iter().all(|c| c["members"].as_array().map_or(0, |m| m.len()) >= 2), "{last}");
    assert!(edges > 5, "edges drawn: {edges} px ({last})");
    assert!(count(CROWD) > 20, "crowd hulls drawn ({last})");
    std::fs::remove_dir_all(&dir).ok();
}
