//! MCAP: container bytes per the spec, round trip, malformed files, and a
//! simulated run recorded then replayed through the RS-16 driver.

use std::path::Path;

use sheepdog_robot_io::mcap::*;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::testing::record_walk;
use sheepdog_robot_io::sim::Scenario;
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
    // the next record is a chunk (opcode 6) holding schema, channels, messages
    assert_eq!(b[17 + len as usize], 0x06);
    // footer: opcode 2, length 20, before the closing magic
    let f = b.len() - 8 - 29;
    assert_eq!(b[f], 0x02);
    assert_eq!(u64::from_le_bytes(b[f + 1..f + 9].try_into().unwrap()), 20);
    let file = McapFile::parse(&b, Path::new("mem.mcap")).unwrap();
    assert!(file.finished);
    assert_eq!(file.schemas[&s].name, "foxglove.Log");
    assert_eq!(file.channels[&raw].topic, "/lidar/msop");
    assert_eq!(file.messages.len(), 3);
    let logs: Vec<_> = file.topic("/log").collect();
    assert_eq!(logs.len(), 2);
    assert_eq!((logs[1].sequence, logs[1].log_time_ns), (1, 3_000));
    assert_eq!(file.topic("/lidar/msop").next().unwrap().data, vec![1, 2, 3]);
    assert_eq!(file.bad_records, 0);
    // the mcap crate's own reader agrees, and the summary indexes the chunk
    let theirs: Vec<_> = mcap::MessageStream::new(&b).unwrap().map(|m| m.unwrap()).collect();
    assert_eq!(theirs.len(), 3);
    assert_eq!(theirs[1].channel.topic, "/lidar/msop");
    assert_eq!(&theirs[2].data[..], br#"{"message":"again"}"#);
    let summary = mcap::Summary::read(&b).unwrap().expect("summary");
    assert_eq!(summary.chunk_indexes.len(), 1);
    assert_eq!(summary.stats.as_ref().map(|s| s.message_count), Some(3));
    assert_eq!(summary.chunk_indexes[0].compression, "zstd");
}

#[test]
fn malformed_files_are_errors_or_counted() {
    assert!(McapFile::parse(b"not an mcap", Path::new("x.mcap")).unwrap_err().to_string().contains("x.mcap"));
    let mut w = McapWriter::new(Vec::new()).unwrap();
    let c = w.add_channel(0, "/a", RAW_ENCODING).unwrap();
    w.write_message(c, 1, &[9; 100]).unwrap();
    let mut b = w.finish().unwrap();
    let chunk = mcap::Summary::read(&b).unwrap().unwrap().chunk_indexes[0].clone();
    // cut inside the only chunk: nothing is readable, the cut is reported at the chunk
    b.truncate((chunk.chunk_start_offset + chunk.chunk_length / 2) as usize);
    let f = McapFile::parse(&b, Path::new("cut.mcap")).unwrap();
    assert!(!f.finished);
    assert_eq!(f.messages.len(), 0);
    assert_eq!(f.bad_records, 1);
    assert_eq!(f.damaged[0].offset, chunk.chunk_start_offset);
    assert!(f.damaged[0].what.contains("truncated"), "{:?}", f.damaged);
}

/// (channel, log time, data) of one message written.
type Sent = (u16, u64, Vec<u8>);

/// A synthetic recording: `n` messages on two channels, 10 ms apart, in
/// chunks of at most `limits`.
fn synthetic(n: u64, limits: ChunkLimits) -> (Vec<u8>, Vec<Sent>) {
    let mut w = McapWriter::with_limits(Vec::new(), Path::new("synthetic.mcap"), limits).unwrap();
    let s = w.add_schema("foxglove.Log", "jsonschema", b"{}").unwrap();
    let log = w.add_channel(s, TOPIC_LOG, "json").unwrap();
    let raw = w.add_channel(0, TOPIC_MSOP, RAW_ENCODING).unwrap();
    let mut sent = Vec::new();
    for i in 0..n {
        let (ch, data) = if i % 3 == 0 { (log, format!(r#"{{"message":"m{i}"}}"#).into_bytes()) } else { (raw, (0..200u64).map(|k| ((i * 7 + k * k) % 251) as u8).collect()) };
        w.write_message(ch, i * 10_000_000, &data).unwrap();
        sent.push((ch, i * 10_000_000, data));
    }
    (w.finish().unwrap(), sent)
}

/// (end offset, messages) of each chunk, from the summary the crate reads.
fn chunk_ends(b: &[u8]) -> Vec<(u64, usize)> {
    let summary = mcap::Summary::read(b).unwrap().expect("summary");
    summary
        .chunk_indexes
        .iter()
        .map(|ci| (ci.chunk_start_offset + ci.chunk_length, summary.stream_chunk(b, ci).unwrap().count()))
        .collect()
}

#[test]
fn chunks_close_on_time_and_size_and_round_trip() {
    // 10 ms apart, 1 s chunks: 100 messages per chunk
    let (b, sent) = synthetic(1000, ChunkLimits::default());
    let ends = chunk_ends(&b);
    assert_eq!(ends.len(), 10);
    assert!(ends.iter().all(|&(_, n)| n == 100), "{ends:?}");
    let f = McapFile::parse(&b, Path::new("rt.mcap")).unwrap();
    let got: Vec<Sent> = f.messages.iter().map(|m| (m.channel_id, m.log_time_ns, m.data.clone())).collect();
    assert_eq!(got, sent);
    assert!(f.damaged.is_empty());
    // size limit: ~231 bytes per raw message, 2 kB chunks close every ~9 messages
    let (b, _) = synthetic(300, ChunkLimits { bytes: 2000, span_ns: u64::MAX });
    let ends = chunk_ends(&b);
    assert!(ends.len() >= 20 && ends.len() <= 300 / 8, "{} chunks", ends.len());
    let uncompressed: u64 = mcap::Summary::read(&b).unwrap().unwrap().chunk_indexes.iter().map(|c| c.uncompressed_size).max().unwrap();
    assert!(uncompressed < 2000 + 400, "largest chunk {uncompressed} bytes");
}

#[test]
fn a_file_cut_anywhere_yields_every_complete_chunk() {
    use rand::{Rng, SeedableRng};
    let (b, sent) = synthetic(1000, ChunkLimits { bytes: 8000, span_ns: u64::MAX });
    let ends = chunk_ends(&b);
    assert!(ends.len() > 20);
    let data_end = ends.last().unwrap().0;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    for _ in 0..40 {
        let cut = rng.gen_range(40..data_end as usize + 40);
        let part = &b[..cut];
        let f = McapFile::parse(part, Path::new("killed.mcap")).unwrap();
        let complete: usize = ends.iter().filter(|(e, _)| *e as usize <= cut).map(|(_, n)| n).sum();
        assert_eq!(f.messages.len(), complete, "cut at {cut}");
        for (m, s) in f.messages.iter().zip(&sent) {
            assert_eq!((m.channel_id, m.log_time_ns, &m.data), (s.0, s.1, &s.2));
        }
        assert!(!f.finished);
        // a cut inside a chunk is reported as damage at that chunk's start
        if let Some(open) = ends.iter().position(|(e, _)| *e as usize > cut) {
            let start = mcap::Summary::read(&b).unwrap().unwrap().chunk_indexes[open].chunk_start_offset as usize;
            if cut > start {
                assert_eq!(f.damaged.len(), 1, "cut at {cut}: {:?}", f.damaged);
                assert_eq!(f.damaged[0].offset as usize, start);
            }
        }
        // the mcap crate's streaming reader recovers the same messages before its error
        let theirs = mcap::MessageStream::new(part).map_or(0, |s| s.take_while(|m| m.is_ok()).count());
        assert_eq!(theirs, complete, "crate's MessageStream, cut at {cut}");
    }
}

#[test]
fn flipped_bytes_in_a_chunk_fail_its_crc_and_only_it_is_skipped() {
    let (b, sent) = synthetic(1000, ChunkLimits { bytes: 8000, span_ns: u64::MAX });
    let summary = mcap::Summary::read(&b).unwrap().unwrap();
    let ends = chunk_ends(&b);
    let k = 5;
    let ci = &summary.chunk_indexes[k];
    // flip 20 bytes in the middle of the compressed records
    let mut bad = b.clone();
    let mid = (ci.chunk_start_offset + ci.chunk_length / 2) as usize;
    for p in &mut bad[mid..mid + 20] {
        *p ^= 0x5a;
    }
    let f = McapFile::parse(&bad, Path::new("flipped.mcap")).unwrap();
    assert_eq!(f.damaged.len(), 1, "{:?}", f.damaged);
    assert_eq!(f.damaged[0].offset, ci.chunk_start_offset);
    assert_eq!(f.damaged[0].bytes, ci.chunk_length);
    assert!(f.damaged[0].what.contains("CRC") || f.damaged[0].what.contains("zstd"), "{}", f.damaged[0].what);
    assert_eq!(f.messages.len(), sent.len() - ends[k].1);
    // every message outside chunk k is there, in order
    let before: usize = ends[..k].iter().map(|e| e.1).sum();
    let expect: Vec<_> = sent[..before].iter().chain(&sent[before + ends[k].1..]).map(|s| s.1).collect();
    assert_eq!(f.messages.iter().map(|m| m.log_time_ns).collect::<Vec<_>>(), expect);
}

#[test]
fn a_corrupted_chunk_length_costs_only_that_chunk() {
    let (b, sent) = synthetic(1000, ChunkLimits { bytes: 8000, span_ns: u64::MAX });
    let summary = mcap::Summary::read(&b).unwrap().unwrap();
    let ends = chunk_ends(&b);
    let k = 3;
    let at = summary.chunk_indexes[k].chunk_start_offset as usize;
    let mut bad = b.clone();
    bad[at + 1..at + 9].copy_from_slice(&(1u64 << 40).to_le_bytes());
    // finished file: the summary's chunk index finds the next chunk
    let f = McapFile::parse(&bad, Path::new("len.mcap")).unwrap();
    assert_eq!(f.damaged.len(), 1, "{:?}", f.damaged);
    assert_eq!(f.damaged[0].offset as usize, at);
    assert_eq!(f.messages.len(), sent.len() - ends[k].1);
    // unfinished file (no summary): the next chunk header is found by search
    let data_end = ends.last().unwrap().0 as usize;
    let f = McapFile::parse(&bad[..data_end], Path::new("len-unfinished.mcap")).unwrap();
    assert!(!f.finished);
    assert_eq!(f.damaged.len(), 1, "{:?}", f.damaged);
    assert_eq!(f.damaged[0].offset as usize, at);
    assert_eq!(f.messages.len(), sent.len() - ends[k].1);
}

#[test]
fn a_chunk_opcode_flipped_to_message_or_data_end_is_caught_by_the_summary() {
    let (b, sent) = synthetic(1000, ChunkLimits { bytes: 8000, span_ns: u64::MAX });
    let summary = mcap::Summary::read(&b).unwrap().unwrap();
    let ends = chunk_ends(&b);
    for (k, opcode) in [(2usize, 0x05u8), (6, 0x0F)] {
        let at = summary.chunk_indexes[k].chunk_start_offset as usize;
        let mut bad = b.clone();
        bad[at] = opcode;
        let f = McapFile::parse(&bad, Path::new("opcode.mcap")).unwrap();
        assert_eq!(f.damaged.len(), 1, "{:?}", f.damaged);
        assert_eq!(f.damaged[0].offset as usize, at);
        assert_eq!(f.messages.len(), sent.len() - ends[k].1, "opcode {opcode:#x}");
    }
}

#[test]
fn reads_files_of_other_writers_chunked_and_uncompressed() {
    // the mcap crate with its own defaults (1 MB zstd chunks) and without compression or chunks
    for opts in [mcap::WriteOptions::new(), mcap::WriteOptions::new().compression(None), mcap::WriteOptions::new().use_chunks(false)] {
        let mut w = opts.create(std::io::Cursor::new(Vec::new())).unwrap();
        let ch = w.add_channel(0, TOPIC_LOG, "json", &Default::default()).unwrap();
        for i in 0..500u32 {
            let h = mcap::records::MessageHeader { channel_id: ch, sequence: i, log_time: i as u64, publish_time: i as u64 };
            w.write_to_known_channel(&h, format!("{{\"i\":{i}}}").as_bytes()).unwrap();
        }
        w.finish().unwrap();
        let b = w.into_inner().into_inner();
        let f = McapFile::parse(&b, Path::new("other.mcap")).unwrap();
        assert!(f.damaged.is_empty(), "{:?}", f.damaged);
        assert_eq!(f.topic(TOPIC_LOG).count(), 500);
        assert_eq!(f.messages[499].data, br#"{"i":499}"#.to_vec());
    }
}

#[test]
fn a_recorded_run_replays_to_the_same_sweeps() {
    let scn = Scenario { seed: 3, duration_s: 2.5, crowd: CrowdConfig { count: 10, ..Default::default() }, ..Default::default() };
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let mut rec = RunRecorder::create(Some(&path), None, 1).unwrap();
    let mut live: Vec<LidarSweep> = Vec::new();
    let report = record_walk(&scn, &mut rec, |obs| live.extend(obs.sweeps.iter().cloned())).unwrap();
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
    let report = record_walk(&scn, &mut rec, |_| {}).unwrap();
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

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// Bytes flipped anywhere, the file cut anywhere: no panic, and every
    /// message read is one that was written, in order (the CRC keeps a
    /// damaged chunk's garbage out); each skipped stretch is named.
    #[test]
    fn damaged_files_yield_only_written_messages(flips in proptest::collection::vec((0usize..1_000_000, 1u8..=255), 0..30), cut in 0.0f64..1.2) {
        let (b, sent) = synthetic(600, ChunkLimits { bytes: 6000, span_ns: u64::MAX });
        let mut bad = b.clone();
        for (at, x) in flips {
            let n = bad.len();
            bad[at % n] ^= x;
        }
        bad.truncate(((b.len() as f64 * cut) as usize).min(b.len()));
        if let Ok(f) = McapFile::parse(&bad, Path::new("mutated.mcap")) {
            let mut rest = sent.iter();
            for m in &f.messages {
                proptest::prop_assert!(rest.any(|s| (s.0, s.1, &s.2) == (m.channel_id, m.log_time_ns, &m.data)), "message at {} not written, or out of order", m.log_time_ns);
            }
            proptest::prop_assert!(f.messages.len() == sent.len() || !f.damaged.is_empty() || !f.finished, "{} of {} messages without a damage report", f.messages.len(), sent.len());
        }
    }
}
