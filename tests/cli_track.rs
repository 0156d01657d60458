//! `sheepdog track` on the real campus video (first 30 frames): one JSON
//! line per frame (people, edges, crowds), persistent IDs for the people
//! who stay in view, MOTChallenge text that matches the JSON, and a corrupt
//! frame reported by name and skipped without stopping the run.

use std::process::Command;

use sheepdog_engine::paths::{shared_dir, shared_file};

fn tracks_per_frame(stdout: &str) -> Vec<Vec<(u64, bool)>> {
    stdout
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}"));
            v["people"].as_array().expect("people").iter().map(|t| (t["id"].as_u64().expect("id"), t["confirmed"].as_bool().expect("confirmed"))).collect()
        })
        .collect()
}

#[test]
fn tracks_persist_through_the_campus_video_and_bad_frames_are_skipped() {
    shared_file("data/vtest/0000.jpg");
    let dir = std::env::temp_dir().join(format!("sheepdog-track-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    for i in 0..30 {
        let name = format!("{i:04}.jpg");
        std::fs::copy(shared_dir().join("data/vtest").join(&name), dir.join(&name)).expect("copy");
    }
    std::fs::write(dir.join("0015.jpg"), b"not a jpeg").expect("corrupt one frame");
    let mot = dir.join("results/mot.txt");
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog")).env("SHEEPDOG_BACKEND", "cpu").args(["track", "--json", "--mot"]).arg(&mot).arg("--dir").arg(&dir).output().expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a bad frame makes the exit code 1: {stderr}");
    assert!(stderr.contains("0015.jpg"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let frames = tracks_per_frame(&stdout);
    assert_eq!(frames.len(), 29, "one line per readable frame");
    check_people_edges_and_mot(&stdout, &std::fs::read_to_string(&mot).expect("--mot creates its folder and writes"));
    let confirmed = |f: &Vec<(u64, bool)>| f.iter().filter(|t| t.1).map(|t| t.0).collect::<std::collections::BTreeSet<_>>();
    let early = confirmed(&frames[8]);
    assert!(early.len() >= 3, "{early:?}");
    // The three walkers in view at frame 8 are still tracked under the same
    // IDs in the last ten frames (one of them is occluded now and then as
    // they cross), across the skipped frame.
    let late: std::collections::BTreeSet<u64> = frames[19..].iter().flat_map(confirmed).collect();
    assert!(early.is_subset(&late), "{early:?} -> {late:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every person has the social fields; every edge's distance is the
/// distance of its people; the MOT lines are the confirmed, matched people
/// of the JSON, frame by frame (frames counted from 1, the skipped one too).
fn check_people_edges_and_mot(stdout: &str, mot: &str) {
    let mut want = Vec::new();
    for l in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        let frame_no = v["frame"].as_str().unwrap().trim_end_matches(".jpg").parse::<usize>().unwrap() + 1;
        let people = v["people"].as_array().unwrap();
        for p in people {
            assert_eq!(p["box_xyxy"].as_array().map(|b| b.len()), Some(4), "{p}");
            assert_eq!(p["camera"], "video");
            assert_eq!(p["world_xy"].as_array().map(|b| b.len()), Some(2), "{p}");
            assert_eq!(p["velocity_xy"].as_array().map(|b| b.len()), Some(2), "{p}");
            if let (Some(s), true) = (p["score"].as_f64(), p["confirmed"].as_bool().unwrap()) {
                assert!((0.0..=1.0).contains(&s));
                let b: Vec<f64> = p["box_xyxy"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                want.push(format!("{frame_no},{},{:.2},{:.2},{:.2},{:.2},{s:.3},-1,-1,-1", p["id"], b[0], b[1], b[2] - b[0], b[3] - b[1]));
            }
        }
        for e in v["edges"].as_array().unwrap() {
            let at = |id: &serde_json::Value| people.iter().find(|p| p["id"] == *id).map(|p| [p["world_xy"][0].as_f64().unwrap(), p["world_xy"][1].as_f64().unwrap()]).unwrap();
            let (a, b) = (at(&e["a"]), at(&e["b"]));
            assert!((e["distance_m"].as_f64().unwrap() - (a[0] - b[0]).hypot(a[1] - b[1])).abs() < 0.02, "{e}");
            assert!(["safe", "warning", "danger"].contains(&e["level"].as_str().unwrap()));
        }
        assert!(v["crowds"].is_array());
    }
    let got: Vec<&str> = mot.lines().collect();
    assert!(!want.is_empty());
    assert_eq!(got, want);
}
