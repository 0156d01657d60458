//! `sheepdog map --record RUN.mcap -o MAP.pcd [--start x,y,yaw] [--json]`:
//! a map from a recording (`sheepdog sim --record` or a real run): the
//! recorded RS-16 packets through the same driver, the recorded robot
//! state as odometry, scan-to-map NDT with keyframes and loop closure; the
//! map written as binary PCD.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::map_builder::map_recording;
use sheepdog_mission::RobotConfig;
use sheepdog_robot_io::types::Pose2;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (MCAP).
    #[arg(long, value_name = "RUN.mcap")]
    record: PathBuf,
    /// The map to write (binary PCD).
    #[arg(short, long, value_name = "MAP.pcd")]
    out: PathBuf,
    /// The start pose x,y,yaw (m, m, rad; default: the recording's first true pose, else the origin).
    #[arg(long, allow_hyphen_values = true, value_name = "x,y,yaw")]
    start: Option<String>,
    /// Without loop closure (scan-to-map odometry only).
    #[arg(long)]
    no_loops: bool,
    /// auto | gpu | cpu (the NDT scorer's backend).
    #[arg(long)]
    backend: Option<String>,
    /// Print the mapping report as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_start(s: &str) -> anyhow::Result<Pose2> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>().with_context(|| format!("--start {s}: {x:?} is not a number"))).collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(v.len() == 3 && v.iter().all(|x| x.is_finite()), "--start {s}: expected three finite numbers x,y,yaw");
    Ok(Pose2 { x: v[0], y: v[1], yaw: v[2] })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let start = args.start.as_deref().map(parse_start).transpose()?;
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let mut config = sheepdog_localization::MappingConfig::default();
    if args.no_loops {
        config.loop_min_gap = 0;
    }
    let (builder, mut report) = map_recording(&args.record, &device, start, RobotConfig::default().robot_from_lidar(), config).with_context(|| format!("mapping {}", args.record.display()))?;
    report.points = builder.write(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("map {}: {} points, {} keyframes from {} sweeps ({} matches kept the odometry), {} loop closures of {} candidates", args.out.display(), report.points, report.keyframes, report.sweeps, report.failed_matches, report.loop_closures, report.loop_candidates);
        if let (Some(b), Some(a)) = (report.keyframe_error_before_loops_m, report.keyframe_error_after_loops_m) {
            println!("  keyframes against the recorded truth: mean {:.3} m, max {:.3} m before loop closure; mean {:.3} m, max {:.3} m after", b[0], b[1], a[0], a[1]);
        }
    }
    Ok(ExitCode::SUCCESS)
}
