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
