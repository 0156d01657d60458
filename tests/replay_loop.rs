//! `sheepdog replay --out` runs a recording through the control loop: 20 s
//! of `sim --record --raw-packets` replayed gives the live run's own
//! perception results again (the same sweeps through the same driver and
//! the same boxes, with the odometry prior interpolated from the 2 Hz
//! recorded states), a localisation as close to the recorded truth as the
//! live run's, and a new recording with the simulator's channels.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use sheepdog_robot_io::mcap::McapFile;

fn sheepdog() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sheepdog"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-replay-loop-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ok(out: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{what} failed: {err}");
    err
}

fn json_lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// t, x, y, yaw, true x, true y, true yaw per row.
fn csv(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path).unwrap().lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
}

fn people(frame: &Value) -> Vec<(u64, [f64; 2])> {
    frame["people"].as_array().unwrap().iter().map(|p| (p["id"].as_u64().unwrap(), [p["world_xy"][0].as_f64().unwrap(), p["world_xy"][1].as_f64().unwrap()])).collect()
}

#[test]
fn a_recorded_sim_replays_through_the_loop_to_the_live_results() {
    let dir = temp_dir("sim");
    let (rec, live_social, live_csv) = (dir.join("live.mcap"), dir.join("live.jsonl"), dir.join("live.csv"));
    let out = sheepdog()
        .args(["sim", "--backend", "cpu", "--seed", "4", "--duration", "20", "--raw-packets", "--record"])
        .arg(&rec)
        .arg("--social")
        .arg(&live_social)
        .arg("--trajectory")
        .arg(&live_csv)
        .arg("--png")
        .arg(dir.join("live.png"))
        .output()
        .unwrap();
    ok(&out, "sim --record");
    let (new, rep_social, rep_csv) = (dir.join("replayed.mcap"), dir.join("replayed.jsonl"), dir.join("replayed.csv"));
    let out = sheepdog().args(["replay", "--backend", "cpu"]).arg(&rec).arg("--out").arg(&new).arg("--social").arg(&rep_social).arg("--trajectory").arg(&rep_csv).output().unwrap();
    let err = ok(&out, "replay --out");
    assert!(err.contains("through the control loop"), "{err}");

    // The same perception cycles at the same times (one per sweep).
    let (live, replayed) = (json_lines(&live_social), json_lines(&rep_social));
    assert!(live.len() >= 190, "{} live cycles in 20 s", live.len());
    assert_eq!(live.len(), replayed.len(), "cycles: live {} replayed {}", live.len(), replayed.len());
    let (mut same_ids, mut seen, mut worst) = (0usize, 0usize, 0.0f64);
    for (a, b) in live.iter().zip(&replayed) {
        assert!((a["t_s"].as_f64().unwrap() - b["t_s"].as_f64().unwrap()).abs() < 1e-6, "{} vs {}", a["t_s"], b["t_s"]);
        let (pa, pb) = (people(a), people(b));
        same_ids += usize::from(pa.iter().map(|p| p.0).eq(pb.iter().map(|p| p.0)));
        // every live person has a replayed one where it stood
        for (_, p) in &pa {
            seen += 1;
            let d = pb.iter().map(|(_, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
    }
    eprintln!("replay through the loop: {} cycles, {seen} people, worst {worst:.3} m from a replayed one, the same IDs in {same_ids} cycles", live.len());
    assert!(seen > 200, "only {seen} people seen in 20 s: the test says nothing");
    // Bounds: the recording keeps the odometry of every step, so the pose
    // prior is the live one; people's positions are rounded to the
    // centimetre in the JSON lines, and 2.0 cm was measured at worst
    // (seed 4; 3.2 cm when the recorder kept the state at 2 Hz).
    assert!(worst < 0.03, "a live person is {worst:.3} m from every replayed one");
    assert!(same_ids * 100 >= live.len() * 98, "the same track IDs in only {same_ids} of {} cycles", live.len());

    // Localisation: the replayed estimate is the live one within the
    // interpolation, and as far from the recorded truth as the live one.
    let (lc, rc) = (csv(&live_csv), csv(&rep_csv));
    assert!(rc.len() >= 190 && rc[0].len() == 7, "{} rows", rc.len());
    let truth_err = |rows: &[Vec<f64>]| rows.iter().map(|r| (r[1] - r[4]).hypot(r[2] - r[5])).sum::<f64>() / rows.len() as f64;
    let mut est_gap = 0.0f64;
    for r in &rc {
        let l = lc.iter().min_by(|a, b| (a[0] - r[0]).abs().total_cmp(&(b[0] - r[0]).abs())).unwrap();
        if (l[0] - r[0]).abs() < 0.006 {
            est_gap = est_gap.max((l[1] - r[1]).hypot(l[2] - r[2]));
        }
    }
    eprintln!("estimate: replayed vs live at most {est_gap:.4} m; mean error to the recorded truth: replayed {:.4} m, live {:.4} m", truth_err(&rc), truth_err(&lc));
    // Both had the odometry of every step: the same estimate (0.0000 m
    // measured, seed 4; 2.9 cm when the recorder kept the state at 2 Hz and
    // the replay interpolated it).
    assert!(est_gap < 1e-3, "replayed estimate {est_gap:.4} m from the live one");
    assert!((truth_err(&rc) - truth_err(&lc)).abs() < 0.02, "error to truth: replayed {:.3} m, live {:.3} m", truth_err(&rc), truth_err(&lc));

    // The new recording carries the simulator's channels with what the loop computed.
    let file = McapFile::read(&new).unwrap();
    assert!(file.finished && file.damaged.is_empty());
    for topic in ["/lidar/points", "/tf", "/perception/scene", "/perception/social", "/camera/front/detections", "/camera/front/boxes", "/robot/pose", "/robot/state", "/log"] {
        assert!(file.topic(topic).next().is_some(), "{topic} missing from the replayed recording");
    }
    assert_eq!(file.topic("/perception/social").count(), replayed.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replay_through_the_loop_needs_raw_packets_and_says_how_to_record_them() {
    let dir = temp_dir("noraw");
    let rec = dir.join("clouds-only.mcap");
    let out = sheepdog().args(["sim", "--backend", "cpu", "--seed", "2", "--duration", "1", "--perception-range", "0", "--record"]).arg(&rec).arg("--png").arg(dir.join("x.png")).output().unwrap();
    ok(&out, "sim --record");
    let out = sheepdog().arg("replay").arg(&rec).args(["--out"]).arg(dir.join("new.mcap")).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--raw-packets") && err.contains("clouds-only.mcap"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
