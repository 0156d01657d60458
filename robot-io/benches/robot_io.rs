//! robot-io benchmarks, printed as a table and written to
//! benches/results/robot-io.json:
//! - RS-16 packet decoding (one core) against the sensor's real rate
//!   (750 packets/s x 384 returns = 288,000 points/s) and against the
//!   machine's ceiling of merely reading every distance field;
//! - the simulator with 100 pedestrians and the LiDAR at 10 Hz against
//!   real time.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::rs16::{Rs16Decoder, PACKET_LEN};
use sheepdog_robot_io::sim::lidar::{SimLidar, SimLidarConfig};
use sheepdog_robot_io::sim::peds::{Crowd, CrowdConfig};
use sheepdog_robot_io::sim::world::{World, WorldSpec};
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
use sheepdog_robot_io::types::Pose2;

const REAL_POINTS_PER_S: f64 = 750.0 * 384.0;

fn main() {
    // Realistic packets: one second of the simulated sensor on the campus.
    let world = World::new(WorldSpec::default());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let crowd = Crowd::new(CrowdConfig { count: 100, ..Default::default() }, &world, &mut rng).expect("built-in crowd");
    let mut lidar = SimLidar::new(SimLidarConfig::default());
    let mut packets: Vec<[u8; PACKET_LEN]> = Vec::new();
    lidar.emit(1.0, Pose2 { x: 0.0, y: -2.0, yaw: 1.57 }, &world, &crowd.peds, &mut rng, &mut packets);
    let returns: usize = packets.len() * 384;

    // Decode: repeat the second of traffic until ~1.5 s of wall time.
    let mut dec = Rs16Decoder::default();
    let mut sweeps = Vec::new();
    let mut points = 0u64;
    let t0 = Instant::now();
    let mut reps = 0;
    while t0.elapsed().as_secs_f64() < 1.5 {
        for p in &packets {
            dec.push_packet(p, &mut sweeps).expect("valid packet");
        }
        for s in sweeps.drain(..) {
            points += s.points.len() as u64;
        }
        reps += 1;
    }
    let dt = t0.elapsed().as_secs_f64();
    let packets_per_s = (reps * packets.len()) as f64 / dt;
    let returns_per_s = packets_per_s * 384.0;
    let valid_points_per_s = points as f64 / dt;

    // Ceiling: read every distance field and nothing else.
    let t1 = Instant::now();
    let mut sum = 0u64;
    let mut creps = 0;
    while t1.elapsed().as_secs_f64() < 0.5 {
        for p in &packets {
            for b in 0..12 {
                let o = 42 + b * 100 + 4;
                for c in 0..32 {
                    sum = sum.wrapping_add(u16::from_be_bytes([p[o + 3 * c], p[o + 3 * c + 1]]) as u64);
                }
            }
        }
        creps += 1;
    }
    let ceiling_returns_per_s = (creps * returns) as f64 / t1.elapsed().as_secs_f64();
    std::hint::black_box(sum);

    // Simulator: 100 pedestrians, LiDAR at 10 Hz, cameras at 10 Hz.
    let scn = Scenario { duration_s: 30.0, crowd: CrowdConfig { count: 100, ..Default::default() }, ..Default::default() };
    // The world stepped under a constant slow walk (the control loop's own
    // cost is measured by `sheepdog sim`).
    let mut sim = Sim::new(&scn).expect("sim");
    let wall = std::time::Instant::now();
    let cmd = VelocityCommand { forward: 0.2, mode: RobotMode::Walk, ..Default::default() };
    for _ in 0..(scn.duration_s / scn.step_s).round() as u64 {
        let c = VelocityCommand { stamp: sim.truth().time_s, ..cmd };
        sim.step(scn.step_s, &c).expect("sim step");
    }
    let rep = sim.report(wall.elapsed().as_secs_f64());

    let rows = vec![
        ("rs16 decode returns/s (1 core)", returns_per_s, REAL_POINTS_PER_S, "real RS-16 rate"),
        ("rs16 decode valid points/s", valid_points_per_s, REAL_POINTS_PER_S, "real RS-16 rate"),
        ("rs16 decode vs read-only ceiling", returns_per_s, ceiling_returns_per_s, "distance-field read"),
        ("sim 100 peds, sim s per wall s", rep.realtime_factor, 1.0, "real time"),
    ];
    println!("{:<36} {:>14} {:>14} {:>9}  peer", "benchmark", "ours", "peer", "ratio");
    for (name, ours, peer, what) in &rows {
        println!("{:<36} {:>14.0} {:>14.0} {:>8.2}x  {}", name, ours, peer, ours / peer, what);
    }
    let json = serde_json::json!({
        "rs16_decode": {
            "packets_per_s": packets_per_s,
            "returns_per_s": returns_per_s,
            "valid_points_per_s": valid_points_per_s,
            "real_sensor_points_per_s": REAL_POINTS_PER_S,
            "ratio_to_real_rate": returns_per_s / REAL_POINTS_PER_S,
            "read_only_ceiling_returns_per_s": ceiling_returns_per_s,
            "fraction_of_ceiling": returns_per_s / ceiling_returns_per_s,
            "target_ratio": 20.0,
        },
        "sim_100_pedestrians": {
            "sim_seconds": rep.sim_seconds,
            "wall_seconds": rep.wall_seconds,
            "realtime_factor": rep.realtime_factor,
            "lidar_sweeps": rep.lidar_sweeps,
            "camera_frames": rep.camera_frames,
            "target_realtime_factor": 10.0,
        },
        "cores": 1,
    });
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../benches/results");
    if let Err(e) = std::fs::create_dir_all(&out).and_then(|_| std::fs::write(out.join("robot-io.json"), serde_json::to_string_pretty(&json).unwrap_or_default())) {
        eprintln!("could not write {}: {e}", out.display());
    } else {
        eprintln!("wrote {}", out.join("robot-io.json").display());
    }
}
