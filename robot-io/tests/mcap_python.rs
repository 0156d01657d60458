//! The official MCAP reader (Python `mcap` package) on our recordings: a
//! finished one reads whole with CRCs validated, and one cut as a SIGKILL
//! cuts it reads up to its last complete chunk with the stream reader.
//! Runs only where `python3 -c "import mcap"` works (say so otherwise);
//! where it runs it asserts.

use std::path::Path;
use std::process::Command;

use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::mcap::{recover, McapFile};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};

const SCRIPT: &str = r#"
import sys
from mcap.reader import make_reader, NonSeekingReader
path, mode = sys.argv[1], sys.argv[2]
n = 0
with open(path, "rb") as f:
    if mode == "seeking":
        r = make_reader(f, validate_crcs=True)
        s = r.get_summary()
        for _ in r.iter_messages():
            n += 1
        print(n, s.statistics.message_count, len(s.chunk_indexes))
    else:
        try:
            for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                n += 1
        except Exception as e:
            print("stopped:", type(e).__name__, file=sys.stderr)
        print(n)
"#;

/// Whether the official reader is there; in CI (which installs it through
/// `scripts/install-deps.sh`) its absence is a failure, not a skip.
fn python_mcap() -> bool {
    let there = Command::new("python3").args(["-c", "import mcap, zstandard"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(there || std::env::var_os("CI").is_none(), "CI: python3 with mcap and zstandard must be installed (scripts/install-deps.sh)");
    there
}

fn py(path: &Path, mode: &str) -> Vec<u64> {
    let out = Command::new("python3").args(["-c", SCRIPT]).arg(path).arg(mode).output().unwrap();
    assert!(out.status.success(), "python mcap reader failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).split_whitespace().map(|w| w.parse().unwrap()).collect()
}

fn record(path: &Path, duration_s: f64) {
    let scn = Scenario { seed: 5, duration_s, crowd: CrowdConfig { count: 8, ..Default::default() }, ..Default::default() };
    let mut rec = RunRecorder::create(Some(path), None, 10).unwrap();
    sheepdog_robot_io::testing::record_walk(&scn, &mut rec, |_| {}).unwrap();
    rec.finish().unwrap();
}

#[test]
fn the_official_python_reader_reads_finished_and_killed_recordings() {
    if !python_mcap() {
        eprintln!("SKIPPED: python3 with the `mcap` and `zstandard` packages is not installed (pip install mcap zstandard)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    record(&path, 4.5);
    let ours = McapFile::read(&path).unwrap();
    assert!(ours.finished && ours.damaged.is_empty());
    let total = ours.messages.len() as u64;
    let got = py(&path, "seeking");
    assert_eq!(got[0], total, "messages read by the official reader");
    assert_eq!(got[1], total, "statistics message count");
    assert!(got[2] >= 4, "4.5 s in 1 s chunks: {} chunks", got[2]);
    // cut in the middle of the file, as a SIGKILL leaves it
    let bytes = std::fs::read(&path).unwrap();
    for frac in [0.37, 0.61, 0.93] {
        let cut = dir.join(format!("cut-{frac}.mcap"));
        std::fs::write(&cut, &bytes[..(bytes.len() as f64 * frac) as usize]).unwrap();
        let ours = McapFile::read(&cut).unwrap();
        assert!(!ours.messages.is_empty());
        assert_eq!(py(&cut, "stream"), vec![ours.messages.len() as u64], "cut at {frac}");
        // the official seeking reader needs the summary: a recovered copy has it
        let fixed = dir.join(format!("recovered-{frac}.mcap"));
        let rec = recover(&cut, &fixed).unwrap();
        assert_eq!(rec.messages, ours.messages.len() as u64);
        let n = ours.messages.len() as u64;
        assert_eq!(py(&fixed, "seeking")[..2], [n, n], "recovered copy of the cut at {frac}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

const WRITER: &str = r#"
import sys
from mcap.writer import Writer, CompressionType
comp = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}[sys.argv[2]]
with open(sys.argv[1], "wb") as f:
    w = Writer(f, chunk_size=4096, compression=comp)
    w.start(profile="", library="python-test")
    s = w.register_schema(name="foxglove.Log", encoding="jsonschema", data=b"{}")
    c = w.register_channel(topic="/log", message_encoding="json", schema_id=s)
    for i in range(2000):
        w.add_message(channel_id=c, log_time=i * 1000, publish_time=i * 1000, sequence=i, data=('{"i":%d}' % i).encode())
    w.finish()
"#;

#[test]
fn files_of_the_official_python_writer_read_whole() {
    if !python_mcap() {
        eprintln!("SKIPPED: python3 with the `mcap` and `zstandard` packages is not installed (pip install mcap zstandard lz4)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-pyw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for comp in ["lz4", "zstd", "none"] {
        let path = dir.join(format!("{comp}.mcap"));
        let out = Command::new("python3").args(["-c", WRITER]).arg(&path).arg(comp).output().unwrap();
        assert!(out.status.success(), "python mcap writer ({comp}): {}", String::from_utf8_lossy(&out.stderr));
        let f = McapFile::read(&path).unwrap();
        assert!(f.finished && f.damaged.is_empty(), "{comp}: {:?}", f.damaged);
        let logs: Vec<_> = f.topic("/log").collect();
        assert_eq!(logs.len(), 2000, "{comp}");
        assert_eq!(logs[1234].data, br#"{"i":1234}"#.to_vec());
        assert_eq!((logs[1234].sequence, logs[1234].log_time_ns), (1234, 1_234_000));
        assert_eq!(f.schemas.values().next().map(|s| s.name.as_str()), Some("foxglove.Log"));
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Reads every message with the official reader and decodes it with its
/// schema: protobuf through `mcap_protobuf`'s decoder (the descriptors in
/// the file, no `.proto` files), JSON with `json`. Prints one JSON object:
/// messages per topic, schema names, and values picked from the payloads.
const DECODE: &str = r#"
import sys, json
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
out = {"topics": {}, "schemas": {}, "undecoded": 0, "cloud_points": [], "scene_ids": [], "edge_texts": [], "tf_children": [], "jpeg": 0, "logs": [], "grid": None, "social_people": 0}
with open(sys.argv[1], "rb") as f:
    r = make_reader(f, validate_crcs=True)
    factory = DecoderFactory()
    for schema, channel, message in r.iter_messages():
        t = channel.topic
        out["topics"][t] = out["topics"].get(t, 0) + 1
        if schema is not None:
            out["schemas"][t] = schema.name
        # decode every payload against its schema
        if channel.message_encoding == "protobuf":
            m = factory.decoder_for(channel.message_encoding, schema)(message.data)
            if schema.name == "foxglove.PointCloud":
                assert len(m.data) % m.point_stride == 0
                out["cloud_points"].append(len(m.data) // m.point_stride)
            elif schema.name == "foxglove.SceneUpdate":
                out["scene_ids"].append(sorted(e.id for e in m.entities))
                for e in m.entities:
                    if e.id.startswith("edge/"):
                        out["edge_texts"].extend(tx.text for tx in e.texts)
            elif schema.name == "foxglove.FrameTransforms":
                out["tf_children"].extend(tf.child_frame_id for tf in m.transforms)
            elif schema.name == "foxglove.CompressedImage":
                assert m.format == "jpeg" and m.data[:2] == b"\xff\xd8", m.format
                out["jpeg"] += 1
            elif schema.name == "foxglove.Log":
                out["logs"].append([m.name, m.message])
            elif schema.name == "foxglove.Grid":
                out["grid"] = [m.column_count, len(m.data), m.cell_size.x]
        elif channel.message_encoding == "json":
            v = json.loads(message.data)
            if t == "/perception/social":
                out["social_people"] += len(v["people"])
        else:
            out["undecoded"] += 1
print(json.dumps(out))
"#;

fn python_protobuf() -> bool {
    let there = Command::new("python3").args(["-c", "import mcap, zstandard, mcap_protobuf.decoder"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(there || std::env::var_os("CI").is_none(), "CI: python3 with mcap-protobuf-support must be installed (scripts/install-deps.sh)");
    there
}

#[test]
fn the_official_reader_decodes_every_foxglove_message_against_its_schema() {
    use sheepdog_robot_io::capture::{RecordOptions, RunRecorder};
    use sheepdog_robot_io::mcap::{CrowdRecord, DistanceLevel, EdgeRecord, PersonRecord, SocialFrame};
    if !python_protobuf() {
        eprintln!("SKIPPED: python3 with `mcap`, `zstandard` and `mcap-protobuf-support` is not installed (scripts/install-deps.sh)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-proto-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let scn = Scenario { seed: 5, duration_s: 2.0, crowd: CrowdConfig { count: 8, ..Default::default() }, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    // every return kept, so the official reader's point counts are the sweeps'
    let opts = RecordOptions { cloud: sheepdog_robot_io::mcap::fox::CloudOptions::full(), ..Default::default() };
    let mut rec = RunRecorder::with_options(Some(&path), None, opts).unwrap();
    rec.set_rig(sheepdog_robot_io::types::robot_from_lidar(), sim.cameras());
    let names: Vec<String> = sim.cameras().iter().map(|c| c.name.clone()).collect();
    let (mut sweeps, mut frames, mut cycles) = (Vec::new(), 0u64, 0u64);
    for _ in 0..(scn.duration_s / scn.step_s).round() as u64 {
        let cmd = VelocityCommand { stamp: sim.truth().time_s, forward: 0.2, mode: RobotMode::Walk, ..Default::default() };
        let obs = sim.step(scn.step_s, &cmd).unwrap();
        let peds: Vec<[f64; 2]> = sim.truth().pedestrians.iter().filter(|p| p.active).map(|p| p.pos).collect();
        rec.observe(&obs, Some((sim.truth().pose_world, &peds)));
        rec.estimate(obs.time_s, &sim.truth().pose_world);
        sweeps.extend(obs.sweeps.iter().map(|s| s.points.len() as u64));
        frames += obs.frames.len() as u64;
        if !obs.sweeps.is_empty() {
            // a social result with two people 1.2 m apart (a danger edge) and their crowd
            let p = |id: u64, x: f64| PersonRecord { id, world_xy: [x, 1.0], velocity_xy: [0.5, 0.0], box_xyxy: Some([10.0, 20.0, 50.0, 120.0]), camera: Some("front".into()), score: Some(0.9), confirmed: true };
            let frame = SocialFrame {
                t_s: obs.time_s,
                robot_xy_yaw: [0.0, 0.0, 0.0],
                people: vec![p(1, 0.0), p(2, 1.2)],
                edges: vec![EdgeRecord { a: 1, b: 2, distance_m: 1.2, level: DistanceLevel::Danger }],
                crowds: vec![CrowdRecord { id: 7, members: vec![1, 2], centroid_xy: [0.6, 1.0], size: 2, hull_xy: vec![[0.0, 1.0], [1.2, 1.0]] }],
            };
            rec.social(&frame, &names);
            cycles += 1;
        }
    }
    rec.occupancy(0.0, &Default::default(), 0.5, 4, &[0, 100, 255, 0, 0, 0, 100, 100]);
    rec.mission_state(1.0, "patrol: waypoint 1 of 4");
    rec.mission_decision(1.5, "route: crowd 7 detected: 3 people at (4.0, 2.0) m");
    rec.finish().unwrap();
    let ours = McapFile::read(&path).unwrap();
    let out = Command::new("python3").args(["-c", DECODE]).arg(&path).output().unwrap();
    assert!(out.status.success(), "python decode failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let topics = v["topics"].as_object().unwrap();
    assert_eq!(topics.values().map(|n| n.as_u64().unwrap()).sum::<u64>(), ours.messages.len() as u64, "every message read");
    assert_eq!(v["undecoded"], 0, "no message without a decoder (raw packets are off by default)");
    // every sweep as a cloud, with every point
    let clouds: Vec<u64> = v["cloud_points"].as_array().unwrap().iter().map(|n| n.as_u64().unwrap()).collect();
    assert_eq!(clouds, sweeps);
    assert!(sweeps.len() >= 18, "{} sweeps in 2 s", sweeps.len());
    assert_eq!(v["jpeg"].as_u64(), Some(frames), "an image per camera frame");
    assert_eq!(v["schemas"]["/lidar/points"], "foxglove.PointCloud");
    assert_eq!(v["schemas"]["/perception/scene"], "foxglove.SceneUpdate");
    assert_eq!(v["schemas"]["/camera/front/detections"], "foxglove.ImageAnnotations");
    assert_eq!(v["schemas"]["/camera/back/calibration"], "foxglove.CameraCalibration");
    assert_eq!(v["schemas"]["/tf"], "foxglove.FrameTransforms");
    let scenes = v["scene_ids"].as_array().unwrap();
    assert_eq!(scenes.len() as u64, cycles);
    assert_eq!(scenes[0], serde_json::json!(["crowd/7", "edge/1-2", "person/1", "person/2"]));
    assert_eq!(v["edge_texts"][0], "1.2 m");
    let children: Vec<&str> = v["tf_children"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    for frame in ["robot", "lidar", "camera_front", "camera_left", "camera_back", "camera_right"] {
        assert!(children.contains(&frame), "{frame} in {children:?}");
    }
    assert!(children.iter().filter(|c| **c == "robot").count() >= 30, "world -> robot at 20 Hz");
    assert_eq!(v["grid"], serde_json::json!([4, 8, 0.5]));
    assert_eq!(v["logs"], serde_json::json!([["mission", "patrol: waypoint 1 of 4"], ["mission.decision", "route: crowd 7 detected: 3 people at (4.0, 2.0) m"]]));
    assert_eq!(v["social_people"].as_u64(), Some(2 * cycles));
    std::fs::remove_dir_all(&dir).ok();
}
