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

/// The official Python reader (CRCs validated, every message decoded
/// against its schema by `mcap-protobuf-support`) on the grids of a
/// recording: `[columns, cells, cell size, occupied cells]` per message.
const GRID_DECODE: &str = r#"
import sys, json
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
grids, n = [], 0
with open(sys.argv[1], "rb") as f:
    factory = DecoderFactory()
    for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
        n += 1
        if schema is not None and schema.name == "foxglove.Grid":
            m = factory.decoder_for(channel.message_encoding, schema)(message.data)
            grids.append([m.column_count, len(m.data), m.cell_size.x, sum(1 for b in m.data if b == 100)])
print(json.dumps({"messages": n, "grids": grids}))
"#;

#[test]
fn the_planning_map_is_recorded_as_a_foxglove_grid_when_it_changes() {
    use sheepdog_localization::{write_map_server, Cell, OccupancyGrid};
    let dir = std::env::temp_dir().join(format!("sheepdog-cli-grid-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The robot's map: the whole 100 m campus free, at 0.25 m (the
    // simulator's world is never read by the planner: what the sweeps
    // show it marks occupied as the run goes).
    let map = OccupancyGrid::new(0.25, [-50.0, -50.0], 400, 400, Cell::Free);
    let yaml = dir.join("map.yaml");
    write_map_server(&map, &yaml).unwrap();
    let mcap = dir.join("run.mcap");
    let out = sheepdog()
        .args(["sim", "--seed", "4", "--duration", "11", "--pedestrians", "5", "--perception-range", "0", "--planner", "lattice", "--planning-map"])
        .arg(&yaml)
        .arg("--record")
        .arg(&mcap)
        .arg("--png")
        .arg(dir.join("sim.png"))
        .output()
        .expect("run sheepdog sim");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let file = McapFile::read(&mcap).expect("the recording");
    let channel = file.channels.values().find(|c| c.topic == "/map/occupancy").expect("a /map/occupancy channel");
    assert_eq!(file.schemas.get(&channel.schema_id).map(|s| s.name.as_str()), Some("foxglove.Grid"));
    let grids: Vec<(f64, messages::Grid)> = file.topic("/map/occupancy").map(|m| (m.log_time_ns as f64 * 1e-9, messages::Grid::decode(&m.data[..]).unwrap())).collect();
    // Written at the start (the map is known) and when it changed, never
    // closer than 5 s: in 11 s, two or three copies.
    assert!((2..=3).contains(&grids.len()), "{} grids", grids.len());
    for w in grids.windows(2) {
        assert!(w[1].0 - w[0].0 >= 5.0 - 1e-6, "grids {:.2} s apart", w[1].0 - w[0].0);
    }
    let occupied = |g: &messages::Grid| g.data.iter().filter(|&&b| b == 100).count();
    let (_, first) = &grids[0];
    assert_eq!((first.column_count, first.row_stride, first.cell_stride), (400, 400, 1));
    assert_eq!(first.cell_size.as_ref().map(|c| (c.x, c.y)), Some((0.25, 0.25)));
    let origin = first.pose.as_ref().and_then(|p| p.position.as_ref()).map(|p| (p.x, p.y));
    assert_eq!(origin, Some((-50.0, -50.0)), "the grid's lower-left corner");
    assert_eq!(first.data.len(), 400 * 400);
    // The first copy is the map as read (all free) ...
    assert!(first.data.iter().all(|&b| b == 0), "{} cells not free in the map as read", first.data.iter().filter(|&&b| b != 0).count());
    // ... the last has the walls the sweeps saw marked occupied.
    let (_, last) = grids.last().unwrap();
    assert!(occupied(last) > 100, "{} occupied cells after 11 s of sweeps", occupied(last));
    // The official reader reads the file whole and decodes the same grids.
    let python = Command::new("python3").args(["-c", "import mcap, zstandard, mcap_protobuf.decoder"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(python || std::env::var_os("CI").is_none(), "CI: python3 with mcap and mcap-protobuf-support must be installed (scripts/install-deps.sh)");
    if python {
        let out = Command::new("python3").args(["-c", GRID_DECODE]).arg(&mcap).output().unwrap();
        assert!(out.status.success(), "python reader: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["messages"].as_u64(), Some(file.messages.len() as u64), "every message read");
        let want: Vec<serde_json::Value> = grids.iter().map(|(_, g)| serde_json::json!([400, 160000, 0.25, occupied(g)])).collect();
        assert_eq!(v["grids"], serde_json::Value::Array(want));
    } else {
        eprintln!("SKIPPED the Python half: python3 with `mcap`, `zstandard` and `mcap-protobuf-support` is not installed (scripts/install-deps.sh)");
    }
    std::fs::remove_dir_all(&dir).ok();
}
