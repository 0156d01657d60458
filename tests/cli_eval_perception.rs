//! `sheepdog eval perception` end to end on both backends: the simulator's
//! real RS-16 packets decoded, projected on the engine, people located,
//! tracked and grouped, scored against the simulator's ground truth. The
//! bounds guard the figures measured over these 30 s (median error within
//! 10 m 0.078 m, pairs precision 0.96 / recall 0.93, crowd F1 0.94, 0.90 ID
//! switches per 100 track-frames, 0.20 within 10 m): a regression in any
//! stage of the chain moves them.

use std::process::Command;

fn run(backend: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog"))
        .args(["eval", "perception", "--duration", "30", "--json", "--backend", backend])
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("json report")
}

#[test]
fn perception_chain_against_simulator_truth() {
    let cpu = run("cpu");
    let near = cpu["position_error_m"]["within_10m_median"].as_f64().expect("median");
    assert!(near < 0.11, "median position error within 10 m {near}");
    assert!(cpu["position_error_m"]["by_band"]["0-5m"]["n"].as_u64().unwrap_or(0) > 100);
    assert!(cpu["pairs"]["recall"].as_f64().unwrap_or(0.0) > 0.88, "{}", cpu["pairs"]);
    assert!(cpu["pairs"]["precision"].as_f64().unwrap_or(0.0) > 0.93, "{}", cpu["pairs"]);
    assert!(cpu["crowds"]["f1"].as_f64().unwrap_or(0.0) > 0.9, "{}", cpu["crowds"]);
    assert!(cpu["id_switches_per_100_within_10m"].as_f64().unwrap_or(99.0) < 0.6, "{}", cpu["id_switches_per_100_within_10m"]);
    assert!(cpu["id_switches_per_100"].as_f64().unwrap_or(99.0) < 1.3, "{}", cpu["id_switches_per_100"]);
    // The GPU projection gives the same per-box depths, so the same scores.
    let gpu = run("gpu");
    for key in ["pairs", "crowds", "id_switches_per_100"] {
        assert_eq!(cpu[key], gpu[key], "{key}");
    }
}
