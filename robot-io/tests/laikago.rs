//! Laikago high-level link: SDK byte layout, the SDK's CRC, clamping, the
//! fixed send rate and the 200 ms watchdog, over real loopback UDP.

use std::net::UdpSocket;

use sheepdog_robot_io::laikago::*;
use sheepdog_robot_io::packets::PacketError;
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};

/// Textbook MSB-first CRC-32/MPEG-2 over bytes (poly 04C11DB7, init
/// FFFFFFFF, no reflection, no final XOR): an independent reference.
fn crc32_mpeg2(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= (b as u32) << 24;
        for _ in 0..8 {
            crc = if crc & 0x8000_0000 != 0 { (crc << 1) ^ 0x04C1_1DB7 } else { crc << 1 };
        }
    }
    crc
}

#[test]
fn reference_crc_has_the_catalogue_check_value() {
    assert_eq!(crc32_mpeg2(b"123456789"), 0x0376_E6E7);
}

#[test]
fn unitree_crc_equals_mpeg2_over_big_endian_words() {
    let words = [0x1234_5678u32, 0xDEAD_BEEF, 0, 0xFFFF_FFFF, 42];
    let be: Vec<u8> = words.iter().flat_map(|w| w.to_be_bytes()).collect();
    assert_eq!(crc32_core(words.iter().copied()), crc32_mpeg2(&be));
    assert_eq!(crc32_core(std::iter::empty()), 0xFFFF_FFFF);
}

#[test]
fn high_cmd_layout_matches_the_laikago_sdk_struct() {
    let cmd = HighCmd { mode: 2, forward_speed: 0.5, side_speed: -0.25, rotate_speed: 0.125, body_height: -1.0, roll: 0.75, led: [[1, 2, 3]; 4], ..Default::default() };
    let b = cmd.encode();
    // 2 x u8, 2 bytes of padding to align the floats, 8 floats, 4 x rgb, 40 bytes, crc
    assert_eq!(b.len(), 92);
    assert_eq!((b[0], b[1], b[2], b[3]), (0x00, 2, 0, 0));
    assert_eq!(&b[4..8], &0.5f32.to_le_bytes());
    assert_eq!(&b[8..12], &(-0.25f32).to_le_bytes());
    assert_eq!(&b[12..16], &0.125f32.to_le_bytes());
    assert_eq!(&b[16..20], &(-1.0f32).to_le_bytes());
    assert_eq!(&b[32..36], &0.75f32.to_le_bytes());
    assert_eq!(&b[36..39], &[1, 2, 3]);
    assert_eq!(&b[45..48], &[1, 2, 3]);
    // crc over (92 >> 2) - 1 = 22 words = bytes 0..88, stored at 88
    let words: Vec<u32> = (0..22).map(|i| u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])).collect();
    let le_as_be: Vec<u8> = words.iter().flat_map(|w| w.to_be_bytes()).collect();
    assert_eq!(u32::from_le_bytes([b[88], b[89], b[90], b[91]]), crc32_mpeg2(&le_as_be));
    let back = HighCmd::decode(&b).unwrap();
    assert_eq!(back, HighCmd { wireless_remote: vec![0; 40], ..cmd });
}

#[test]
fn high_state_layout_and_round_trip() {
    let s = HighState {
        mode: 2,
        rpy_deg: [1.0, -2.0, 90.0],
        imu_temp: 41.0,
        forward_speed: 0.4,
        forward_position: [12.5, 0.0, 0.0],
        side_position: [-3.0, 0.0, 0.0],
        foot_force: [1.0, -2.0, 3.0, -4.0],
        tick: 123_456,
        ..Default::default()
    };
    let b = s.encode();
    assert_eq!(b.len(), 264);
    assert_eq!(&b[52..56], &90.0f32.to_le_bytes()); // imu.rpy[2]
    assert_eq!(&b[56..60], &41.0f32.to_le_bytes()); // imu.temp
    assert_eq!(&b[60..64], &0.4f32.to_le_bytes());
    assert_eq!(&b[80..84], &12.5f32.to_le_bytes());
    assert_eq!(&b[92..96], &(-3.0f32).to_le_bytes());
    assert_eq!(&b[200..204], &1.0f32.to_le_bytes());
    assert_eq!(&b[212..216], &(-4.0f32).to_le_bytes());
    assert_eq!(&b[216..220], &123_456u32.to_le_bytes());
    let back = HighState::decode(&b).unwrap();
    assert_eq!(back, HighState { wireless_remote: vec![0; 40], ..s });
    let rs = back.to_robot_state(2.0);
    assert_eq!(rs.mode, RobotMode::Walk);
    // the SDK reports degrees; the robot state is in radians
    assert!((rs.pose_odom_from_robot.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!((rs.pose_odom_from_robot.x, rs.pose_odom_from_robot.y), (12.5, -3.0));
}

#[test]
fn sdk3_packed_layout_for_aliengo_class_controllers() {
    use sheepdog_robot_io::laikago::sdk3;
    let cmd = sdk3::HighCmd { mode: 2, forward_speed: 0.5, robot_id: 0x0102, sn: 0x0A0B0C0D, ..Default::default() };
    let b = cmd.encode();
    assert_eq!(b.len(), 143);
    assert_eq!(&b[3..5], &[0x02, 0x01]);
    assert_eq!(&b[5..9], &[0x0D, 0x0C, 0x0B, 0x0A]);
    assert_eq!(b[10], 2);
    assert_eq!(&b[11..15], &0.5f32.to_le_bytes());
    // crc over (143 >> 2) - 1 = 34 words = bytes 0..136, stored at 139
    let words: Vec<u32> = (0..34).map(|i| u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])).collect();
    let le_as_be: Vec<u8> = words.iter().flat_map(|w| w.to_be_bytes()).collect();
    assert_eq!(u32::from_le_bytes([b[139], b[140], b[141], b[142]]), crc32_mpeg2(&le_as_be));
    assert_eq!(sdk3::HighCmd::decode(&b).unwrap().sn, 0x0A0B0C0D);
    let st = sdk3::HighState { rpy: [0.1, -0.2, 1.5], tick: 7, foot_force: [1, -2, 3, -4], ..Default::default() };
    let sb = st.encode();
    assert_eq!(sb.len(), 256);
    assert_eq!(&sb[59..63], &1.5f32.to_le_bytes());
    assert_eq!(&sb[194..196], &(-4i16).to_le_bytes());
    assert_eq!(&sb[204..208], &7u32.to_le_bytes());
    assert_eq!(sdk3::HighState::decode(&sb).unwrap().tick, 7);
    let mut bad = sb;
    bad[100] ^= 1;
    assert_eq!(sdk3::HighState::decode(&bad).unwrap_err().kind(), "bad_checksum");
}

#[test]
fn corrupted_packets_fail_the_checksum() {
    let b = HighCmd { forward_speed: 0.3, ..Default::default() }.encode();
    for i in [0usize, 5, 40, 87] {
        let mut c = b;
        c[i] ^= 0x10;
        assert_eq!(HighCmd::decode(&c), Err(PacketError::BadChecksum), "byte {i}");
    }
    assert_eq!(HighCmd::decode(&b[..60]).unwrap_err().kind(), "truncated");
    let mut st = HighState::default().encode().to_vec();
    st.push(0);
    assert_eq!(HighState::decode(&st).unwrap_err().kind(), "oversized");
}

#[test]
fn out_of_range_speed_is_rejected_even_with_valid_crc() {
    let b = HighCmd { forward_speed: 3.0, ..Default::default() }.encode();
    assert_eq!(HighCmd::decode(&b).unwrap_err().kind(), "out_of_range");
}

fn walk(forward: f64, side: f64, yaw_rate: f64) -> VelocityCommand {
    VelocityCommand { forward, side, yaw_rate, mode: RobotMode::Walk, ..Default::default() }
}

#[test]
fn commands_are_clamped_and_normalised() {
    let mut s = CommandScheduler::new(LinkConfig::default());
    s.set_command(walk(5.0, -2.0, f64::NAN), 0.0);
    let c = s.effective(0.0);
    assert_eq!((c.forward, c.side, c.yaw_rate), (0.8, -0.3, 0.0));
    let w = s.poll(0.0).unwrap();
    // full scale 1.0 m/s forward, 0.5 m/s side
    assert!((w.forward_speed - 0.8).abs() < 1e-6);
    assert!((w.side_speed + 0.6).abs() < 1e-6);
    assert_eq!(w.mode, 2);
    s.set_command(walk(-1.0, 0.0, 0.0), 0.0);
    assert_eq!(s.effective(0.0).forward, -0.3);
}

#[test]
fn sends_at_the_fixed_rate() {
    let mut s = CommandScheduler::new(LinkConfig { rate_hz: 50.0, ..Default::default() });
    s.set_command(walk(0.2, 0.0, 0.0), 0.0);
    // poll every millisecond for one second: exactly 50 sends
    let sends = (0..1000).filter(|i| s.poll(*i as f64 * 1e-3).is_some()).count();
    assert_eq!(sends, 50);
}

#[test]
fn watchdog_zeroes_velocity_after_200_ms() {
    let mut s = CommandScheduler::new(LinkConfig::default());
    s.set_command(walk(0.5, 0.1, 0.2), 1.0);
    assert_eq!(s.effective(1.19).forward, 0.5);
    assert!(!s.watchdog_tripped);
    let z = s.effective(1.21);
    assert_eq!((z.forward, z.side, z.yaw_rate), (0.0, 0.0, 0.0));
    assert!(s.watchdog_tripped);
    s.set_command(walk(0.4, 0.0, 0.0), 1.3);
    assert_eq!(s.effective(1.31).forward, 0.4);
}

#[test]
fn link_talks_to_a_robot_over_loopback() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap(), LinkConfig::default()).unwrap();
    robot.set_read_timeout(Some(std::time::Duration::from_secs(2))).unwrap();
    link.command(walk(0.6, 0.0, 0.0), 0.0);
    link.tick(0.0).unwrap();
    let mut buf = [0u8; 512];
    let (n, from) = robot.recv_from(&mut buf).unwrap();
    let cmd = HighCmd::decode(&buf[..n]).unwrap();
    assert!((cmd.forward_speed - 0.6).abs() < 1e-6);
    // the robot answers; a garbage packet in between is counted and dropped
    robot.send_to(b"garbage", from).unwrap();
    robot.send_to(&HighState { forward_speed: 0.55, mode: 2, ..Default::default() }.encode(), from).unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while link.last_state.is_none() && std::time::Instant::now() < deadline {
        link.receive(0.01).unwrap();
    }
    let st = link.last_state.unwrap();
    assert!((st.forward - 0.55).abs() < 1e-6);
    assert_eq!(link.drops.count("truncated"), 1);
}

#[test]
fn realtime_thread_sends_at_rate_and_zeroes_on_silence() {
    let robot = UdpSocket::bind("127.0.0.1:0").unwrap();
    robot.set_read_timeout(Some(std::time::Duration::from_millis(500))).unwrap();
    let link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap(), LinkConfig { rate_hz: 100.0, ..Default::default() }).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let (stx, _srx) = std::sync::mpsc::channel();
    let handle = link.spawn_realtime(rx, stx);
    tx.send(walk(0.4, 0.0, 0.0)).unwrap();
    let start = std::time::Instant::now();
    let mut buf = [0u8; 512];
    let mut log = Vec::new();
    while start.elapsed().as_secs_f64() < 0.6 {
        if let Ok((n, _)) = robot.recv_from(&mut buf) {
            log.push((start.elapsed().as_secs_f64(), HighCmd::decode(&buf[..n]).unwrap().forward_speed));
        }
    }
    drop(tx);
    handle.join().unwrap().unwrap();
    // about 60 packets in 0.6 s at 100 Hz (loose: a loaded CI machine jitters)
    assert!(log.len() >= 20 && log.len() <= 70, "{} packets", log.len());
    assert!(log.iter().any(|(t, f)| *t < 0.15 && (*f - 0.4).abs() < 1e-6));
    // planner silent since the start: zero velocity well after 200 ms
    assert!(log.iter().filter(|(t, _)| *t > 0.35).all(|(_, f)| *f == 0.0), "{log:?}");
    // closing the command channel sends a final zero command
    let (n, _) = robot.recv_from(&mut buf).unwrap();
    assert_eq!(HighCmd::decode(&buf[..n]).unwrap().forward_speed, 0.0);
}
