//! `sheepdog track` on the real campus video (first 30 frames): one JSON
//! line per frame, persistent IDs for the people who stay in view, and a
//! corrupt frame reported by name and skipped without stopping the run.

use std::process::Command;

use sheepdog_engine::paths::{shared_dir, shared_file};

fn tracks_per_frame(stdout: &str) -> Vec<Vec<(u64, bool)>> {
    stdout
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}"));
            v["tracks"].as_array().expect("tracks").iter().map(|t| (t["id"].as_u64().expect("id"), t["confirmed"].as_bool().expect("confirmed"))).collect()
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
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog")).env("SHEEPDOG_BACKEND", "cpu").args(["track", "--json", "--dir"]).arg(&dir).output().expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a bad frame makes the exit code 1: {stderr}");
    assert!(stderr.contains("0015.jpg"), "{stderr}");
    let frames = tracks_per_frame(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(frames.len(), 29, "one line per readable frame");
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
