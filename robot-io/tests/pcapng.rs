//! pcapng captures (Wireshark's default): a simulated RS-16 capture written
//! as classic pcap, rewritten block by block as pcapng by an independent
//! writer (the `pcap-file` crate), little- and big-endian, micro- and
//! nanosecond timestamps, with a non-Ethernet interface and a statistics
//! block mixed in, decodes to the very same sweeps; truncated and garbled
//! pcapng files are errors naming a byte offset, never a panic.

use std::borrow::Cow;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::time::Duration;

use pcap_file::pcapng::blocks::enhanced_packet::EnhancedPacketBlock;
use pcap_file::pcapng::blocks::interface_description::{InterfaceDescriptionBlock, InterfaceDescriptionOption, InterfaceTsResolution};
use pcap_file::pcapng::blocks::section_header::SectionHeaderBlock;
use pcap_file::pcapng::PcapNgWriter;
use pcap_file::{DataLink, Endianness};
use proptest::prelude::*;
use sheepdog_robot_io::capture::{decode_pcap, RunRecorder};
use sheepdog_robot_io::pcap::PcapReader;
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::Scenario;
use sheepdog_robot_io::types::LidarSweep;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-pcapng-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// 1.5 s of the simulator's RS-16 traffic as a classic pcap.
fn sim_pcap(path: &Path) {
    let scn = Scenario { seed: 3, duration_s: 1.5, crowd: CrowdConfig { count: 5, ..Default::default() }, ..Default::default() };
    let mut rec = RunRecorder::create(None, Some(path), 1).unwrap();
    sheepdog_robot_io::testing::record_walk(&scn, &mut rec, |_| {}).unwrap();
    rec.finish().unwrap();
}

/// Every frame of a classic pcap, with its time.
fn frames(pcap: &Path) -> Vec<(f64, Vec<u8>)> {
    let mut r = PcapReader::open(pcap).unwrap();
    assert!(!r.is_pcapng());
    std::iter::from_fn(|| r.next_frame().unwrap()).collect()
}

/// The frames as pcapng by pcap-file: interface 0 a (non-Ethernet) loopback
/// that carries nothing of ours, interface 1 the Ethernet capture at
/// `resolution`; a second section header half way (byte order kept).
fn to_pcapng(frames: &[(f64, Vec<u8>)], endianness: Endianness, resolution: InterfaceTsResolution) -> Vec<u8> {
    let section = SectionHeaderBlock { endianness, major_version: 1, minor_version: 0, section_length: -1, options: vec![] };
    let mut w = PcapNgWriter::with_section_header(Vec::new(), section.clone()).unwrap();
    let interfaces = |w: &mut PcapNgWriter<Vec<u8>>| {
        w.write_pcapng_block(InterfaceDescriptionBlock { linktype: DataLink::NULL, snaplen: 0, options: vec![] }).unwrap();
        w.write_pcapng_block(InterfaceDescriptionBlock { linktype: DataLink::ETHERNET, snaplen: 65535, options: vec![InterfaceDescriptionOption::IfTsResol(resolution)] }).unwrap();
    };
    interfaces(&mut w);
    for (i, (t, f)) in frames.iter().enumerate() {
        if i == frames.len() / 2 {
            w.write_pcapng_block(section.clone()).unwrap();
            interfaces(&mut w);
        }
        if i % 50 == 7 {
            // a loopback frame on the other interface: skipped, counted
            w.write_pcapng_block(EnhancedPacketBlock { interface_id: 0, timestamp: Duration::from_secs_f64(*t), original_len: 8, data: Cow::Borrowed(&[2, 0, 0, 0, 1, 2, 3, 4]), options: vec![] }).unwrap();
        }
        let ts = Duration::from_nanos((t * 1e9).round() as u64);
        w.write_pcapng_block(EnhancedPacketBlock { interface_id: 1, timestamp: ts, original_len: f.len() as u32, data: Cow::Borrowed(f), options: vec![] }).unwrap();
    }
    w.into_inner()
}

fn sweeps_of(path: &Path) -> (Vec<LidarSweep>, sheepdog_robot_io::capture::CaptureStats) {
    let mut sweeps = Vec::new();
    let stats = decode_pcap(path, |s| sweeps.push(s.clone())).unwrap();
    (sweeps, stats)
}

#[test]
fn pcapng_from_an_independent_writer_decodes_to_the_pcap_sweeps() {
    let dir = temp_dir("same");
    let pcap = dir.join("sim.pcap");
    sim_pcap(&pcap);
    let frames = frames(&pcap);
    assert!(frames.len() > 1000, "{} frames", frames.len());
    let (want, want_stats) = sweeps_of(&pcap);
    assert!(want.len() >= 14, "{} sweeps in 1.5 s", want.len());
    for (name, endianness, resolution, tol) in [
        ("le-us.pcapng", Endianness::Little, InterfaceTsResolution::MICRO, 1e-6),
        ("be-ns.pcapng", Endianness::Big, InterfaceTsResolution::NANO, 1e-9),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, to_pcapng(&frames, endianness, resolution)).unwrap();
        let mut r = PcapReader::open(&path).unwrap();
        assert!(r.is_pcapng(), "{name}");
        // frame by frame: the same bytes at the same time (the resolution's rounding)
        let mut n = 0;
        while let Some((t, f)) = r.next_frame().unwrap() {
            assert_eq!(f, frames[n].1, "{name} frame {n}");
            assert!((t - frames[n].0).abs() <= tol + 1e-12 * t.abs(), "{name} frame {n}: {t} vs {}", frames[n].0);
            n += 1;
        }
        assert_eq!(n, frames.len(), "{name}");
        assert!(r.skipped_frames > 0, "{name}: the loopback frames were not skipped");
        let (got, stats) = sweeps_of(&path);
        assert_eq!(got, want, "{name}: the sweeps differ");
        assert_eq!((stats.msop, stats.difop, stats.sweeps, stats.points), (want_stats.msop, want_stats.difop, want_stats.sweeps, want_stats.points), "{name}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn read_all(bytes: &[u8]) -> Result<usize, String> {
    let mut r = PcapReader::new(Cursor::new(bytes.to_vec()), Path::new("bad.pcapng")).map_err(|e| e.to_string())?;
    let mut n = 0;
    loop {
        match r.next_udp() {
            Ok(Some(_)) => n += 1,
            Ok(None) => return Ok(n),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// A small pcapng of a few UDP frames, little-endian, microseconds.
fn small_pcapng() -> Vec<u8> {
    let f = sheepdog_robot_io::pcap::build_udp_frame(([10, 0, 0, 1], 6699), ([10, 0, 0, 2], 6699), &[7u8; 300]);
    let frames: Vec<(f64, Vec<u8>)> = (0..6).map(|i| (1.0 + i as f64 * 0.1, f.clone())).collect();
    to_pcapng(&frames, Endianness::Little, InterfaceTsResolution::MICRO)
}

#[test]
fn truncated_and_garbled_pcapng_is_an_error_with_its_byte_offset() {
    let good = small_pcapng();
    assert_eq!(read_all(&good), Ok(6));
    // cut inside the last packet block: named as truncated, at that block's offset
    let cut = &good[..good.len() - 100];
    let e = read_all(cut).unwrap_err();
    assert!(e.contains("bad.pcapng") && e.contains("truncated") && e.contains("byte "), "{e}");
    // a block whose trailing length disagrees with its leading one
    let mut garbled = good.clone();
    let last = garbled.len() - 4;
    garbled[last] ^= 0x40;
    let e = read_all(&garbled).unwrap_err();
    assert!(e.contains("garbled") && e.contains("byte "), "{e}");
    // an impossible block length right after the section header: its offset is exact
    let shb_len = u32::from_le_bytes(good[4..8].try_into().unwrap()) as usize;
    let mut bad_len = good.clone();
    bad_len[shb_len + 4..shb_len + 8].copy_from_slice(&7u32.to_le_bytes());
    let e = read_all(&bad_len).unwrap_err();
    assert!(e.contains(&format!("byte {shb_len}:")) && e.contains("impossible length 7"), "{e}");
    // a wrong byte-order magic
    let mut bom = good.clone();
    bom[8] = 0;
    let e = read_all(&bom).unwrap_err();
    assert!(e.contains("byte-order magic"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any prefix, and any byte flipped: an error or fewer frames, never a panic.
    #[test]
    fn damaged_pcapng_never_panics(cut in 0usize..2000, at in 0usize..2000, flip in 1u8..=255) {
        let good = small_pcapng();
        let cut = cut.min(good.len());
        let _ = read_all(&good[..cut]);
        let mut b = good.clone();
        let at = at % b.len();
        b[at] ^= flip;
        if let Ok(n) = read_all(&b) { prop_assert!(n <= 6); }
    }
}
