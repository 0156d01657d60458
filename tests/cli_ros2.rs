//! `sheepdog sim --ros2` through the command line, with a Zenoh session in
//! the test as the ROS 2 side: the point clouds decode as
//! sensor_msgs/PointCloud2 with the very points the run's recording holds,
//! the detections as vision_msgs/Detection2DArray with the boxes, ids and
//! stamps of the run's social JSON lines; a Twist on /cmd_vel drives the
//! loop only with `--ros2-teleop`, and `--ros2-teleop` on an endpoint
//! reachable from outside is refused before the run starts.
#![cfg(feature = "ros2")]

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::Duration;

use sheepdog_robot_io::mcap::fox::{messages, Decode};
use sheepdog_robot_io::mcap::McapFile;
use sheepdog_robot_io::ros2::peer;
use sheepdog_robot_io::ros2::messages::{Detection2DArray, PointCloud2, RosMessage, Twist, Vector3};
use zenoh::Wait;

fn sheepdog() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    c.env("SHEEPDOG_BACKEND", "cpu");
    c
}

fn free_endpoint() -> String {
    peer::free_loopback_endpoint().unwrap()
}

fn client(endpoint: &str) -> zenoh::Session {
    peer::connect_client(endpoint, Duration::from_secs(60)).unwrap()
}

fn key(topic: &str, type_name: &str) -> String {
    peer::topic_key(0, topic, type_name).unwrap()
}

fn collect(session: &zenoh::Session, key: &str) -> (zenoh::pubsub::Subscriber<()>, peer::Inbox) {
    peer::collect(session, key).unwrap()
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sheepdog-ros2-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `sheepdog ARGS --png DIR/sim.png`, stderr kept for the failure message.
fn spawn_sim(args: &[&str], dir: &std::path::Path) -> std::process::Child {
    sheepdog().args(args).arg("--png").arg(dir.join("sim.png")).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

/// The recorded run of the topic tests: seed 3, 6 s, every return kept
/// (`--cloud-voxel 0`), the recording and the social lines in `dir`.
fn spawn_recorded_sim(endpoint: &str, dir: &std::path::Path) -> (std::process::Child, std::path::PathBuf, std::path::PathBuf) {
    let (mcap, social) = (dir.join("run.mcap"), dir.join("social.jsonl"));
    let args = ["sim", "--seed", "3", "--duration", "6", "--pedestrians", "30", "--cloud-voxel", "0", "--ros2", endpoint, "--record", path_str(&mcap), "--social", path_str(&social)];
    (spawn_sim(&args, dir), mcap, social)
}

fn path_str(p: &std::path::Path) -> &str {
    p.to_str().expect("a UTF-8 temp path")
}

/// The recording's clouds by stamp (sec, nanosec).
fn recorded_clouds(mcap: &std::path::Path) -> BTreeMap<(u32, u32), messages::PointCloud> {
    McapFile::read(mcap)
        .unwrap()
        .topic("/lidar/points")
        .map(|m| {
            let pc = messages::PointCloud::decode(&m.data[..]).unwrap();
            let ts = pc.timestamp.unwrap();
            ((ts.sec(), ts.nsec()), pc)
        })
        .collect()
}

fn social_lines(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// The people with a box from `camera` in the social line stamped `t`.
fn boxed_people<'a>(lines: &'a [serde_json::Value], camera: &str, t: f64) -> Vec<&'a serde_json::Value> {
    let line = lines.iter().find(|l| (l["t_s"].as_f64().unwrap() - t).abs() < 1e-6).unwrap_or_else(|| panic!("no social line at {t}"));
    line["people"].as_array().unwrap().iter().filter(|p| p["camera"] == camera && !p["box_xyxy"].is_null()).collect()
}

fn xyxy(person: &serde_json::Value) -> Vec<f64> {
    person["box_xyxy"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
}

#[test]
fn sim_ros2_publishes_the_recordings_clouds_and_the_social_boxes() {
    let dir = temp("topics");
    let endpoint = free_endpoint();
    let (child, mcap, social) = spawn_recorded_sim(&endpoint, &dir);
    let peer = client(&endpoint);
    let (_a, clouds) = collect(&peer, &key("/lidar/points", PointCloud2::TYPE_NAME));
    let det_key = key("/camera/*/detections", Detection2DArray::TYPE_NAME);
    let (_b, detections) = collect(&peer, &det_key);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("ROS 2: node /sheepdog on {endpoint}")), "{stderr}");

    // the recording's clouds by stamp (every return, exact: --cloud-voxel 0)
    let recorded = recorded_clouds(&mcap);
    let clouds = clouds.lock().unwrap();
    assert!(clouds.len() >= 20, "{} clouds received of {} recorded", clouds.len(), recorded.len());
    for peer::Received { payload, .. } in clouds.iter() {
        let pc = PointCloud2::from_cdr(payload).unwrap();
        let stamp = (pc.header.stamp.sec as u32, pc.header.stamp.nanosec);
        let r = &recorded[&stamp];
        let n = r.data.len() / 14;
        assert_eq!((pc.header.frame_id.as_str(), pc.width as usize), ("lidar", n));
        for i in [0, n / 2, n - 1] {
            let (a, b) = (&pc.data[18 * i..18 * i + 18], &r.data[14 * i..14 * i + 14]);
            assert_eq!(a[..12], b[..12], "x y z of point {i} at {stamp:?}");
            assert_eq!((f32::from_le_bytes(a[12..16].try_into().unwrap()), a[16]), (b[12] as f32, b[13]));
        }
    }

    // the detections are the social lines' boxes, per camera, same stamps and ids
    let lines = social_lines(&social);
    let detections = detections.lock().unwrap();
    assert!(detections.len() >= 40, "{} detection arrays", detections.len());
    let mut boxes = 0;
    for peer::Received { key, payload, .. } in detections.iter() {
        let d = Detection2DArray::from_cdr(payload).unwrap();
        let camera = key.split('/').nth(2).unwrap();
        assert_eq!(d.header.frame_id, format!("camera_{camera}"));
        let t = d.header.stamp.as_secs();
        let people = boxed_people(&lines, camera, t);
        assert_eq!(d.detections.len(), people.len(), "{camera} at {t}");
        for (det, p) in d.detections.iter().zip(&people) {
            let b = xyxy(p);
            assert_eq!(det.id, p["id"].to_string());
            assert!((det.bbox.center_x - (b[0] + b[2]) / 2.0).abs() < 1e-9 && (det.bbox.size_y - (b[3] - b[1])).abs() < 1e-9);
            assert_eq!(det.results[0].hypothesis.class_id, "person");
            assert!((det.results[0].hypothesis.score - p["score"].as_f64().unwrap()).abs() < 1e-9);
            boxes += 1;
        }
    }
    assert!(boxes > 0, "no box in {} detection arrays", detections.len());
    std::fs::remove_dir_all(&dir).ok();
}

/// The teleop runs: seed 2, 5 s, no perception, the report in `report`.
fn teleop_args<'a>(endpoint: &'a str, report: &'a std::path::Path, teleop: bool) -> Vec<&'a str> {
    let mut args = vec!["sim", "--seed", "2", "--duration", "5", "--perception-range", "0", "--ros2", endpoint, "--out", path_str(report)];
    if teleop {
        args.push("--ros2-teleop");
    }
    args
}

fn teleop_run(teleop: bool) -> serde_json::Value {
    let dir = temp(if teleop { "teleop-on" } else { "teleop-off" });
    let endpoint = free_endpoint();
    let report = dir.join("sim.json");
    let mut child = spawn_sim(&teleop_args(&endpoint, &report, teleop), &dir);
    let peer = client(&endpoint);
    let publisher = peer.declare_publisher(key("/cmd_vel", Twist::TYPE_NAME)).wait().unwrap();
    let twist = Twist { linear: Vector3 { x: 0.25, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: 0.3 } }.to_cdr();
    while child.try_wait().unwrap().is_none() {
        publisher.put(twist.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    v
}

#[test]
fn a_twist_drives_the_loop_only_with_ros2_teleop() {
    let on = teleop_run(true);
    let steps = on["loop"]["steps"].as_u64().unwrap();
    let teleop_steps = on["loop"]["teleop_steps"].as_u64().unwrap();
    // the peer connects within the first seconds; from then on every step follows it
    assert!(teleop_steps > steps / 4 && teleop_steps <= steps, "{teleop_steps} of {steps} steps teleoperated");
    let off = teleop_run(false);
    assert_eq!(off["loop"]["teleop_steps"], 0, "{}", off["loop"]);
}

#[test]
fn teleop_on_an_endpoint_reachable_from_outside_is_refused() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tcp/0.0.0.0:{port}");
    let out = sheepdog().args(["sim", "--duration", "1", "--perception-range", "0", "--ros2", &endpoint, "--ros2-teleop"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("teleoperation refused") && stderr.contains(&endpoint), "{stderr}");
    // a loopback endpoint is fine, and teleop needs --ros2
    let usage = sheepdog().args(["sim", "--ros2-teleop"]).output().unwrap();
    assert_eq!(usage.status.code(), Some(2), "{}", String::from_utf8_lossy(&usage.stderr));
}

/// `benches/peers/ros2_peer.py` against a running `sim --ros2`: an independent
/// ROS 2 side (the Zenoh Python API for the wire, rosbags for CDR and RIHS01
/// hashes) that shares no code with ours. Returns the peer's JSON.
fn python_peer(endpoint: &str, seconds: f64, twist: Option<&str>, dir: &std::path::Path) -> (std::process::Child, std::path::PathBuf) {
    let out = dir.join("peer.json");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/peers/ros2_peer.py");
    let mut cmd = Command::new("python3");
    cmd.arg(script).arg(endpoint).arg("--seconds").arg(seconds.to_string()).arg("--out").arg(&out);
    if let Some(t) = twist {
        cmd.args(["--twist", t]);
    }
    (cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("python3 runs"), out)
}

fn peer_report(child: std::process::Child, out: &std::path::Path) -> serde_json::Value {
    let done = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&done.stdout);
    assert!(
        done.status.success(),
        "the Python ROS 2 peer failed (scripts/install-deps.sh installs eclipse-zenoh and rosbags): {stdout}{}",
        String::from_utf8_lossy(&done.stderr)
    );
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

#[test]
fn an_independent_ros2_peer_reads_the_graph_clouds_and_detections() {
    let dir = temp("python-peer");
    let endpoint = free_endpoint();
    let (child, mcap, social) = spawn_recorded_sim(&endpoint, &dir);
    let (peer, peer_out) = python_peer(&endpoint, 7.0, None, &dir);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report = peer_report(peer, &peer_out);
    assert_eq!(report["decode_errors"], serde_json::json!([]), "rosbags could not decode some samples");

    // the graph: the node and its publishers, every hash equal to rosbags' own
    let tokens = report["tokens"].as_array().unwrap();
    let topics: Vec<&str> = tokens.iter().filter(|t| t["kind"] == "MP").filter_map(|t| t["topic"].as_str()).collect();
    for want in ["/lidar/points", "/tf", "/tf_static"] {
        assert!(topics.contains(&want), "no publisher token for {want}: {topics:?}");
    }
    assert!(topics.iter().any(|t| t.starts_with("/camera/") && t.ends_with("/detections")), "{topics:?}");
    assert!(tokens.iter().any(|t| t["kind"] == "NN" && t["node"] == "sheepdog"), "no node token: {tokens:?}");
    assert_eq!(report["hash_mismatches"], serde_json::json!([]), "RIHS01 hashes that rosbags computes otherwise");

    // every decoded cloud is the recording's cloud of the same stamp, point for point
    let recorded = recorded_clouds(&mcap);
    let clouds = report["clouds"].as_array().unwrap();
    assert!(clouds.len() >= 20, "{} clouds decoded of {} recorded", clouds.len(), recorded.len());
    for c in clouds {
        let stamp = (c["stamp"][0].as_u64().unwrap() as u32, c["stamp"][1].as_u64().unwrap() as u32);
        let r = &recorded[&stamp];
        assert_eq!((c["frame_id"].as_str().unwrap(), c["points"].as_u64().unwrap() as usize), ("lidar", r.data.len() / 14));
        assert_eq!(c["is_bigendian"], false);
        let names: Vec<&str> = c["fields"].as_array().unwrap().iter().map(|f| f[0].as_str().unwrap()).collect();
        assert_eq!(names, ["x", "y", "z", "intensity", "ring"]);
        for s in c["samples"].as_array().unwrap() {
            let i = s["index"].as_u64().unwrap() as usize;
            let b = &r.data[14 * i..14 * i + 14];
            // the f32 values, exact: Python prints the widened float, serde_json
            // parses it back to within an ulp of f64, far inside one of f32
            let theirs: Vec<f32> = s["xyz"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
            let ours: Vec<f32> = (0..3).map(|k| f32::from_le_bytes(b[4 * k..4 * k + 4].try_into().unwrap())).collect();
            assert_eq!(theirs, ours, "point {i} at {stamp:?}");
            assert_eq!((s["intensity"].as_f64().unwrap(), s["ring"].as_u64().unwrap()), (b[12] as f64, b[13] as u64));
        }
    }

    // the detections are the social lines' boxes, ids and scores
    let lines = social_lines(&social);
    let arrays = report["detections"].as_array().unwrap();
    assert!(arrays.len() >= 40, "{} detection arrays", arrays.len());
    let mut boxes = 0;
    for d in arrays {
        let camera = d["camera"].as_str().unwrap();
        assert_eq!(d["frame_id"].as_str().unwrap(), format!("camera_{camera}"));
        let t = d["stamp"][0].as_f64().unwrap() + d["stamp"][1].as_f64().unwrap() * 1e-9;
        let people = boxed_people(&lines, camera, t);
        let dets = d["detections"].as_array().unwrap();
        assert_eq!(dets.len(), people.len(), "{camera} at {t}");
        for (det, p) in dets.iter().zip(&people) {
            let b = xyxy(p);
            assert_eq!(det["id"].as_str().unwrap(), p["id"].to_string());
            assert!((det["center"][0].as_f64().unwrap() - (b[0] + b[2]) / 2.0).abs() < 1e-9 && (det["size"][1].as_f64().unwrap() - (b[3] - b[1])).abs() < 1e-9);
            assert_eq!((det["class_id"].as_str().unwrap(), det["score"].as_f64().unwrap()), ("person", p["score"].as_f64().unwrap()));
            boxes += 1;
        }
    }
    assert!(boxes > 0, "no box in {} detection arrays", arrays.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_twist_serialised_by_rosbags_drives_the_loop_with_ros2_teleop() {
    let dir = temp("python-teleop");
    let endpoint = free_endpoint();
    let report = dir.join("sim.json");
    let child = spawn_sim(&teleop_args(&endpoint, &report, true), &dir);
    let (peer, peer_out) = python_peer(&endpoint, 6.0, Some("0.25,0.3"), &dir);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sent = peer_report(peer, &peer_out)["twists_sent"].as_u64().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let (steps, teleop) = (v["loop"]["steps"].as_u64().unwrap(), v["loop"]["teleop_steps"].as_u64().unwrap());
    assert!(sent > 20 && teleop > steps / 4 && teleop <= steps, "{teleop} of {steps} steps teleoperated, {sent} twists sent");
    std::fs::remove_dir_all(&dir).ok();
}
