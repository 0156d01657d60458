//! The one control loop through the command line: `sheepdog sim` driving the
//! simulated robot (deterministic per seed, no collisions), its answer to
//! injected faults, `sheepdog run` against `sheepdog sim --serve` in another
//! process (also serving the Foxglove live view), and `sheepdog run`
//! refusing to start when nothing answers.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn sheepdog() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sheepdog"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-loop-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sim_report(dir: &Path, name: &str, extra: &[&str]) -> serde_json::Value {
    let json = dir.join(format!("{name}.json"));
    let out = sheepdog().args(["sim", "--backend", "cpu", "--out"]).arg(&json).args(extra).output().expect("run sheepdog sim");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap()
}

/// The report without what depends on the machine's speed or the file names.
fn without_timings(mut v: serde_json::Value) -> serde_json::Value {
    let o = v.as_object_mut().unwrap();
    for k in ["wall_seconds", "realtime_factor", "png"] {
        o.remove(k);
    }
    o["loop"].as_object_mut().unwrap().remove("mean_step_ms");
    o["perception"].as_object_mut().unwrap().remove("timings_ms_per_cycle");
    v
}

#[test]
fn the_loop_drives_the_simulated_robot_deterministically_and_safely() {
    let dir = temp_dir("det");
    let a = sim_report(&dir, "a", &["--seed", "1", "--duration", "40"]);
    let b = sim_report(&dir, "b", &["--seed", "1", "--duration", "40"]);
    assert_eq!(without_timings(a.clone()), without_timings(b));
    assert_eq!(a["collisions"], 0, "{a}");
    // The patrol walks: 40 s at up to 0.6 m/s, less the turns and slowdowns.
    let walked = a["robot_distance_m"].as_f64().unwrap();
    assert!(walked > 15.0 && walked < 24.0, "walked {walked} m");
    assert_eq!(a["perception"]["cycles"], a["lidar_sweeps"]);
    // Crowds that stood together within 5 m were asked to keep their distance, from within 5 m.
    let cues = a["voice"]["cues"].as_array().unwrap();
    assert!(!cues.is_empty(), "{}", a["voice"]);
    assert!(cues.iter().all(|c| c["distance_m"].as_f64().unwrap() <= 5.0 && c["size"].as_u64().unwrap() >= 2), "{}", a["voice"]);
    // The startup (no sensor heard yet) is the only stop on a quiet run.
    assert!(a["safety"]["interventions_by_reason"]["lidar_timeout"].as_u64() == Some(1), "{}", a["safety"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn faults_stop_the_robot_within_200_ms_of_detection_and_it_resumes() {
    let dir = temp_dir("faults");
    let r = sim_report(&dir, "f", &["--seed", "3", "--duration", "40", "--faults", "lidar-drop@10+3,camera-drop@18+3:left,link-loss@26+2,packet-loss@0+40:0.2"]);
    assert_eq!(r["collisions"], 0, "{r}");
    let faults = r["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 4);
    for f in faults.iter().filter(|f| f["calls_for_stop"] == true) {
        let detected = f["detected_after_ms"].as_f64().unwrap_or(f64::NAN);
        let stopped = f["stopped_after_ms"].as_f64().unwrap_or(f64::NAN);
        let resumed = f["resumed_after_ms"].as_f64().unwrap_or(f64::NAN);
        // A watchdog names the fault once the silence exceeds its timeout
        // (0.3 s LiDAR and state, 1 s camera) plus at most one sweep period.
        assert!(detected > 0.0 && detected <= 1150.0, "{f}");
        assert!(stopped <= 200.0, "{f}");
        assert!(resumed < 2000.0, "{f}");
    }
    // 20 % of the LiDAR packets lost: counted, and the robot still patrols.
    assert!(r["dropped_packets"].as_u64().unwrap() > 5_000, "{}", r["dropped_packets"]);
    assert!(r["robot_distance_m"].as_f64().unwrap() > 8.0, "{}", r["robot_distance_m"]);
    assert!(r["safety"]["max_stop_latency_ms"].as_f64().unwrap() <= 200.0);
    std::fs::remove_dir_all(&dir).ok();
}

fn load_csv(path: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path).unwrap().lines().skip(1).map(|l| {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        [v[0], v[1], v[2]]
    }).collect()
}

/// A served simulator takes fixed loopback ports: one at a time.
static SERVED: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn sheepdog_run_drives_a_served_simulator_as_sim_does() {
    let _served = SERVED.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("serve");
    let robot_toml = dir.join("robot.toml");
    let served = dir.join("served.json");
    let mut server = sheepdog()
        .args(["sim", "--seed", "5", "--duration", "12", "--out"])
        .arg(&served)
        .arg("--serve")
        .arg(&robot_toml)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sim --serve");
    for _ in 0..50 {
        if robot_toml.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let (run_csv, run_json) = (dir.join("run.csv"), dir.join("run.json"));
    let out = sheepdog().args(["run", "--backend", "cpu", "--duration", "8", "--robot"]).arg(&robot_toml).arg("--trajectory").arg(&run_csv).arg("--out").arg(&run_json).output().expect("sheepdog run");
    let server_done = server.wait().expect("sim --serve");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(server_done.success());
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&served).unwrap()).unwrap();
    assert!(report["commands_sent"].as_u64().unwrap() > 700, "{report}");
    assert_eq!(report["collisions"], 0);
    // The live RS-16 (its UDP packets through the driver) drives the
    // perception: one cycle per sweep, 10 Hz over the 8 s.
    let ran: serde_json::Value = serde_json::from_slice(&std::fs::read(&run_json).unwrap()).unwrap();
    let cycles = ran["loop"]["perception_cycles"].as_u64().unwrap();
    assert!((70..=82).contains(&cycles), "{cycles} perception cycles in 8 s of live sweeps");
    // The same patrol in `sheepdog sim`: the path the outside loop walked
    // lies on the path the in-process loop walked.
    let sim_csv = dir.join("sim.csv");
    sim_report(&dir, "sim", &["--seed", "5", "--duration", "12", "--trajectory", sim_csv.to_str().unwrap()]);
    let (ran, simulated) = (load_csv(&run_csv), load_csv(&sim_csv));
    let walked = (ran.last().unwrap()[2] - ran[0][2]).abs();
    assert!(walked > 2.0, "walked {walked} m");
    let off = ran.iter().map(|p| simulated.iter().map(|q| (p[1] - q[1]).hypot(p[2] - q[2])).fold(f64::INFINITY, f64::min)).fold(0.0, f64::max);
    assert!(off < 0.1, "path off by {off} m");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_refuses_to_start_naming_what_is_silent() {
    // `run` binds the robot's fixed sensor ports, as the served simulator's tests do.
    let _served = SERVED.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("silent");
    let robot_toml = dir.join("robot.toml");
    let defaults = sheepdog().args(["config", "--print-defaults"]).output().unwrap();
    assert!(defaults.status.success());
    let text = String::from_utf8(defaults.stdout).unwrap();
    // The defaults parse back, and a served simulator's loopback addresses
    // with a short timeout give a configuration nothing answers on.
    std::fs::write(&robot_toml, &text).unwrap();
    assert!(sheepdog().args(["config", "--check"]).arg(&robot_toml).output().unwrap().status.success());
    let loopback = text
        .replace("192.168.1.102", "127.0.0.1")
        .replace("192.168.1.200", "127.0.0.1")
        .replace("192.168.123.162:8008", "127.0.0.1:0")
        .replace("192.168.123.10:8007", "127.0.0.1:9")
        .replace("startup_timeout_s = 5.0", "startup_timeout_s = 0.5");
    // V4L2 is in the binary: a camera device that is not there is named as such.
    let no_device = loopback.replace("v4l2:/dev/video0", "v4l2:/dev/sheepdog-no-such-video0");
    std::fs::write(&robot_toml, &no_device).unwrap();
    let out = sheepdog().args(["run", "--backend", "cpu", "--robot"]).arg(&robot_toml).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/sheepdog-no-such-video0") && err.contains("no such V4L2 camera device"), "{err}");
    let loopback = (0..4).fold(loopback, |t, i| t.replace(&format!("v4l2:/dev/video{i}"), "udp:127.0.0.1:0"));
    std::fs::write(&robot_toml, loopback).unwrap();
    let out = sheepdog().args(["run", "--backend", "cpu", "--robot"]).arg(&robot_toml).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for needle in ["not starting", "Laikago link", "RS-16", "camera front", "camera right"] {
        assert!(err.contains(needle), "{needle} missing: {err}");
    }
    std::fs::write(&robot_toml, "startup_timeout_s = -1").unwrap();
    let out = sheepdog().args(["run", "--robot"]).arg(&robot_toml).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("startup_timeout_s"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_live_serves_the_robots_channels_to_a_foxglove_client() {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::{connect, Message};
    let _served = SERVED.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("run-live");
    let robot_toml = dir.join("robot.toml");
    let mut server = sheepdog().args(["sim", "--seed", "5", "--duration", "10", "--serve"]).arg(&robot_toml).stderr(Stdio::null()).spawn().expect("start sim --serve");
    for _ in 0..50 {
        if robot_toml.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let run = sheepdog()
        .args(["run", "--backend", "cpu", "--duration", "6", "--live", &format!("127.0.0.1:{port}"), "--robot"])
        .arg(&robot_toml)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sheepdog run --live");
    let t0 = std::time::Instant::now();
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let mut ws = loop {
        match connect(req.clone()) {
            Ok((ws, _)) => break ws,
            Err(_) if t0.elapsed().as_secs() < 30 => std::thread::sleep(std::time::Duration::from_millis(100)),
            Err(e) => panic!("no live view on port {port}: {e}"),
        }
    };
    // the real robot's channels, advertised with their Foxglove schemas as the run starts them
    let mut topics = std::collections::BTreeMap::new();
    while !(topics.contains_key("/lidar/points") && topics.contains_key("/perception/scene") && topics.contains_key("/tf")) {
        assert!(t0.elapsed().as_secs() < 40, "advertised so far: {topics:?}");
        if let Ok(Message::Text(t)) = ws.read() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    topics.insert(c["topic"].as_str().unwrap().to_string(), c["schemaName"].as_str().unwrap().to_string());
                }
            }
        }
    }
    assert_eq!(topics["/lidar/points"], "foxglove.PointCloud");
    assert_eq!(topics["/perception/scene"], "foxglove.SceneUpdate");
    assert_eq!(topics["/tf"], "foxglove.FrameTransforms");
    drop(ws);
    let out = run.wait_with_output().unwrap();
    let _ = server.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("ws://127.0.0.1:{port}")), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
