//! `sheepdog eval perception` end to end on both backends: the simulator's
//! real RS-16 packets decoded, projected on the engine, people located,
//! tracked and grouped, the cycle's own graph and tracks scored against the
//! simulator's ground truth, the robot walking, the cameras with a
//! detector's errors. The bounds guard the figures measured over these 30 s
//! of seed 1 with the simulator's gathering crowds (half the groups already
//! standing at the start; median error 0.160 m, coverage 0.57, MOTA 0.43,
//! IDF1 0.37, pairs precision 0.76 / recall 0.30, crowd F1 0.42, 11.7 ID
//! switches per 100 track-frames; before the crowds changed: 0.146 m, 0.61,
//! 0.51, 0.49, 0.67 / 0.28, 0.53, 6.5; after session 6's merges, which
//! changed when the voice cue plays (so when cued groups disperse), the
//! same 30 s give 0.157 m, coverage 0.549, MOTA 0.414, IDF1 0.357, pairs
//! 0.77 / 0.28, crowd F1 0.38, 11.5 switches; which change moved them was
//! not isolated): a regression in any stage of the chain moves them.

use std::process::Command;

fn run(backend: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog"))
        .args(["eval", "perception", "--duration", "30", "--json", "--backend", backend])
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("json report")
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[test]
fn perception_chain_against_simulator_truth() {
    let cpu = run("cpu");
    let median = f(&cpu["position_error_m"]["median"]);
    assert!(median < 0.2, "median position error within 10 m {median}");
    for band in ["0-5m", "5-10m"] {
        let b = &cpu["by_range"][band];
        assert!(b["person_frames"].as_u64().unwrap_or(0) > 500, "{band}: {b}");
        assert!(f(&b["coverage"]) > 0.45 && f(&b["mota"]) > 0.3, "{band}: {b}");
    }
    assert!(f(&cpu["coverage"]) > 0.52, "coverage {}", cpu["coverage"]);
    assert!(f(&cpu["mota"]) > 0.38 && f(&cpu["idf1"]) > 0.32, "MOTA {} IDF1 {}", cpu["mota"], cpu["idf1"]);
    assert!(f(&cpu["pairs"]["precision"]) > 0.6 && f(&cpu["pairs"]["recall"]) > 0.22, "{}", cpu["pairs"]);
    assert!(f(&cpu["crowds"]["f1"]) > 0.37, "{}", cpu["crowds"]);
    assert!(f(&cpu["id_switches_per_100"]) < 14.0, "{}", cpu["id_switches_per_100"]);
    assert!(f(&cpu["robot_walked_m"]) > 5.0, "the robot walks: {}", cpu["robot_walked_m"]);
    // The GPU projection gives the same per-box depths, so the same scores.
    let gpu = run("gpu");
    for key in ["pairs", "crowds", "coverage", "mota", "idf1", "id_switches_per_100"] {
        assert_eq!(cpu[key], gpu[key], "{key}");
    }
}

/// The detector in the loop: the cameras draw pictures (people cut from the
/// PETS footage), YOLOv8n and OSNet run on them every cycle, and the
/// detections are scored against the pictures' truth boxes. The bounds
/// guard the figures measured over these 5 s of seed 1 (recall 0.876,
/// precision 0.909; by band 0.839 / 0.869 / 0.967 / 0.753 recall; tracks:
/// median error 0.150 m, coverage 0.662).
#[test]
fn detector_in_the_loop_finds_the_drawn_people() {
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog"))
        .args(["eval", "perception", "--detector", "--duration", "5", "--json", "--backend", "cpu"])
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json report");
    let d = &r["detection"];
    assert!(d["truth_boxes"].as_u64().unwrap_or(0) > 800, "{d}");
    assert!(f(&d["recall"]) > 0.83 && f(&d["precision"]) > 0.86, "{d}");
    let bands = d["by_range"].as_array().expect("bands");
    let names: Vec<&str> = bands.iter().map(|b| b["band"].as_str().unwrap_or("")).collect();
    assert_eq!(names, ["0-5m", "5-10m", "10-20m", "20m+"]);
    for (b, least) in bands.iter().zip([0.78, 0.8, 0.9, 0.65]) {
        assert!(f(&b["recall"]) > least && f(&b["precision"]) > 0.8, "{b}");
    }
    assert!(f(&r["position_error_m"]["median"]) < 0.2 && f(&r["coverage"]) > 0.6, "median {} coverage {}", r["position_error_m"]["median"], r["coverage"]);
    assert!(r["cameras"].as_str().unwrap_or("").contains("PETS"), "{}", r["cameras"]);
}
