//! Property tests over hostile values: any f64 (NaN, infinities, negative,
//! huge) in the link, robot and crowd configurations never panics the code
//! that uses them and never lets a command out beyond a finite limit; any
//! stream of RS-16 packets (indices jumping anywhere, times anywhere,
//! corrupted bytes) never panics the sequence check or the decoder, keeps
//! its counters consistent and never makes a sweep over the cap.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::laikago::{CommandScheduler, FullScale, LinkConfig, VelocityLimits};
use sheepdog_robot_io::rs16::{MsopPacket, RawReturn, Rs16Decoder, WireTime, BLOCKS, CHANNELS, MAX_SWEEP_POINTS};
use sheepdog_robot_io::sim::peds::{Crowd, CrowdConfig};
use sheepdog_robot_io::sim::robot::{SimLaikago, SimRobotConfig};
use sheepdog_robot_io::sim::world::{World, WorldSpec};
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

fn fuzz_cases() -> u32 {
    std::env::var("SHEEPDOG_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(0.0), Just(-0.0), Just(1e300), -10.0..10.0f64, -1e12..1e12f64]
}

fn limits() -> impl Strategy<Value = VelocityLimits> {
    (any_f64(), any_f64(), any_f64(), any_f64(), any_f64()).prop_map(|(a, b, c, d, e)| VelocityLimits { forward_max_mps: a, backward_max_mps: b, side_max_mps: c, yaw_rate_max_rps: d, body_height_max_m: e })
}

fn full_scale() -> impl Strategy<Value = FullScale> {
    (any_f64(), any_f64(), any_f64(), any_f64()).prop_map(|(a, b, c, d)| FullScale { forward_mps: a, side_mps: b, yaw_rate_rps: c, body_height_m: d })
}

/// A limit as the code applies it: 0 unless finite and positive.
fn applied(l: f64) -> f64 {
    if l.is_finite() && l > 0.0 { l } else { 0.0 }
}

fn bare_world(h: f64) -> World {
    World::new(WorldSpec { half_extent_m: h, obstacles: vec![], path_points: vec![[0.0, 0.0], [3.0, 1.0]], patrol: vec![[0.0, 0.0]] })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]

    #[test]
    fn any_link_config_clamps_within_finite_limits(rate in any_f64(), watchdog in any_f64(), lim in limits(), fs in full_scale(), cmd in (any_f64(), any_f64(), any_f64(), any_f64())) {
        let config = LinkConfig { rate_hz: rate, watchdog_s: watchdog, limits: lim, full_scale: fs };
        let _ = config.validate();
        let mut s = CommandScheduler::new(config);
        let c = VelocityCommand { forward: cmd.0, side: cmd.1, yaw_rate: cmd.2, body_height: cmd.3, mode: RobotMode::Walk, stamp: 0.0 };
        s.set_command(c, 0.0);
        for k in 0..30 {
            let now = k as f64 * 0.01;
            let e = s.effective(now);
            prop_assert!(e.forward.is_finite() && e.side.is_finite() && e.yaw_rate.is_finite());
            prop_assert!(e.forward <= applied(lim.forward_max_mps) && e.forward >= -applied(lim.backward_max_mps), "{e:?} {lim:?}");
            prop_assert!(e.side.abs() <= applied(lim.side_max_mps) && e.yaw_rate.abs() <= applied(lim.yaw_rate_max_rps));
            if let Some(w) = s.poll(now) {
                for v in [w.forward_speed, w.side_speed, w.rotate_speed, w.body_height] {
                    prop_assert!(v.is_nan() || v.abs() <= 1.0, "{w:?}");
                }
            }
        }
        // The watchdog always trips within its 2 s ceiling.
        prop_assert_eq!(s.effective(2.5).forward, 0.0);
    }

    #[test]
    fn any_robot_config_steps_without_panicking(latency in any_f64(), acc in any_f64(), yaw_acc in any_f64(), radius in any_f64(), timeout in any_f64(), lim in limits(), fs in full_scale()) {
        let cfg = SimRobotConfig { latency_s: latency, max_accel_mps2: acc, max_yaw_accel_rps2: yaw_acc, radius_m: radius, command_timeout_s: timeout, limits: lim, full_scale: fs, ..SimRobotConfig::default() };
        let _ = cfg.validate();
        let world = bare_world(20.0);
        let mut robot = SimLaikago::bind(cfg, Pose2::default()).unwrap();
        let client = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let cmd = sheepdog_robot_io::laikago::HighCmd { mode: 2, forward_speed: 1.0, side_speed: -1.0, rotate_speed: 1.0, ..Default::default() }.encode();
        for k in 1..=30 {
            client.send_to(&cmd, robot.local_addr().unwrap()).unwrap();
            robot.step(k as f64 * 0.01, 0.01, &world).unwrap();
            let v = robot.velocity;
            prop_assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
            prop_assert!(v[0].abs() <= applied(lim.forward_max_mps).max(applied(lim.backward_max_mps)) + 1e-9, "{v:?}");
        }
    }

    #[test]
    fn any_crowd_config_is_refused_or_steps(walk in (any_f64(), any_f64()), stand in (any_f64(), any_f64()), fraction in any_f64(), h in any_f64(), relax in any_f64()) {
        let mut cfg = CrowdConfig { count: 6, walk_s: [walk.0, walk.1], stand_s: [stand.0, stand.1], group_fraction: fraction, ..Default::default() };
        cfg.params.relaxation_s = relax;
        let world = bare_world(h);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        match Crowd::new(cfg.clone(), &world, &mut rng) {
            Err(e) => prop_assert!(cfg.validate().is_err() && e.to_string().contains("crowd."), "{e}"),
            Ok(mut crowd) => {
                for k in 1..=20 {
                    crowd.step(k as f64 * 0.5, 0.5, &world, Some(([0.0, 0.0], 0.35)), &mut rng);
                }
            }
        }
    }

    #[test]
    fn any_packet_stream_keeps_counters_consistent(steps in proptest::collection::vec((any::<i32>(), -2.0..2.0f64, any::<u16>(), 0u8..4, any::<usize>()), 1..120)) {
        let mut dec = Rs16Decoder::default();
        let mut sweeps = Vec::new();
        let (mut index, mut t) = (0u32, 1_600_000_000.0f64);
        let mut valid = 0u64;
        for (di, dt, az, mode, at) in steps {
            // Mostly the next packet; sometimes a jump anywhere, a repeat, a step back.
            index = match mode { 0 => index.wrapping_add(1), 1 => index.wrapping_add(di as u32), 2 => index, _ => index.wrapping_sub(1) };
            t += dt * 1e-3;
            let mut p = MsopPacket { time: WireTime::from_secs(t), index, ..Default::default() };
            for b in 0..BLOCKS {
                p.blocks[b].azimuth = (az as u32 % 36000) as u16;
                p.blocks[b].firings = [[RawReturn { distance: 800, intensity: 1 }; CHANNELS]; 2];
            }
            let mut bytes = p.to_bytes();
            let mut time_only = false;
            if at % 7 == 0 {
                let i = at % bytes.len();
                bytes[i] ^= 0x5A;
                time_only = (20..30).contains(&i);
            }
            // Structurally valid: what the strict decoder takes, or a packet whose
            // only damage is its clock (the driver keeps those, extrapolating time).
            let structural = MsopPacket::decode(&bytes).is_ok() || time_only;
            let before = (dec.sequence.accepted, dec.sequence.duplicates, dec.sequence.stale);
            let r = dec.push_packet(&bytes, &mut sweeps);
            let after = (dec.sequence.accepted, dec.sequence.duplicates, dec.sequence.stale);
            let moved = (after.0 - before.0) + (after.1 - before.1) + (after.2 - before.2);
            prop_assert_eq!(moved, u64::from(structural), "one verdict per valid packet, none for an invalid one");
            prop_assert_eq!(r.is_ok(), after.0 == before.0 + 1);
            valid += u64::from(structural);
        }
        let s = &dec.sequence;
        prop_assert_eq!(s.accepted + s.duplicates + s.stale, valid);
        prop_assert!(s.late <= s.stale);
        prop_assert!(sweeps.iter().all(|sw| sw.points.len() <= MAX_SWEEP_POINTS));
    }
}
