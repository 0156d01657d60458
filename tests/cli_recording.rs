//! `sheepdog sim --record --social` through the command line: a recording
//! with Foxglove's protobuf schemas (every sweep a point cloud, the social
//! scene per perception cycle, frame transforms, images and boxes, the
//! mission as log lines) into folders that did not exist, the social result
//! as JSON lines that agree with the recording, and `--social -` piped into
//! a reader that stops early ending quietly.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use sheepdog_robot_io::mcap::fox::{messages, Decode};
use sheepdog_robot_io::mcap::McapFile;

fn sheepdog() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    c.env("SHEEPDOG_BACKEND", "cpu");
    c
}

#[test]
fn a_simulated_run_records_foxglove_messages_and_the_social_result() {
    let dir = std::env::temp_dir().join(format!("sheepdog-cli-rec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mcap, social) = (
        dir.join("new/deeper/run.mcap"),
        dir.join("other/social.jsonl"),
    );
    let out = sheepdog()
        .args([
            "sim",
            "--seed",
            "3",
            "--duration",
            "4",
            "--pedestrians",
            "30",
            "--record",
        ])
        .arg(&mcap)
        .arg("--social")
        .arg(&social)
        .arg("--png")
        .arg(dir.join("pictures/sim.png"))
        .output()
        .expect("run sheepdog sim");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let file = McapFile::read(&mcap).expect("the recording, its folders created");
    assert!(file.finished && file.damaged.is_empty());
    let schema_of = |topic: &str| {
        file.channels
            .values()
            .find(|c| c.topic == topic)
            .and_then(|c| file.schemas.get(&c.schema_id))
            .map(|s| (s.name.clone(), s.encoding.clone()))
    };
    assert_eq!(
        schema_of("/lidar/points"),
        Some(("foxglove.PointCloud".into(), "protobuf".into()))
    );
    assert_eq!(
        schema_of("/perception/scene"),
        Some(("foxglove.SceneUpdate".into(), "protobuf".into()))
    );
    assert_eq!(
        schema_of("/camera/front/image"),
        Some(("foxglove.CompressedImage".into(), "protobuf".into()))
    );
    assert_eq!(
        schema_of("/tf"),
        Some(("foxglove.FrameTransforms".into(), "protobuf".into()))
    );
    // every sweep a cloud (10 Hz), raw packets off by default
    let clouds: Vec<messages::PointCloud> = file
        .topic("/lidar/points")
        .map(|m| messages::PointCloud::decode(&m.data[..]).unwrap())
        .collect();
    assert!(
        (38..=40).contains(&clouds.len()),
        "{} clouds in 4 s",
        clouds.len()
    );
    assert!(clouds
        .iter()
        .all(|c| c.frame_id == "lidar" && c.point_stride == 14 && c.data.len() > 14 * 1000));
    assert_eq!(file.topic("/lidar/msop").count(), 0);
    // the social JSON lines: one per cycle, as in the recording
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&social)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let recorded: Vec<serde_json::Value> = file
        .topic("/perception/social")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert_eq!(lines, recorded);
    assert_eq!(lines.len(), file.topic("/perception/scene").count());
    assert!(lines.len() >= 30, "{} cycles", lines.len());
    let mut people_seen = 0;
    for (l, m) in lines.iter().zip(file.topic("/perception/scene")) {
        let scene = messages::SceneUpdate::decode(&m.data[..]).unwrap();
        let people = l["people"].as_array().unwrap();
        people_seen += people.len();
        // a cylinder entity per person, an entity per edge and per crowd
        let n = |prefix: &str| {
            scene
                .entities
                .iter()
                .filter(|e| e.id.starts_with(prefix))
                .count()
        };
        assert_eq!(n("person/"), people.len());
        assert_eq!(n("edge/"), l["edges"].as_array().unwrap().len());
        assert_eq!(n("crowd/"), l["crowds"].as_array().unwrap().len());
        for e in l["edges"].as_array().unwrap() {
            let at = |id: &serde_json::Value| {
                people
                    .iter()
                    .find(|p| p["id"] == *id)
                    .map(|p| {
                        (
                            p["world_xy"][0].as_f64().unwrap(),
                            p["world_xy"][1].as_f64().unwrap(),
                        )
                    })
                    .unwrap()
            };
            let (a, b) = (at(&e["a"]), at(&e["b"]));
            assert!(
                (e["distance_m"].as_f64().unwrap() - (a.0 - b.0).hypot(a.1 - b.1)).abs() < 0.02,
                "{e}"
            );
        }
    }
    assert!(people_seen > 0, "the perception saw people");
    // world -> robot -> lidar / cameras
    let mut children = std::collections::BTreeSet::new();
    for m in file.topic("/tf") {
        for t in messages::FrameTransforms::decode(&m.data[..])
            .unwrap()
            .transforms
        {
            children.insert((t.parent_frame_id, t.child_frame_id));
        }
    }
    for (p, c) in [
        ("world", "robot"),
        ("robot", "lidar"),
        ("robot", "camera_front"),
        ("robot", "camera_back"),
    ] {
        assert!(
            children.contains(&(p.to_string(), c.to_string())),
            "{p} -> {c} in {children:?}"
        );
    }
    let logs: Vec<messages::Log> = file
        .topic("/log")
        .map(|m| messages::Log::decode(&m.data[..]).unwrap())
        .collect();
    assert!(
        logs.iter()
            .any(|l| l.name == "mission" && l.message.starts_with("patrol")),
        "{logs:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn social_lines_on_stdout_end_quietly_when_the_reader_stops() {
    let mut child = sheepdog()
        .args([
            "sim",
            "--seed",
            "3",
            "--duration",
            "8",
            "--pedestrians",
            "80",
            "--social",
            "-",
            "--png",
        ])
        .arg(std::env::temp_dir().join(format!("sheepdog-pipe-{}.png", std::process::id())))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // the reader is gone now, as after `| head -1`
    let v: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert!(
        v["people"].is_array() && v["edges"].is_array() && v["crowds"].is_array(),
        "{first}"
    );
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_ne!(out.status.code(), Some(101), "{stderr}");
}

#[test]
fn thresholds_outside_their_range_are_usage_errors() {
    let out = sheepdog()
        .args(["detect", "--conf", "2", "x.jpg"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a number in (0, 1]"));
    let out = sheepdog()
        .args(["track", "--dir", ".", "--fps", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn mesa_says_nothing_about_the_runtime_dir_when_there_is_none() {
    // A service or a container often has no XDG_RUNTIME_DIR: Mesa's Vulkan
    // loader then complained twice on stderr before every GPU command.
    let png = std::env::temp_dir().join(format!("sheepdog-xdg-{}.png", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_sheepdog"))
        .env_remove("XDG_RUNTIME_DIR")
        .args(["sim", "--duration", "0.3", "--backend", "gpu", "--png"])
        .arg(&png)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("(backend gpu)"),
        "a GPU adapter was created: {stderr}"
    );
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let _ = std::fs::remove_file(&png);
}

#[test]
fn sim_live_serves_the_run_to_a_foxglove_client_on_loopback() {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::{connect, Message};
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let png = std::env::temp_dir().join(format!("sheepdog-live-{}.png", std::process::id()));
    let child = sheepdog()
        .args([
            "sim",
            "--seed",
            "3",
            "--duration",
            "6",
            "--live",
            &format!("127.0.0.1:{port}"),
            "--png",
        ])
        .arg(&png)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let mut ws = loop {
        match connect(req.clone()) {
            Ok((ws, _)) => break ws,
            Err(_) if t0.elapsed().as_secs() < 20 => {
                std::thread::sleep(std::time::Duration::from_millis(100))
            }
            Err(e) => panic!("no live view on port {port}: {e}"),
        }
    };
    // the run's channels are advertised as they start, with their Foxglove schemas
    let mut topics = std::collections::BTreeMap::new();
    while !(topics.contains_key("/lidar/points") && topics.contains_key("/perception/scene")) {
        assert!(t0.elapsed().as_secs() < 30, "advertised so far: {topics:?}");
        if let Ok(Message::Text(t)) = ws.read() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    topics.insert(
                        c["topic"].as_str().unwrap().to_string(),
                        c["schemaName"].as_str().unwrap().to_string(),
                    );
                }
            }
        }
    }
    assert_eq!(topics["/lidar/points"], "foxglove.PointCloud");
    assert_eq!(topics["/perception/scene"], "foxglove.SceneUpdate");
    drop(ws);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("ws://127.0.0.1:{port}")));
    let _ = std::fs::remove_file(&png);
}
