//! `sheepdog eval localize --seed S --duration D [--map MAP.pcd] --json`: the
//! NDT localiser in the loop on seed S's patrol, scored against the
//! simulator's true pose. Without --map the map is built first from another
//! seed's patrol (never the scored run's), and the report says so.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::eval_localize::{build_map, evaluate, read_map_points, write_map};
use sheepdog_robot_io::sim::{Fault, FaultKind, Scenario};

#[derive(clap::Args)]
pub struct LocalizeArgs {
    /// The scored run's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds of the scored run.
    #[arg(long, default_value_t = 600.0)]
    duration: f64,
    /// The map (PCD); without it one is built from --map-seed's patrol.
    #[arg(long, value_name = "MAP.pcd")]
    map: Option<PathBuf>,
    /// The seed of the mapping run (default: --seed + 1000; must differ from --seed).
    #[arg(long)]
    map_seed: Option<u64>,
    /// Simulated seconds of the mapping run (default: the scored run's plus 10 s, so the map covers its route).
    #[arg(long)]
    map_duration: Option<f64>,
    /// Write the built map here as PCD.
    #[arg(long, value_name = "MAP.pcd")]
    write_map: Option<PathBuf>,
    /// Number of simulated pedestrians (both runs).
    #[arg(long)]
    pedestrians: Option<usize>,
    /// Carry the robot away at this time (seconds; repeatable).
    #[arg(long, value_name = "T")]
    kidnap: Vec<f64>,
    /// How far a kidnap carries it, metres.
    #[arg(long, default_value_t = 5.0)]
    kidnap_distance: f64,
    /// auto | gpu | cpu (the NDT scorer's backend).
    #[arg(long)]
    backend: Option<String>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Also write the JSON report here.
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

fn scenario(seed: u64, duration_s: f64, pedestrians: Option<usize>) -> anyhow::Result<Scenario> {
    anyhow::ensure!(duration_s.is_finite() && duration_s > 0.0, "durations must be positive numbers of seconds");
    let mut scn = Scenario { seed, duration_s, ..Default::default() };
    if let Some(n) = pedestrians {
        scn.crowd.count = n;
    }
    scn.validate().map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    Ok(scn)
}

pub fn run(args: LocalizeArgs) -> anyhow::Result<ExitCode> {
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let scored = scenario(args.seed, args.duration, args.pedestrians)?;
    let (points, source, map_build) = match &args.map {
        Some(path) => (read_map_points(path).with_context(|| format!("reading the map {}", path.display()))?, format!("file {}", path.display()), None),
        None => {
            let map_seed = args.map_seed.unwrap_or(args.seed.wrapping_add(1000));
            anyhow::ensure!(map_seed != args.seed, "--map-seed {map_seed} is the scored run's seed: a map is never built on the run it scores");
            let map_duration = args.map_duration.unwrap_or(args.duration + 10.0);
            eprintln!("eval localize: building the map from seed {map_seed}'s patrol ({map_duration:.0} s) on {}", device.adapter_name());
            let (cloud, built) = build_map(&scenario(map_seed, map_duration, args.pedestrians)?, &device, Default::default())?;
            if let Some(path) = &args.write_map {
                write_map(path, &cloud)?;
            }
            (cloud.points, format!("built from seed {map_seed}'s patrol ({map_duration:.0} s)"), Some(built))
        }
    };
    eprintln!("eval localize: seed {}, {:.0} s on a map of {} points ({source})", args.seed, args.duration, points.len());
    anyhow::ensure!(args.kidnap.iter().all(|t| t.is_finite() && *t >= 0.0) && args.kidnap_distance.is_finite() && args.kidnap_distance > 0.0, "--kidnap times must be non-negative and --kidnap-distance positive");
    let faults = args.kidnap.iter().map(|&t| Fault { kind: FaultKind::Kidnap { distance_m: args.kidnap_distance }, start_s: t, duration_s: 0.0 }).collect();
    let mut report = evaluate(&scored, &points, &device, source, faults)?;
    report.map_build = map_build;
    if !super::emit_report(&report, args.out.as_deref(), args.json)? {
        println!("localisation, seed {} over {:.0} s ({:.1} m walked), map {} points ({})", report.seed, report.duration_s, report.robot_distance_m, report.map_points, report.map_source);
        println!("  RMSE {:.3} m, yaw RMSE {:.3} deg, max {:.3} m (raw odometry max {:.3} m)", report.rmse_m, report.yaw_rmse_deg, report.max_error_m, report.odometry_max_error_m);
        if let Some(b) = &report.map_build {
            println!("  mapping run: {} loop closures of {} candidates; keyframes {:.3} m mean / {:.3} m max from the truth before loop closure, {:.3} / {:.3} after", b.loop_closures, b.loop_candidates, b.keyframe_error_before_loops_m[0], b.keyframe_error_before_loops_m[1], b.keyframe_error_after_loops_m[0], b.keyframe_error_after_loops_m[1]);
            println!("  mapping run: {} keyframes from {} sweeps, its poses at most {:.3} m / {:.2} deg from the truth (raw odometry {:.3} m at its end)", b.keyframes, b.sweeps, b.max_pose_error_m, b.max_yaw_error_deg, b.final_odometry_error_m);
        }
        for k in &report.kidnaps {
            let f = |v: Option<f64>| v.map_or("never".to_string(), |t| format!("after {t:.1} s"));
            println!("  kidnap at {:.0} s ({:.1} m): noticed {}, recovered {}", k.at_s, k.distance_m, f(k.detected_after_s), f(k.recovered_after_s));
        }
        println!("  lost {} times, {} re-localisations, {} of {} kidnaps recovered in time", report.lost, report.recoveries, report.kidnaps_recovered, report.kidnaps.len());
        if let Some(c) = &report.cpu_ms_per_scan {
            println!("  CPU time per scan (all threads): {:.1} ms median, {:.1} p99", c.median, c.p99);
        }
        println!("  {} sweeps, {} divergences; {:.1} ms per scan median, {:.1} p99 ({} on {})", report.sweeps, report.divergences, report.ms_per_scan.median, report.ms_per_scan.p99, report.backend, report.adapter);
    }
    Ok(ExitCode::SUCCESS)
}
