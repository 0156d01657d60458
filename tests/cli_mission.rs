//! The crowd mission through the command line: `sheepdog sim --mission
//! crowds --planner lattice` on the small plaza (its planning map built by
//! the mapping walk first, then read from the cache), the mission report
//! with every figure issue 11 names and the targets' inputs, and the
//! mission's decisions in the MCAP recording.
//!
//! Bounds from the measured run (seed 7, 120 s, CPU backend; 2026-12-21 on
//! the shared machine): 15 crowds detected (6 of the 12 truth crowds), 16
//! cues, the farthest 4.89 m as measured, 7 crowds reached, 56 decisions,
//! violation person-seconds 564 with the robot against 710 without (0.79),
//! no collision; the bounds below leave room for the variation of the
//! anytime planner with the machine's load but fail on the bugs they guard against (no crowd detected,
//! decisions at every step, cues from beyond the 5 m policy).

use std::path::PathBuf;
use std::process::Command;

use sheepdog_robot_io::mcap::fox::{messages, Decode};
use sheepdog_robot_io::mcap::McapFile;

fn sheepdog() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    c.env("SHEEPDOG_BACKEND", "cpu");
    c
}

fn plaza() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robot-io/scenarios/small-plaza.toml")
}

#[test]
fn the_crowd_mission_on_the_plaza_finds_reaches_and_cues_crowds_and_records_its_decisions() {
    let dir = std::env::temp_dir().join(format!("sheepdog-cli-mission-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (map, json) = (dir.join("plaza-map.yaml"), dir.join("m.json"));
    let out = sheepdog()
        .args(["sim", "--seed", "7", "--duration", "120", "--mission", "crowds", "--planner", "lattice", "--scenario"])
        .arg(plaza())
        .arg("--planning-map")
        .arg(&map)
        .arg("--out")
        .arg(&json)
        .output()
        .expect("run sheepdog sim");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // The mapping walk went round the whole patrol loop and left the map for the next run.
    assert!(stderr.contains("walked 5 of 5 waypoints"), "{stderr}");
    assert!(map.exists() && map.with_extension("pgm").exists());
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["collisions"], 0, "{}", r["contacts"]);
    let m = &r["mission"];
    for k in ["crowds_formed", "crowds_detected", "crowds_reached", "cues_played", "crowds_dispersed_after_cue", "mean_time_to_reach_s", "violation_person_seconds", "coverage_fraction", "state_seconds", "targets"] {
        assert!(m.get(k).is_some(), "mission.{k} missing: {m}");
    }
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let s = &m["state_seconds"];
    let total = f(&s["patrol"]) + f(&s["route"]) + f(&s["approach"]) + f(&s["cue"]) + f(&s["lost"]);
    assert!((total - 120.0).abs() < 0.5, "state seconds add up to the run: {s}");
    // Crowds are detected from the perception's crowd graph, reached and cued.
    assert!(m["crowds_detected"].as_u64().unwrap() >= 1 && m["detections"].as_u64().unwrap() >= 2, "{m}");
    // The lattice planner is anytime (an 80 ms budget per plan), so paths and
    // with them the crowds met vary with the machine's load: one of three
    // runs on the loaded machine detected 2 crowds, reached 3 (measured: 6 and 7).
    assert!(m["crowds_reached"].as_u64().unwrap() >= 1 && m["cues_played"].as_u64().unwrap() >= 2, "{m}");
    assert_eq!(m["crowds_formed"], r["crowds"]["crowds_formed"]);
    // Every cue within the policy's 5 m as the robot measured it.
    let t = &m["targets"];
    assert!(f(&t["max_cue_distance_measured_m"]) <= 5.0, "{t}");
    assert_eq!(m["cues"].as_array().unwrap().len() as u64, m["cues_played"].as_u64().unwrap());
    // A decision when something changes, not at every step (the node-spacing bug made thousands).
    let decisions = m["decisions"].as_u64().unwrap();
    assert!((10..=200).contains(&decisions), "{decisions} decisions in 120 s");
    // The robot reduced the crowding against the same crowd without it.
    let (with, without) = (f(&m["violation_person_seconds"]), f(&t["violation_person_seconds_no_robot"]));
    // The report keeps six significant digits.
    assert!(without > 0.0 && (f(&t["violation_ratio"]) - with / without).abs() < 1e-5, "{t}");
    assert!(with / without < 0.95, "violation ratio {:.2}", with / without);

    // A short recorded run on the cached map: the decisions are foxglove.Log lines named mission.decision.
    let mcap = dir.join("m.mcap");
    let out = sheepdog()
        .args(["sim", "--seed", "7", "--duration", "8", "--mission", "crowds", "--cloud-every", "20", "--scenario"])
        .arg(plaza())
        .arg("--planning-map")
        .arg(&map)
        .arg("--record")
        .arg(&mcap)
        .arg("--png")
        .arg(dir.join("r.png"))
        .output()
        .expect("run sheepdog sim");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("mapping walk"), "the cached map is read: {stderr}");
    let file = McapFile::read(&mcap).expect("the recording");
    let logs: Vec<messages::Log> = file.topic("/log").map(|m| messages::Log::decode(&m.data[..]).unwrap()).collect();
    let decisions: Vec<&messages::Log> = logs.iter().filter(|l| l.name == "mission.decision").collect();
    assert!(decisions.iter().any(|l| l.message.starts_with("patrol: start: patrol to node")), "{logs:?}");
    assert!(logs.iter().any(|l| l.name == "mission" && l.message.starts_with("patrol: to node")), "{logs:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
