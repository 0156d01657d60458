//! MCAP: container bytes per the spec, round trip, malformed files, and a
//! simulated run recorded then replayed through the RS-16 driver.

use std::path::Path;

use sheepdog_robot_io::mcap::*;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::sim::{Scenario, Sim, SimReport};
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
use sheepdog_robot_io::types::LidarSweep;

#[test]
fn base64_matches_rfc4648_vectors() {
    for (i, o) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE="), ("foobar", "Zm9vYmFy")] {
        assert_eq!(base64(i.as_bytes()), o);
    }
}

#[test]
fn writer_produces_spec_records_and_reader_reads_them() {
    let mut w = McapWriter::new(Vec::new()).unwrap();
    let s = w.add_schema("foxglove.Log", "jsonschema", b"{}").unwrap();
    let c = w.add_channel(s, "/log", "json").unwrap();
    let raw = w.add_channel(0, "/lidar/msop", RAW_ENCODING).unwrap();
    w.write_message(c, 1_000, br#"{"message":"hi"}"#).unwrap();
    w.write_message(raw, 2_000, &[1, 2, 3]).unwrap();
    w.write_message(c, 3_000, br#"{"message":"again"}"#).unwrap();
    let b = w.finish().unwrap();
    assert_eq!(&b[..8], &[0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n']);
    assert_eq!(&b[b.len() - 8..], &MAGIC);
    // first record: Header, opcode 1, u64 length, profile "" + library string
    assert_eq!(b[8], 0x01);
    let len = u64::from_le_bytes(b[9..17].try_into().unwrap());
    assert_eq!(len as usize, 4 + 4 + "sheepdog-robot-io".len());
    // footer: opcode 2, length 20, before the closing magic
    let f = b.len() - 8 - 29;
    assert_eq!(b[f], 0x02);
    assert_eq!(u64::from_le_bytes(b[f + 1..f + 9].try_into().unwrap()), 20);
    let file = McapFile::parse(&b, Path::new("mem.mcap")).unwrap();
    assert_eq!(file.schemas[&s].name, "foxglove.Log");
    assert_eq!(file.channels[&raw].topic, "/lidar/msop");
    assert_eq!(file.messages.len(), 3);
    let logs: Vec<_> = file.topic("/log").collect();
    assert_eq!(logs.len(), 2);
    assert_eq!((logs[1].sequence, logs[1].log_time_ns), (1, 3_000));
    assert_eq!(file.topic("/lidar/msop").next().unwrap().data, vec![1, 2, 3]);
    assert_eq!(file.bad_records, 0);
}

#[test]
fn malformed_files_are_errors_or_counted() {
    assert!(McapFile::parse(b"not an mcap", Path::new("x.mcap")).unwrap_err().to_string().contains("x.mcap"));
    let mut w = McapWriter::new(Vec::new()).unwrap();
    let c = w.add_channel(0, "/a", RAW_ENCODING).unwrap();
    w.write_message(c, 1, &[9; 100]).unwrap();
    let mut b = w.finish().unwrap();
    // cut inside the message: the channel survives, the message is dropped
    b.truncate(b.len() - 8 - 29 - 13 - 50);
    let f = McapFile::parse(&b, Path::new("cut.mcap")).unwrap();
    assert_eq!(f.channels.len(), 1);
    assert_eq!(f.messages.len(), 0);
    assert_eq!(f.bad_records, 1);
}

/// Walks the simulated robot slowly forward for the scenario's duration,
/// recording every step.
fn drive(scn: &Scenario, rec: &mut RunRecorder, mut each: impl FnMut(&sheepdog_robot_io::robot::Observations)) -> SimReport {
    let mut sim = Sim::new(scn).unwrap();
    sim.keep_packets(rec.wants_packets());
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    for _ in 0..steps {
        let cmd = VelocityCommand { stamp: sim.truth().time_s, forward: 0.2, mode: RobotMode::Walk, ..Default::default() };
        let obs = sim.step(scn.step_s, &cmd).unwrap();
        let peds: Vec<[f64; 2]> = sim.truth().pedestrians.iter().filter(|p| p.active).map(|p| p.pos).collect();
        rec.observe(&obs, Some((sim.truth().pose_world, &peds)));
        each(&obs);
    }
    sim.report(1.0)
}

#[test]
fn a_recorded_run_replays_to_the_same_sweeps() {
    let scn = Scenario { seed: 3, duration_s: 2.5, crowd: CrowdConfig { count: 10, ..Default::default() }, ..Default::default() };
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let mut rec = RunRecorder::create(Some(&path), None, 1).unwrap();
    let mut live: Vec<LidarSweep> = Vec::new();
    let report = drive(&scn, &mut rec, |obs| live.extend(obs.sweeps.iter().cloned()));
    rec.finish().unwrap();
    let file = McapFile::read(&path).unwrap();
    let topics: Vec<&str> = file.channels.values().map(|c| c.topic.as_str()).collect();
    for t in [TOPIC_MSOP, TOPIC_DIFOP, TOPIC_POINTS, TOPIC_POSE, TOPIC_STATE, "/camera/front/boxes"] {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }
    assert_eq!(file.schemas.values().filter(|s| s.name == "foxglove.PointCloud").count(), 1);
    let rep = replay_lidar(&file);
    assert_eq!(rep.dropped, 0);
    assert_eq!(rep.packets, report.lidar_packets + file.topic(TOPIC_DIFOP).count() as u64);
    assert_eq!(rep.recorded_clouds, report.lidar_sweeps);
    assert_eq!(rep.sweeps.len(), live.len());
    for (a, b) in rep.sweeps.iter().zip(&live) {
        assert_eq!(a, b, "replayed sweep differs");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulated_capture_decodes_from_pcap_and_converts_to_mcap() {
    use sheepdog_robot_io::capture::{decode_pcap, pcap_to_mcap};
    let dir = std::env::temp_dir().join(format!("sheepdog-cap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pcap = dir.join("run.pcap");
    let scn = Scenario { seed: 4, duration_s: 1.55, crowd: CrowdConfig { count: 5, ..Default::default() }, ..Default::default() };
    let mut rec = RunRecorder::create(None, Some(&pcap), 10).unwrap();
    let report = drive(&scn, &mut rec, |_| {});
    rec.finish().unwrap();
    let mut sizes = Vec::new();
    let stats = decode_pcap(&pcap, |s| sizes.push(s.points.len())).unwrap();
    // 1.55 s: 15 complete sweeps live; the pcap also yields the partial last one
    assert_eq!(report.lidar_sweeps, 15);
    assert_eq!(sizes.len(), 16);
    assert_eq!(stats.msop, report.lidar_packets);
    assert_eq!(stats.difop, 2);
    assert!(stats.dropped.is_empty(), "{:?}", stats.dropped);
    let mcap = dir.join("conv.mcap");
    let st2 = pcap_to_mcap(&pcap, &mcap).unwrap();
    assert_eq!(st2.sweeps, 16);
    let rep = replay_lidar(&McapFile::read(&mcap).unwrap());
    let replay_sizes: Vec<usize> = rep.sweeps.iter().map(|s| s.points.len()).collect();
    assert_eq!(replay_sizes, sizes[..15].to_vec());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn records_live_udp_traffic() {
    use sheepdog_robot_io::capture::record_udp;
    use sheepdog_robot_io::rs16::{DifopPacket, MsopEncoder, CHANNELS};
    // free ports: bind ephemeral, note, release
    let (pm, pd) = {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        (a.local_addr().unwrap().port(), b.local_addr().unwrap().port())
    };
    let dir = std::env::temp_dir().join(format!("sheepdog-udp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("live.mcap");
    let out2 = out.clone();
    let rec = std::thread::spawn(move || record_udp(pm, pd, std::time::Duration::from_millis(800), &out2));
    std::thread::sleep(std::time::Duration::from_millis(200));
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.send_to(&DifopPacket::default().to_bytes(), ("127.0.0.1", pd)).unwrap();
    let mut enc = MsopEncoder::default();
    let mut sent = 0;
    for i in 0..(1800 + 240) {
        if let Some(p) = enc.push_firing(i as f64 * 55.5e-6, ((i % 1800) * 20) as u16, &[Some((6.0, 50)); CHANNELS]) {
            tx.send_to(&p, ("127.0.0.1", pm)).unwrap();
            sent += 1;
            if sent % 10 == 0 {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
        }
    }
    let stats = rec.join().unwrap().unwrap();
    assert_eq!(stats.difop, 1);
    assert_eq!(stats.msop, sent, "loopback delivers every packet");
    assert_eq!(stats.sweeps, 2, "one full sweep and the partial one after the crossing");
    let file = McapFile::read(&out).unwrap();
    assert_eq!(file.topic(TOPIC_MSOP).count() as u64, sent);
    std::fs::remove_dir_all(&dir).ok();
}
