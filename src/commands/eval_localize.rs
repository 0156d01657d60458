//! `sheepdog eval localize --seed S --duration D [--map MAP.pcd] --json`: the
//! NDT localiser in the loop on seed S's patrol, scored against the
//! simulator's true pose. Without --map the map is built first from another
//! seed's patrol (never the scored run's), and the report says so.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::eval_localize::{build_map, evaluate, read_map_points, write_map, EvalOptions, MapPoses, PeopleSource};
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
    /// Only build the map (needs --write-map), write it and its mapping
    /// report beside it (`MAP.pcd.build.json`, read back by a later --map),
    /// and stop.
    #[arg(long, requires = "write_map")]
    map_only: bool,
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
    /// Whose points are masked before matching: sim-truth (the simulator's
    /// pedestrians within 15 m, standing in for the tracker, which this
    /// evaluation does not run) or none.
    #[arg(long, default_value = "sim-truth", value_parser = ["sim-truth", "none"])]
    people: String,
    /// Where the built map's keyframes lie: mapped (the robot's own
    /// scan-to-map matching and loop closure) or truth (the simulator's
    /// true poses: a perfect map, to tell map error from matching error).
    #[arg(long, default_value = "mapped", value_parser = ["mapped", "truth"])]
    map_poses: String,
    /// Write every sweep's record (time, points, people, NVTL, stage times) here as JSON lines.
    #[arg(long, value_name = "FILE.jsonl")]
    trace: Option<PathBuf>,
    /// Override a field of the localiser's settings (`NdtLocaliserConfig`), e.g. `--set lost_after=2` (repeatable).
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    set: Vec<String>,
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
    let people = if args.people == "none" { PeopleSource::None } else { PeopleSource::SimTruth };
    let poses = if args.map_poses == "truth" { MapPoses::Truth } else { MapPoses::Mapped };
    // Before the mapping run: a bad --set is refused at once.
    let localiser = localiser_config(&args.set)?;
    let scored = scenario(args.seed, args.duration, args.pedestrians)?;
    let (points, source, map_build) = match &args.map {
        Some(path) => {
            let points = read_map_points(path).with_context(|| format!("reading the map {}", path.display()))?;
            // A map this command built says how (its mapping report beside it).
            let built = build_report_path(path);
            let report: Option<sheepdog_mission::eval_localize::MapBuildReport> = match std::fs::read(&built) {
                Ok(bytes) => Some(serde_json::from_slice(&bytes).with_context(|| format!("reading the mapping report {}", built.display()))?),
                Err(_) => None,
            };
            let source = match &report {
                Some(b) => format!("file {} (built from seed {}'s patrol ({:.0} s){})", path.display(), b.seed, b.duration_s, if b.poses == MapPoses::Truth { ", keyframes at the true poses" } else { "" }),
                None => format!("file {}", path.display()),
            };
            (points, source, report)
        }
        None => {
            let map_seed = args.map_seed.unwrap_or(args.seed.wrapping_add(1000));
            anyhow::ensure!(map_seed != args.seed, "--map-seed {map_seed} is the scored run's seed: a map is never built on the run it scores");
            let map_duration = args.map_duration.unwrap_or(args.duration + 10.0);
            eprintln!("eval localize: building the map from seed {map_seed}'s patrol ({map_duration:.0} s) on {}", device.adapter_name());
            let (cloud, built) = build_map(&scenario(map_seed, map_duration, args.pedestrians)?, &device, Default::default(), people, poses)?;
            if let Some(path) = &args.write_map {
                write_map(path, &cloud)?;
                std::fs::write(build_report_path(path), serde_json::to_vec_pretty(&built)?).with_context(|| format!("writing the mapping report beside {}", path.display()))?;
            }
            if args.map_only {
                super::emit_report(&built, None, args.json)?;
                eprintln!("eval localize: map of {} points written (--map-only)", cloud.points.len());
                return Ok(ExitCode::SUCCESS);
            }
            let how = if poses == MapPoses::Truth { ", keyframes at the true poses" } else { "" };
            (cloud.points, format!("built from seed {map_seed}'s patrol ({map_duration:.0} s{how})"), Some(built))
        }
    };
    eprintln!("eval localize: seed {}, {:.0} s on a map of {} points ({source})", args.seed, args.duration, points.len());
    anyhow::ensure!(args.kidnap.iter().all(|t| t.is_finite() && *t >= 0.0) && args.kidnap_distance.is_finite() && args.kidnap_distance > 0.0, "--kidnap times must be non-negative and --kidnap-distance positive");
    let faults = args.kidnap.iter().map(|&t| Fault { kind: FaultKind::Kidnap { distance_m: args.kidnap_distance }, start_s: t, duration_s: 0.0 }).collect();
    let options = EvalOptions { people, localiser };
    let mut report = evaluate(&scored, &points, &device, source, faults, &options)?;
    report.map_build = map_build;
    if let Some(path) = &args.trace {
        write_trace(path, &report.trace).with_context(|| format!("writing the trace {}", path.display()))?;
    }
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
        if let Some(c) = &report.thread_cpu_ms_per_scan {
            println!("  CPU time per scan (the localiser's thread): {:.1} ms median, {:.1} p99", c.median, c.p99);
        }
        println!("  mean error along track {:+.3} m, across {:+.3} m", report.along_track_mean_m, report.cross_track_mean_m);
        if let Some(p) = &report.points_on_people {
            println!("  returns on people: {:.1} % of a sweep on average, {:.1} % at most ({:?} masked)", 100.0 * p.mean, 100.0 * p.max, report.people);
        }
        if let Some(s) = &report.stage_ms {
            println!("  per stage (wall): prepare {:.1} ms median, align {:.1} ms median", s.prepare.median, s.align.median);
            if let (Some(p), Some(a)) = (&s.prepare_cpu, &s.align_cpu) {
                println!("  per stage (thread CPU): prepare {:.1} ms median, align {:.1} ms median", p.median, a.median);
            }
        }
        println!("  {} divergences and {} lost outside the kidnaps", report.divergences_outside_kidnaps, report.lost_outside_kidnaps);
        println!("  {} sweeps, {} divergences; {:.1} ms per scan median, {:.1} p99 ({} on {})", report.sweeps, report.divergences, report.ms_per_scan.median, report.ms_per_scan.p99, report.backend, report.adapter);
    }
    Ok(ExitCode::SUCCESS)
}

/// The per-sweep trace as JSON lines.
fn write_trace(path: &std::path::Path, trace: &[sheepdog_mission::ndt_localiser::SweepTrace]) -> anyhow::Result<()> {
    use std::io::Write;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    for t in trace {
        serde_json::to_writer(&mut f, t)?;
        writeln!(f)?;
    }
    Ok(f.flush()?)
}

/// The localiser's defaults with `FIELD=VALUE` overrides (numbers or booleans).
fn localiser_config(set: &[String]) -> anyhow::Result<sheepdog_mission::NdtLocaliserConfig> {
    let mut v = serde_json::to_value(sheepdog_mission::NdtLocaliserConfig::default())?;
    for kv in set {
        let (k, val) = kv.split_once('=').with_context(|| format!("--set {kv}: expected FIELD=VALUE"))?;
        let obj = v.as_object_mut().context("localiser settings")?;
        anyhow::ensure!(obj.contains_key(k), "--set {kv}: the localiser has no setting {k:?} (it has {})", obj.keys().cloned().collect::<Vec<_>>().join(", "));
        let parsed: serde_json::Value = serde_json::from_str(val).with_context(|| format!("--set {kv}: {val:?} is not a number or boolean"))?;
        obj.insert(k.to_string(), parsed);
    }
    let mut config: sheepdog_mission::NdtLocaliserConfig = serde_json::from_value(v)?;
    config.align = sheepdog_mission::NdtLocaliserConfig::default().align;
    config.apply_align_settings();
    Ok(config)
}

/// Where a built map's mapping report lies: beside the PCD.
fn build_report_path(map: &std::path::Path) -> PathBuf {
    let mut name = map.as_os_str().to_owned();
    name.push(".build.json");
    PathBuf::from(name)
}
