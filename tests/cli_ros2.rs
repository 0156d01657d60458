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

#[test]
fn sim_ros2_publishes_the_recordings_clouds_and_the_social_boxes() {
    let dir = temp("topics");
    let endpoint = free_endpoint();
    let (mcap, social, png) = (dir.join("run.mcap"), dir.join("social.jsonl"), dir.join("sim.png"));
    let child = sheepdog()
        .args(["sim", "--seed", "3", "--duration", "6", "--pedestrians", "30", "--cloud-voxel", "0", "--ros2", &endpoint, "--record"])
        .arg(&mcap)
        .arg("--social")
        .arg(&social)
        .arg("--png")
        .arg(&png)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let peer = client(&endpoint);
    let (_a, clouds) = collect(&peer, &key("/lidar/points", PointCloud2::TYPE_NAME));
    let det_key = key("/camera/*/detections", Detection2DArray::TYPE_NAME);
    let (_b, detections) = collect(&peer, &det_key);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("ROS 2: node /sheepdog on {endpoint}")), "{stderr}");

    // the recording's clouds by stamp (every return, exact: --cloud-voxel 0)
    let rec = McapFile::read(&mcap).unwrap();
    let recorded: BTreeMap<(u32, u32), messages::PointCloud> = rec
        .topic("/lidar/points")
        .map(|m| {
            let pc = messages::PointCloud::decode(&m.data[..]).unwrap();
            let ts = pc.timestamp.unwrap();
            ((ts.sec(), ts.nsec()), pc)
        })
        .collect();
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
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&social).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let detections = detections.lock().unwrap();
    assert!(detections.len() >= 40, "{} detection arrays", detections.len());
    let mut boxes = 0;
    for peer::Received { key, payload, .. } in detections.iter() {
        let d = Detection2DArray::from_cdr(payload).unwrap();
        let camera = key.split('/').nth(2).unwrap();
        assert_eq!(d.header.frame_id, format!("camera_{camera}"));
        let t = d.header.stamp.as_secs();
        let line = lines.iter().find(|l| (l["t_s"].as_f64().unwrap() - t).abs() < 1e-6).unwrap_or_else(|| panic!("no social line at {t}"));
        let people: Vec<&serde_json::Value> = line["people"].as_array().unwrap().iter().filter(|p| p["camera"] == camera && !p["box_xyxy"].is_null()).collect();
        assert_eq!(d.detections.len(), people.len(), "{camera} at {t}");
        for (det, p) in d.detections.iter().zip(&people) {
            let b: Vec<f64> = p["box_xyxy"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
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

fn teleop_run(teleop: bool) -> serde_json::Value {
    let dir = temp(if teleop { "teleop-on" } else { "teleop-off" });
    let endpoint = free_endpoint();
    let report = dir.join("sim.json");
    let mut cmd = sheepdog();
    cmd.args(["sim", "--seed", "2", "--duration", "5", "--perception-range", "0", "--ros2", &endpoint, "--out"]).arg(&report).arg("--png").arg(dir.join("sim.png"));
    if teleop {
        cmd.arg("--ros2-teleop");
    }
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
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
