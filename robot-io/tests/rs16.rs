//! RS-16 MSOP/DIFOP: byte layout against the published offsets, geometry
//! against hand-computed values, encode/decode round trips, sweep assembly.

use sheepdog_robot_io::packets::{DropCounter, PacketError};
use sheepdog_robot_io::rs16::*;

fn full_ranges(d: f64) -> [Option<(f64, u8)>; CHANNELS] {
    [Some((d, 77)); CHANNELS]
}

#[test]
fn msop_encode_puts_fields_at_spec_offsets() {
    let mut pkt = MsopPacket {
        time: WireTime { unix_us: (days_from_civil(2021, 3, 4) * 86_400 + 5 * 3600 + 6 * 60 + 7) * 1_000_000 + 123_456 },
        ..Default::default()
    };
    pkt.blocks[0].azimuth = 0x1234;
    pkt.blocks[0].firings[0][0] = RawReturn { distance: 0xABCD, intensity: 0x42 };
    pkt.blocks[0].firings[1][0] = RawReturn { distance: 0x0102, intensity: 9 };
    pkt.blocks[11].firings[1][15] = RawReturn { distance: 0x0A0B, intensity: 0x0C };
    pkt.index = 0xDEADBEEF;
    let b = pkt.to_bytes();
    assert_eq!(b.len(), 1248);
    assert_eq!(&b[0..8], &[0x55, 0xAA, 0x05, 0x0A, 0x5A, 0xA5, 0x50, 0xA0]);
    // timestamp: 21-03-04 05:06:07, 123 ms, 456 us
    assert_eq!(&b[20..30], &[21, 3, 4, 5, 6, 7, 0, 123, 0x01, 0xC8]);
    assert_eq!(&b[42..44], &[0xFF, 0xEE]);
    assert_eq!(&b[44..46], &[0x12, 0x34]);
    assert_eq!(&b[46..49], &[0xAB, 0xCD, 0x42]);
    // second firing starts after 16 channels x 3 bytes
    assert_eq!(&b[46 + 48..46 + 51], &[0x01, 0x02, 9]);
    // block 1 flag at 42 + 100
    assert_eq!(&b[142..144], &[0xFF, 0xEE]);
    // last channel of the last block ends at 1242
    assert_eq!(&b[1239..1242], &[0x0A, 0x0B, 0x0C]);
    assert_eq!(&b[1242..1246], &[0xDE, 0xAD, 0xBE, 0xEF]);
    assert_eq!(&b[1246..1248], &[0x00, 0xFF]);
    let back = MsopPacket::decode(&b).unwrap();
    assert_eq!(back, pkt);
}

#[test]
fn temperature_round_trips_in_rs16_format() {
    let mut p = MsopPacket::default();
    p.set_temperature_c(41.5);
    assert_eq!(p.temperature_c(), 41.5);
    // 41.5 / 0.0625 = 664 = msb 20 (664 >> 5), lsb 24
    assert_eq!(p.temperature_raw, [24 << 3, 20]);
    p.set_temperature_c(-3.25);
    assert_eq!(p.temperature_c(), -3.25);
}

#[test]
fn civil_dates_match_known_epochs() {
    assert_eq!(days_from_civil(1970, 1, 1), 0);
    assert_eq!(days_from_civil(2020, 1, 1), 18_262); // 1577836800 / 86400
    assert_eq!(civil_from_days(18_262), (2020, 1, 1));
    assert_eq!(civil_from_days(days_from_civil(2024, 2, 29)), (2024, 2, 29));
}

fn single_point_packet(az: u16, next_az: u16, firing: usize, ch: usize, raw: u16) -> Vec<u8> {
    let mut pkt = MsopPacket { time: WireTime::from_secs(1_600_000_000.0), ..Default::default() };
    for b in 0..BLOCKS {
        pkt.blocks[b].azimuth = ((az as u32 + b as u32 * (next_az as u32 + 36000 - az as u32) % 36000) % 36000) as u16;
    }
    pkt.blocks[0].firings[firing][ch] = RawReturn { distance: raw, intensity: 200 };
    pkt.to_bytes()
}

#[test]
fn decoded_point_matches_hand_geometry() {
    // 2000 counts x 0.5 cm = 10 m on channel 0 (-15 deg) at azimuth 90 deg.
    let bytes = single_point_packet(9000, 9040, 0, 0, 2000);
    let mut dec = Rs16Decoder::default();
    let mut done = Vec::new();
    dec.push_packet(&bytes, &mut done).unwrap();
    let sweep = dec.flush().unwrap();
    assert_eq!(sweep.points.len(), 1);
    let p = sweep.points[0];
    let c15 = 15f64.to_radians().cos();
    assert!((p.x as f64).abs() < 1e-4, "x {}", p.x);
    assert!((p.y as f64 - (-10.0 * c15 - LENS_RX_M)).abs() < 1e-4, "y {}", p.y);
    assert!((p.z as f64 - (-10.0 * 15f64.to_radians().sin())).abs() < 1e-4, "z {}", p.z);
    assert_eq!(p.intensity, 200);
    assert_eq!(p.ring, 0);
    assert!((p.time - 1_600_000_000.0).abs() < 1e-6);
}

#[test]
fn azimuth_is_interpolated_within_the_block() {
    // Block step 40 cdeg; second firing is 55.5 us into the 111 us block,
    // channel 5 a further 5 x 2.8 us: az = 1000 + 40 * (55.5 + 14) / 111.
    let bytes = single_point_packet(1000, 1040, 1, 5, 1000);
    let mut dec = Rs16Decoder::default();
    dec.push_packet(&bytes, &mut Vec::new()).unwrap();
    let p = dec.flush().unwrap().points[0];
    let expect_cdeg = 1000.0 + 40.0 * (55.5 + 14.0) / 111.0;
    assert!(((p.azimuth as f64).to_degrees() * 100.0 - expect_cdeg).abs() < 0.01, "{}", p.azimuth.to_degrees());
    assert!((p.time - (1_600_000_000.0 + 69.5e-6)).abs() < 1e-6);
    // channel 5 is -5 deg: ring 5
    assert_eq!(p.ring, 5);
}

#[test]
fn rings_follow_elevation_order() {
    let r = rings_for(&DEFAULT_VERTICAL_DEG);
    assert_eq!(r, [0, 1, 2, 3, 4, 5, 6, 7, 15, 14, 13, 12, 11, 10, 9, 8]);
}

/// Encodes `revs` revolutions at 10 Hz through the encoder; all ranges `d`.
fn encode_revolutions(revs: f64, d: f64) -> Vec<[u8; PACKET_LEN]> {
    let mut enc = MsopEncoder::default();
    let firings = (revs * 1800.0) as usize;
    let mut out = Vec::new();
    for i in 0..firings {
        let az = (i % 1800) as u16 * 20;
        if let Some(p) = enc.push_firing(i as f64 * 55.5e-6, az, &full_ranges(d)) {
            out.push(p);
        }
    }
    out
}

#[test]
fn sweeps_are_cut_at_the_zero_crossing() {
    let packets = encode_revolutions(2.5, 7.0);
    let mut dec = Rs16Decoder::default();
    let mut sweeps = Vec::new();
    for p in &packets {
        dec.push_packet(p, &mut sweeps).unwrap();
    }
    // 2 complete revolutions; the third is still open.
    assert_eq!(sweeps.len(), 2);
    for s in &sweeps {
        assert_eq!(s.points.len(), 1800 * 16);
        let first_az = s.points[0].azimuth.to_degrees();
        assert!(first_az < 0.5, "sweep starts at {first_az}");
    }
    // 4500 firings make 187 whole packets (4488 firings); 888 follow the
    // second crossing: 444 blocks of 32 returns.
    assert_eq!(packets.len(), 187);
    let rest = dec.flush().unwrap();
    assert_eq!(rest.points.len(), 888 * 16);
}

#[test]
fn encode_decode_round_trip_preserves_ranges_and_geometry() {
    let mut enc = MsopEncoder::default();
    let mut dec = Rs16Decoder::default();
    let mut sweeps = Vec::new();
    let mut expected = Vec::new();
    for i in 0..240usize {
        let az = (i as u16 * 20) % 36000;
        let mut r = [None; CHANNELS];
        for (c, slot) in r.iter_mut().enumerate() {
            // a different range per channel and firing, some out of range
            let d = 0.3 + ((i * 7 + c * 13) % 400) as f64 * 0.37;
            *slot = Some((d, (c * 10) as u8));
            if (MIN_RANGE_M..=MAX_RANGE_M).contains(&d) {
                expected.push((i, c, d));
            }
        }
        if let Some(p) = enc.push_firing(1000.0 + i as f64 * 55.5e-6, az, &r) {
            dec.push_packet(&p, &mut sweeps).unwrap();
        }
    }
    let pts = dec.flush().unwrap().points;
    assert_eq!(pts.len(), expected.len());
    let rings = rings_for(&DEFAULT_VERTICAL_DEG);
    for (p, (i, c, d)) in pts.iter().zip(&expected) {
        assert_eq!(p.ring, rings[*c]);
        assert_eq!(p.intensity, (*c * 10) as u8);
        // The decoder's interpolated azimuth and the beam model give back the range.
        let (o, dir) = beam_geometry(p.azimuth as f64, DEFAULT_VERTICAL_DEG[*c].to_radians());
        let rec = ((p.x as f64 - o[0]) * dir[0] + (p.y as f64 - o[1]) * dir[1] + (p.z as f64 - o[2]) * dir[2]).abs();
        assert!((rec - d).abs() <= 0.0026 + 1e-4 * d, "firing {i} ch {c}: {rec} vs {d}");
        // firing azimuth: 20 cdeg per firing plus channel delay share
        let expect_cdeg = (*i as f64 * 20.0) + 40.0 * (*c as f64 * 2.8) / 111.0;
        let got_cdeg = (p.azimuth as f64).to_degrees() * 100.0;
        assert!((got_cdeg - expect_cdeg).abs() < 0.05, "{got_cdeg} vs {expect_cdeg}");
    }
}

#[test]
fn difop_round_trip_and_offsets() {
    let d = DifopPacket { rpm: 1200, serial: [1, 2, 3, 4, 5, 6], return_mode: ReturnMode::Last, ..Default::default() };
    let b = d.to_bytes();
    assert_eq!(&b[0..8], &[0xA5, 0xFF, 0x00, 0x5A, 0x11, 0x11, 0x55, 0x55]);
    assert_eq!(&b[8..10], &[0x04, 0xB0]);
    assert_eq!(&b[24..26], &6699u16.to_be_bytes());
    assert_eq!(&b[26..28], &7788u16.to_be_bytes());
    assert_eq!(b[300], 2);
    // channel 0 = -15 deg = 150000 x 0.0001 deg, magnitude only
    assert_eq!(&b[1165..1168], &[0x02, 0x49, 0xF0]);
    // channel 8 = +15 deg
    assert_eq!(&b[1165 + 24..1165 + 27], &[0x02, 0x49, 0xF0]);
    assert_eq!(&b[1246..1248], &[0x0F, 0xF0]);
    let back = DifopPacket::decode(&b).unwrap();
    assert_eq!(back.rpm, 1200);
    assert_eq!(back.return_mode, ReturnMode::Last);
    assert_eq!(back.serial, [1, 2, 3, 4, 5, 6]);
    assert_eq!(back.vertical_deg, Some(DEFAULT_VERTICAL_DEG));
    assert_eq!(back.distance_resolution_m(), 0.005);
}

#[test]
fn difop_old_firmware_means_one_centimetre() {
    let d = DifopPacket { top_firmware: [0, 0xFF, 0xFF, 0xFF, 0], vertical_deg: None, ..Default::default() };
    let back = DifopPacket::decode(&d.to_bytes()).unwrap();
    assert_eq!(back.distance_resolution_m(), 0.01);
    assert_eq!(back.vertical_deg, None);
    // A decoder configured from it doubles every range.
    let mut dec = Rs16Decoder::default();
    dec.apply_difop(&back);
    dec.push_packet(&single_point_packet(0, 40, 0, 3, 1000), &mut Vec::new()).unwrap();
    let p = dec.flush().unwrap().points[0];
    let r = ((p.x as f64 - LENS_RX_M).powi(2) + (p.y as f64).powi(2) + (p.z as f64).powi(2)).sqrt();
    assert!((r - 10.0).abs() < 1e-3, "{r}");
}

#[test]
fn difop_calibration_changes_geometry() {
    let mut v = DEFAULT_VERTICAL_DEG;
    v[0] = -14.5;
    let d = DifopPacket { vertical_deg: Some(v), ..Default::default() };
    let back = DifopPacket::decode(&d.to_bytes()).unwrap();
    assert!((back.vertical_deg.unwrap()[0] + 14.5).abs() < 1e-9);
}

#[test]
fn bad_packets_are_typed_errors_and_counted() {
    let good = single_point_packet(0, 40, 0, 0, 100);
    let mut dec = Rs16Decoder::default();
    let mut drops = DropCounter::new("rs16");
    let mut trunc = good.clone();
    trunc.truncate(1000);
    let mut long = good.clone();
    long.push(0);
    let mut magic = good.clone();
    magic[3] = 0;
    let mut flag = good.clone();
    flag[42 + 300] = 0;
    let mut az = good.clone();
    az[44..46].copy_from_slice(&36000u16.to_be_bytes());
    let cases = [
        (trunc, "truncated"),
        (long, "oversized"),
        (magic, "bad_header"),
        (flag, "bad_block_flag"),
        (az, "azimuth_out_of_range"),
    ];
    for (bytes, kind) in &cases {
        let err = dec.push_packet(bytes, &mut Vec::new()).unwrap_err();
        assert_eq!(err.kind(), *kind, "{err}");
        drops.record(&err);
        drops.record(&err);
    }
    assert_eq!(drops.total(), 10);
    assert_eq!(drops.count("bad_block_flag"), 2);
    assert_eq!(MsopPacket::decode(&cases[3].0), Err(PacketError::BadBlockFlag { block: 3 }));
    // and the decoder still works afterwards
    dec.push_packet(&good, &mut Vec::new()).unwrap();
    assert_eq!(dec.flush().unwrap().points.len(), 1);
}

#[test]
fn invalid_header_time_keeps_points_with_extrapolated_time() {
    let good = single_point_packet(0, 40, 0, 0, 100);
    let mut dec = Rs16Decoder::default();
    dec.push_packet(&good, &mut Vec::new()).unwrap();
    // the next packet in azimuth order, with a broken clock
    let mut ts = single_point_packet(480, 520, 0, 0, 100);
    ts[21] = 13; // month 13
    ts[1242..1246].copy_from_slice(&1u32.to_be_bytes()); // the next packet index (the same one would be a duplicate)
    assert_eq!(MsopPacket::decode(&ts).unwrap_err().kind(), "out_of_range", "the strict decoder rejects it");
    dec.push_packet(&ts, &mut Vec::new()).unwrap();
    assert_eq!(dec.bad_time_packets, 1);
    let pts = dec.flush().unwrap().points;
    assert_eq!(pts.len(), 2);
    // one packet (12 blocks x 111 us) after the previous one
    assert!((pts[1].time - pts[0].time - 12.0 * 111e-6).abs() < 1e-6, "{}", pts[1].time - pts[0].time);
}

#[test]
fn dual_return_mode_decodes_both_returns_of_one_firing() {
    let mut dec = Rs16Decoder::default();
    dec.apply_difop(&DifopPacket { return_mode: ReturnMode::Dual, ..Default::default() });
    assert_eq!(dec.block_duration_s(), 55.5e-6);
    let mut pkt = MsopPacket { time: WireTime::from_secs(1_600_000_100.0), ..Default::default() };
    for b in 0..BLOCKS {
        pkt.blocks[b].azimuth = 1000 + 20 * b as u16;
    }
    // block 2, laser 3: first return 10 m, last return 12 m
    pkt.blocks[2].firings[0][3] = RawReturn { distance: 2000, intensity: 1 };
    pkt.blocks[2].firings[1][3] = RawReturn { distance: 2400, intensity: 2 };
    dec.push_packet(&pkt.to_bytes(), &mut Vec::new()).unwrap();
    let pts = dec.flush().unwrap().points;
    assert_eq!(pts.len(), 2);
    let (a, b) = (pts[0], pts[1]);
    assert_eq!((a.ring, b.ring), (3, 3));
    assert_eq!(a.azimuth, b.azimuth, "both returns of one firing share its azimuth");
    assert_eq!(a.time, b.time);
    // block 2 starts 2 x 55.5 us in; laser 3 fires 3 x 2.8 us later
    assert!((a.time - (1_600_000_100.0 + 2.0 * 55.5e-6 + 3.0 * 2.8e-6)).abs() < 1e-6, "{}", a.time - 1_600_000_100.0);
    let expect_cdeg = 1040.0 + 20.0 * (3.0 * 2.8) / 55.5;
    assert!(((a.azimuth as f64).to_degrees() * 100.0 - expect_cdeg).abs() < 0.01);
    let r = |p: &sheepdog_robot_io::types::LidarPoint| ((p.x as f64).hypot(p.y as f64) - LENS_RX_M).hypot(p.z as f64);
    assert!((r(&a) - 10.0).abs() < 1e-3 && (r(&b) - 12.0).abs() < 1e-3);
}
