//! The robot's links under attack on loopback: forged Laikago commands and
//! states from another socket, a client that asks for more than the robot
//! allows or goes silent, RS-16 packets duplicated, reordered, replayed,
//! flooded with crafted indices or frozen in azimuth, and LiDAR datagrams
//! from a host other than the sensor. Counters are asserted exactly.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};

use sheepdog_robot_io::laikago::{HighCmd, HighState, LaikagoLink, LinkConfig, VelocityLimits, HIGHLEVEL};
use sheepdog_robot_io::lidar_udp::{Rs16Socket, Rs16UdpConfig};
use sheepdog_robot_io::packets::{PacketError, PeerFilter};
use sheepdog_robot_io::rs16::{MsopPacket, RawReturn, Rs16Decoder, SequenceCheck, Verdict, WireTime, BLOCKS, CHANNELS, MAX_SWEEP_POINTS};
use sheepdog_robot_io::sim::robot::{SimLaikago, SimRobotConfig};
use sheepdog_robot_io::sim::world::{World, WorldSpec};
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

fn bare_world() -> World {
    World::new(WorldSpec { half_extent_m: 50.0, obstacles: vec![], path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] })
}

fn walk(forward: f64, t: f64) -> VelocityCommand {
    VelocityCommand { forward, mode: RobotMode::Walk, stamp: t, ..Default::default() }
}

/// A full-speed walk command on the wire (1.0 = the robot's full scale).
fn forged_command() -> [u8; 92] {
    HighCmd { level_flag: HIGHLEVEL, mode: 2, forward_speed: 1.0, rotate_speed: 0.5, ..Default::default() }.encode()
}

/// Drives the simulated robot at 0.3 m/s through the real link for 3 s;
/// with `attack`, another socket sends 20 forged full-speed commands (and
/// 2 forged states to the link) before each of the first 100 steps.
/// Returns the robot's trajectory and (forged commands dropped, forged states dropped, packets the forger received).
fn drive(attack: bool, configured_client: bool) -> (Vec<[f64; 3]>, u64, u64, usize) {
    let world = bare_world();
    let mut robot = SimLaikago::bind(SimRobotConfig::default(), Pose2::default()).unwrap();
    let mut link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap(), LinkConfig::default()).unwrap();
    if configured_client {
        robot.set_client(link.local_addr().unwrap());
    }
    let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
    forger.set_nonblocking(true).unwrap();
    let state = HighState { forward_speed: 9.0, forward_position: [100.0, 0.0, 0.0], ..Default::default() }.encode();
    let mut path = Vec::new();
    for k in 1..=300 {
        let t = k as f64 * 0.01;
        // The forger starts after the client's first command, so a robot
        // that locks to the first sender has locked to the client.
        if attack && (2..=101).contains(&k) {
            for _ in 0..20 {
                forger.send_to(&forged_command(), robot.local_addr().unwrap()).unwrap();
            }
            for _ in 0..2 {
                forger.send_to(&state, link.local_addr().unwrap()).unwrap();
            }
        }
        robot.step(t, 0.01, &world).unwrap();
        link.receive(t).unwrap();
        if let Some(s) = &link.last_state {
            assert!(s.forward < 1.0, "a forged state reached the link: {s:?}");
        }
        link.command(walk(0.3, t), t);
        link.tick(t).unwrap();
        path.push([robot.pose_world.x, robot.pose_world.y, robot.pose_world.yaw]);
    }
    let mut buf = [0u8; 512];
    let mut answered = 0;
    while forger.recv_from(&mut buf).is_ok() {
        answered += 1;
    }
    assert_eq!(robot.client(), Some(link.local_addr().unwrap()));
    // Every client command obeyed but the last, sent after the final step.
    assert_eq!(robot.commands_received + 1, link.sent);
    (path, robot.drops.count("foreign_sender"), link.drops.count("foreign_sender"), answered)
}

#[test]
fn forged_commands_from_another_socket_do_not_move_the_robot() {
    for configured in [true, false] {
        let (clean, d0, s0, _) = drive(false, configured);
        let (attacked, dropped, states_dropped, answered) = drive(true, configured);
        assert_eq!((d0, s0), (0, 0));
        assert_eq!(dropped, 2000, "every forged command counted (configured client: {configured})");
        assert_eq!(states_dropped, 200, "every forged state counted");
        assert_eq!(answered, 0, "the robot never answers the forger");
        assert_eq!(clean, attacked, "the trajectory is the same, bit for bit (configured client: {configured})");
        // And the robot did move, at the client's 0.3 m/s, straight ahead.
        let end = clean.last().unwrap();
        assert!(end[0] > 0.5 && end[1].abs() < 1e-12 && end[2].abs() < 1e-12, "{end:?}");
    }
}

#[test]
fn the_robot_clamps_commands_to_its_own_limits() {
    let world = bare_world();
    let cfg = SimRobotConfig { limits: VelocityLimits { forward_max_mps: 0.8, yaw_rate_max_rps: 0.5, ..Default::default() }, ..Default::default() };
    let mut robot = SimLaikago::bind(cfg, Pose2::default()).unwrap();
    // A client configured far looser than the robot: 1.0 m/s and 1.5 rad/s go out on the wire.
    let loose = LinkConfig { limits: VelocityLimits { forward_max_mps: 5.0, yaw_rate_max_rps: 5.0, ..Default::default() }, ..Default::default() };
    let mut link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap(), loose).unwrap();
    robot.set_client(link.local_addr().unwrap());
    let mut peak = [0.0f64; 3];
    for k in 1..=300 {
        let t = k as f64 * 0.01;
        robot.step(t, 0.01, &world).unwrap();
        link.receive(t).unwrap();
        link.command(VelocityCommand { yaw_rate: 3.0, ..walk(2.0, t) }, t);
        link.tick(t).unwrap();
        for (p, v) in peak.iter_mut().zip(robot.velocity) {
            *p = p.max(v.abs());
        }
    }
    assert!((robot.velocity[0] - 0.8).abs() < 1e-9, "{:?}", robot.velocity);
    assert!((robot.velocity[2] - 0.5).abs() < 1e-9, "{:?}", robot.velocity);
    assert!(peak[0] <= 0.8 + 1e-9 && peak[2] <= 0.5 + 1e-9, "{peak:?}");
}

#[test]
fn the_robot_stops_on_its_own_when_the_client_goes_silent() {
    let world = bare_world();
    let mut robot = SimLaikago::bind(SimRobotConfig::default(), Pose2::default()).unwrap();
    let mut link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), robot.local_addr().unwrap(), LinkConfig::default()).unwrap();
    robot.set_client(link.local_addr().unwrap());
    for k in 1..=200 {
        let t = k as f64 * 0.01;
        robot.step(t, 0.01, &world).unwrap();
        link.command(walk(0.5, t), t);
        link.tick(t).unwrap();
    }
    assert!((robot.velocity[0] - 0.5).abs() < 1e-9);
    assert_eq!(robot.timeout_stops, 0);
    let x_silent = robot.pose_world.x;
    // The client process dies: nothing more is sent, not even its watchdog's zero.
    for k in 201..=400 {
        robot.step(k as f64 * 0.01, 0.01, &world).unwrap();
    }
    assert_eq!(robot.timeout_stops, 1);
    assert_eq!(robot.velocity[0], 0.0);
    // 0.2 s timeout at 0.5 m/s (the last command, already in effect), then a 0.5 s ramp down at 1 m/s^2.
    let coast = robot.pose_world.x - x_silent;
    assert!((coast - (0.5 * 0.2 + 0.125)).abs() < 0.02, "{coast}");
    // A client that comes back is obeyed again.
    for k in 401..=500 {
        let t = k as f64 * 0.01;
        robot.step(t, 0.01, &world).unwrap();
        link.command(walk(0.5, t), t);
        link.tick(t).unwrap();
    }
    assert!(robot.velocity[0] > 0.4, "{:?}", robot.velocity);
    assert_eq!(robot.timeout_stops, 1);
}

#[test]
fn a_realtime_link_that_cannot_send_returns_its_error() {
    // Broadcast without SO_BROADCAST: every send fails, including the final stop.
    let link = LaikagoLink::bind("127.0.0.1:0".parse().unwrap(), "255.255.255.255:8007".parse().unwrap(), LinkConfig::default()).unwrap();
    let (_tx, rx) = std::sync::mpsc::channel();
    let (stx, _srx) = std::sync::mpsc::channel();
    let start = std::time::Instant::now();
    let r = link.spawn_realtime(rx, stx).join().unwrap();
    assert!(r.is_err() && start.elapsed().as_secs_f64() < 2.0, "{r:?}");
}

#[test]
fn peer_filters() {
    let a: SocketAddr = "192.168.123.10:8007".parse().unwrap();
    let other: SocketAddr = "192.168.123.66:8007".parse().unwrap();
    let mapped: SocketAddr = "[::ffff:192.168.123.10]:8007".parse().unwrap();
    assert!(PeerFilter::Addr(a).check(a).is_ok());
    assert!(PeerFilter::Addr(a).check(mapped).is_ok());
    assert_eq!(PeerFilter::Addr(a).check(other), Err(PacketError::ForeignSender { from: other }));
    assert!(PeerFilter::Addr(a).check("192.168.123.10:9999".parse().unwrap()).is_err(), "the port counts too");
    assert!(PeerFilter::Ip(a.ip()).check("192.168.123.10:9999".parse().unwrap()).is_ok());
    assert!(PeerFilter::Any.check(other).is_ok());
    assert_eq!(PeerFilter::ip(None), PeerFilter::Any);
    assert_eq!(PacketError::ForeignSender { from: other }.kind(), "foreign_sender");
}

// ---- RS-16 ----

/// A packet: `index`, header time `t`, block azimuths from `az0` in steps
/// of `step` (0.01 deg), a 5 m return on every laser of every firing.
fn packet(index: u32, t: f64, az0: u32, step: u32) -> Vec<u8> {
    let mut p = MsopPacket { time: WireTime::from_secs(1_600_000_000.0 + t), index, ..Default::default() };
    for b in 0..BLOCKS {
        p.blocks[b].azimuth = ((az0 + step * b as u32) % 36000) as u16;
        p.blocks[b].firings = [[RawReturn { distance: 1000, intensity: 9 }; CHANNELS]; 2];
    }
    p.to_bytes()
}

/// `revs` revolutions of a spinning sensor: 150 packets each, 20 cdeg per block.
fn spinning(revs: u32) -> Vec<Vec<u8>> {
    (0..150 * revs).map(|i| packet(i, i as f64 * 0.001332, (i * 240) % 36000, 20)).collect()
}

fn decode_all(packets: &[Vec<u8>]) -> (Rs16Decoder, Vec<usize>, u64) {
    let mut dec = Rs16Decoder::default();
    let mut sweeps = Vec::new();
    let mut errors = 0;
    for p in packets {
        if dec.push_packet(p, &mut sweeps).is_err() {
            errors += 1;
        }
    }
    (dec, sweeps.iter().map(|s| s.points.len()).collect(), errors)
}

#[test]
fn sequence_verdicts_use_signed_wraparound_after_validation() {
    let mut s = SequenceCheck::default();
    let t = |i: u32| packet(i, i as f64 * 0.001, 0, 20);
    assert_eq!(s.check(&t(u32::MAX - 1)), Ok(Verdict::Accept));
    assert_eq!(s.check(&t(u32::MAX)), Ok(Verdict::Accept));
    assert_eq!(s.check(&packet(0, 0.01, 0, 20)), Ok(Verdict::Accept), "u32 wrap is the next packet");
    assert_eq!(s.check(&packet(0, 0.01, 0, 20)), Ok(Verdict::Duplicate));
    assert_eq!(s.check(&packet(4, 0.02, 0, 20)), Ok(Verdict::Gap(3)));
    assert_eq!(s.check(&packet(2, 0.015, 0, 20)), Ok(Verdict::Stale), "a late arrival from the gap");
    assert_eq!(s.check(&t(u32::MAX)), Ok(Verdict::Stale), "behind across the wrap");
    // Invalid packets are errors and change nothing.
    let mut bad = packet(5, 0.03, 0, 20);
    bad[0] = 0;
    assert_eq!(s.check(&bad), Err(PacketError::BadHeader));
    assert_eq!(s.check(&bad[..100]).unwrap_err().kind(), "truncated");
    assert_eq!(s.check(&packet(5, 0.03, 0, 20)), Ok(Verdict::Accept));
    // A crafted index far ahead is a resync, not two billion lost packets.
    assert_eq!(s.check(&packet(2_000_000_005, 0.04, 0, 20)), Ok(Verdict::Resync));
    // ... unless its clock says it is old: replayed.
    assert_eq!(s.check(&packet(5, 0.0, 0, 20)), Ok(Verdict::Stale));
    // A sensor restart: the index starts over, the clock goes on.
    assert_eq!(s.check(&packet(0, 1.0, 0, 20)), Ok(Verdict::Resync));
    assert_eq!(s.check(&packet(1, 1.001, 0, 20)), Ok(Verdict::Accept));
    assert_eq!((s.accepted, s.duplicates, s.stale, s.lost, s.late, s.resyncs), (8, 1, 3, 2, 1, 2));
}

#[test]
fn duplicated_packets_are_dropped_and_make_no_sweeps() {
    let clean = spinning(10);
    let (dec, sweeps, errors) = decode_all(&clean);
    assert_eq!(errors, 0);
    assert_eq!(sweeps.len(), 9, "nine wraps in ten revolutions");
    assert!(sweeps.iter().all(|&n| n == 150 * BLOCKS * 32), "{sweeps:?}");
    assert_eq!(dec.sequence.lost, 0);
    // Every packet twice: 1500 duplicates, the same sweeps, nothing lost.
    let doubled: Vec<Vec<u8>> = clean.iter().flat_map(|p| [p.clone(), p.clone()]).collect();
    let (dec, sweeps2, errors) = decode_all(&doubled);
    assert_eq!((errors, dec.sequence.duplicates, dec.sequence.lost), (1500, 1500, 0));
    assert_eq!(sweeps2, sweeps);
}

#[test]
fn reordered_and_replayed_packets_are_dropped_and_counted() {
    let mut pk = spinning(4);
    pk.swap(100, 101);
    pk.remove(300);
    pk.remove(300);
    // An attacker replays the first 150 packets (one old revolution) at the end.
    let replay: Vec<Vec<u8>> = pk[..150].to_vec();
    pk.extend(replay);
    let (dec, sweeps, errors) = decode_all(&pk);
    let s = &dec.sequence;
    // 101 arrives before 100: a gap of one, then 100 late. 300 and 301 lost.
    assert_eq!((s.lost, s.late, s.stale, s.duplicates), (2, 1, 151, 0));
    assert_eq!(errors, 151);
    assert_eq!(sweeps.len(), 3, "no ghost sweep from the replay");
}

#[test]
fn small_backward_steps_do_not_cut_a_sweep_but_a_real_wrap_does() {
    let seq = [(0, 30000), (1, 29000), (2, 35000), (3, 100)];
    let mut dec = Rs16Decoder::default();
    let mut sweeps = Vec::new();
    for (k, (i, az)) in seq.iter().enumerate() {
        dec.push_packet(&packet(*i, k as f64 * 0.002, *az, 20), &mut sweeps).unwrap();
    }
    assert_eq!(sweeps.len(), 1);
    assert_eq!(sweeps[0].points.len(), 3 * BLOCKS * 32);
}

#[test]
fn a_frozen_azimuth_makes_capped_sweeps_not_one_huge_one() {
    // 2000 packets at one azimuth: 768,000 points, never a wrap.
    let pk: Vec<Vec<u8>> = (0..2000).map(|i| packet(i, i as f64 * 0.001332, 1000, 0)).collect();
    let (mut dec, sweeps, errors) = decode_all(&pk);
    assert_eq!(errors, 0);
    let per_block = 32;
    let blocks_per_sweep = MAX_SWEEP_POINTS / per_block;
    assert_eq!(sweeps.len(), (2000 * BLOCKS - 1) / blocks_per_sweep);
    assert!(sweeps.iter().all(|&n| n == MAX_SWEEP_POINTS), "{sweeps:?}");
    assert_eq!(dec.capped_sweeps, sweeps.len() as u64);
    let rest = dec.flush().unwrap().points.len();
    assert_eq!(rest + sweeps.len() * MAX_SWEEP_POINTS, 2000 * BLOCKS * per_block);
}

#[test]
fn lidar_udp_config_reads_from_toml_with_defaults() {
    let c: Rs16UdpConfig = toml::from_str("bind_ip = \"192.168.1.102\"\nsensor_ip = \"192.168.1.200\"\n").unwrap();
    assert_eq!(c.bind_ip, IpAddr::V4(Ipv4Addr::new(192, 168, 1, 102)));
    assert_eq!(c.sensor_ip, Some(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 200))));
    assert_eq!((c.msop_port, c.difop_port), (6699, 7788));
    let d: Rs16UdpConfig = toml::from_str("").unwrap();
    assert_eq!(d, Rs16UdpConfig::default());
    assert!(d.bind_ip.is_loopback() && d.sensor_ip.is_none());
}

#[test]
fn lidar_socket_takes_only_the_sensor() {
    let cfg = Rs16UdpConfig { bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST), msop_port: 0, difop_port: 0, sensor_ip: Some(IpAddr::V4(Ipv4Addr::new(127, 0, 0, 2))) };
    let mut sock = Rs16Socket::bind(&cfg).unwrap();
    let (msop, _) = sock.local_addrs().unwrap();
    assert_eq!(msop.ip(), IpAddr::V4(Ipv4Addr::LOCALHOST), "bound to the configured interface, not 0.0.0.0");
    let sensor = UdpSocket::bind("127.0.0.2:0").unwrap();
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    for i in 0..10 {
        sensor.send_to(&packet(i, 0.0, 0, 20), msop).unwrap();
        intruder.send_to(&packet(i + 100, 0.0, 0, 20), msop).unwrap();
        intruder.send_to(&packet(i + 200, 0.0, 0, 20), msop).unwrap();
    }
    let mut got = Vec::new();
    let mut buf = vec![0u8; 2048];
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while (got.len() < 10 || sock.drops.total() < 20) && std::time::Instant::now() < deadline {
        sock.poll(&mut buf, |_, p| {
            got.push(u32::from_be_bytes([p[1242], p[1243], p[1244], p[1245]]));
            Ok(())
        })
        .unwrap();
    }
    assert_eq!(got, (0..10).collect::<Vec<u32>>());
    assert_eq!(sock.drops.count("foreign_sender"), 20);
}
