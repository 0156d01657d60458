//! pcap files: header bytes per libpcap's format, round trips, both byte
//! orders, truncated captures.

use std::io::Cursor;
use std::path::Path;

use sheepdog_robot_io::pcap::*;

#[test]
fn writes_the_classic_header_and_reads_it_back() {
    let mut w = PcapWriter::new(Vec::new()).unwrap();
    w.write_udp(1.5, ([192, 168, 1, 200], 6699), ([192, 168, 1, 102], 6699), &[1, 2, 3]).unwrap();
    w.write_udp(2.25, ([10, 0, 0, 1], 7788), ([10, 0, 0, 2], 7788), &vec![9; 1248]).unwrap();
    let bytes = w.finish().unwrap();
    assert_eq!(&bytes[0..4], &[0xD4, 0xC3, 0xB2, 0xA1]);
    assert_eq!(&bytes[4..8], &[2, 0, 4, 0]);
    assert_eq!(&bytes[20..24], &[1, 0, 0, 0]);
    // first record: ts 1 s 500000 us, 42 + 3 bytes
    assert_eq!(&bytes[24..28], &1u32.to_le_bytes());
    assert_eq!(&bytes[28..32], &500_000u32.to_le_bytes());
    assert_eq!(&bytes[32..36], &45u32.to_le_bytes());
    let mut r = PcapReader::new(Cursor::new(bytes), Path::new("mem")).unwrap();
    let a = r.next_udp().unwrap().unwrap();
    assert_eq!((a.time, a.src, a.dst, a.payload.clone()), (1.5, ([192, 168, 1, 200], 6699), ([192, 168, 1, 102], 6699), vec![1, 2, 3]));
    let b = r.next_udp().unwrap().unwrap();
    assert_eq!(b.dst.1, 7788);
    assert_eq!(b.payload.len(), 1248);
    assert!(r.next_udp().unwrap().is_none());
}

#[test]
fn ipv4_header_checksum_verifies() {
    let f = build_udp_frame(([1, 2, 3, 4], 5), ([6, 7, 8, 9], 10), b"hello");
    let ip = &f[14..34];
    let mut sum: u32 = ip.chunks(2).map(|w| u16::from_be_bytes([w[0], w[1]]) as u32).sum();
    while sum > 0xFFFF {
        sum = (sum & 0xFFFF) + (sum >> 16);
    }
    assert_eq!(sum, 0xFFFF);
    let (s, d, p) = parse_udp_frame(&f).unwrap();
    assert_eq!((s, d, p), (([1, 2, 3, 4], 5), ([6, 7, 8, 9], 10), &b"hello"[..]));
}

#[test]
fn reads_big_endian_files_and_skips_non_udp() {
    let frame = build_udp_frame(([1, 1, 1, 1], 1), ([2, 2, 2, 2], 6699), &[7; 10]);
    let mut f = Vec::new();
    f.extend_from_slice(&0xa1b2c3d4u32.to_be_bytes());
    f.extend_from_slice(&2u16.to_be_bytes());
    f.extend_from_slice(&4u16.to_be_bytes());
    f.extend_from_slice(&[0; 8]);
    f.extend_from_slice(&65535u32.to_be_bytes());
    f.extend_from_slice(&1u32.to_be_bytes());
    // an ARP frame first
    let arp = vec![0u8; 42];
    for (t, fr) in [(3u32, &arp), (4u32, &frame)] {
        f.extend_from_slice(&t.to_be_bytes());
        f.extend_from_slice(&0u32.to_be_bytes());
        f.extend_from_slice(&(fr.len() as u32).to_be_bytes());
        f.extend_from_slice(&(fr.len() as u32).to_be_bytes());
        f.extend_from_slice(fr);
    }
    let mut r = PcapReader::new(Cursor::new(f), Path::new("mem")).unwrap();
    let d = r.next_udp().unwrap().unwrap();
    assert_eq!(d.time, 4.0);
    assert_eq!(d.dst.1, 6699);
    assert_eq!(r.skipped_frames, 1);
}

#[test]
fn truncated_capture_ends_cleanly_and_bad_magic_is_an_error() {
    let mut w = PcapWriter::new(Vec::new()).unwrap();
    w.write_udp(1.0, ([1, 1, 1, 1], 1), ([2, 2, 2, 2], 2), &[0; 100]).unwrap();
    w.write_udp(2.0, ([1, 1, 1, 1], 1), ([2, 2, 2, 2], 2), &[0; 100]).unwrap();
    let mut bytes = w.finish().unwrap();
    bytes.truncate(bytes.len() - 50);
    let mut r = PcapReader::new(Cursor::new(bytes), Path::new("mem")).unwrap();
    assert!(r.next_udp().unwrap().is_some());
    assert!(r.next_udp().unwrap().is_none());
    let err = PcapReader::new(Cursor::new(vec![0x0A, 0x0D, 0x0D, 0x0A, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), Path::new("x.pcapng")).err().unwrap();
    assert!(err.to_string().contains("x.pcapng"), "{err}");
}

#[test]
fn nanosecond_magic_scales_timestamps() {
    let frame = build_udp_frame(([1, 1, 1, 1], 1), ([2, 2, 2, 2], 2), &[1]);
    let mut f = Vec::new();
    f.extend_from_slice(&0xa1b23c4du32.to_le_bytes());
    f.extend_from_slice(&[2, 0, 4, 0]);
    f.extend_from_slice(&[0; 8]);
    f.extend_from_slice(&65535u32.to_le_bytes());
    f.extend_from_slice(&1u32.to_le_bytes());
    f.extend_from_slice(&7u32.to_le_bytes());
    f.extend_from_slice(&250_000_000u32.to_le_bytes());
    f.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    f.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    f.extend_from_slice(&frame);
    let mut r = PcapReader::new(Cursor::new(f), Path::new("ns")).unwrap();
    assert_eq!(r.next_udp().unwrap().unwrap().time, 7.25);
}
