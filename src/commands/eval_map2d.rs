//! `sheepdog eval map2d --clf LOG.clf[.bz2] --relations FILE --json`: the
//! NDT mapper in 2D (scan-to-map, loop closure, pose graph) over a real
//! Radish laser log, scored with the relations metric of Kuemmerle et al.
//! (2009) against the log's ground-truth relations.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::carmen::{read_flaser, read_relations};
use sheepdog_localization::relations::{score_relations, RelationsScore};
use sheepdog_localization::slam2d::{map_log, Slam2dConfig, Slam2dReport};

#[derive(clap::Args)]
pub struct Map2dArgs {
    /// The CARMEN log (`.clf` or `.clf.bz2`).
    #[arg(long, value_name = "LOG.clf[.bz2]")]
    clf: PathBuf,
    /// The relations file (`t1 t2 x y z roll pitch yaw`).
    #[arg(long, value_name = "FILE")]
    relations: PathBuf,
    /// Only the first N scans (0: all).
    #[arg(long, default_value_t = 0)]
    scans: usize,
    /// Score only the relations that start at or after this log time (s):
    /// the part of a log not tuned on.
    #[arg(long, value_name = "T")]
    score_from: Option<f64>,
    /// Without loop closure (scan-to-map odometry only).
    #[arg(long)]
    no_loops: bool,
    /// auto | gpu | cpu (the NDT scorer's backend; default cpu: 2D scans are small).
    #[arg(long, default_value = "cpu")]
    backend: String,
    /// Print the report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also write the JSON report here (e.g. benches/results/eval-map2d-aces-cpu.json).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Write the trajectory (time x y yaw per line) here.
    #[arg(long, value_name = "FILE.txt")]
    trajectory: Option<PathBuf>,
}

#[derive(Serialize)]
struct Map2dReport {
    log: String,
    /// Relations scored from this log time on (None: all).
    score_from_s: Option<f64>,
    #[serde(flatten)]
    score: RelationsScore,
    /// The raw odometry scored the same way, for scale.
    odometry: RelationsScore,
    mapping: Slam2dReport,
    seconds: f64,
    backend: String,
    adapter: String,
}

pub fn run(args: Map2dArgs) -> anyhow::Result<ExitCode> {
    let device = Device::new(BackendKind::resolve(Some(&args.backend))?)?;
    let mut scans = read_flaser(&args.clf)?;
    if args.scans > 0 {
        scans.truncate(args.scans);
    }
    let mut relations = read_relations(&args.relations)?;
    if let Some(t) = args.score_from {
        relations.retain(|r| r.t1 >= t);
    }
    let mut config = Slam2dConfig::default();
    if args.no_loops {
        config.loop_min_gap = usize::MAX;
    }
    eprintln!("eval map2d: {} scans, {} relations, mapping on {}", scans.len(), relations.len(), device.adapter_name());
    let started = Instant::now();
    let (trajectory, mapping) = map_log(&scans, &device, config)?;
    let seconds = started.elapsed().as_secs_f64();
    let odometry: Vec<(f64, [f64; 3])> = scans.iter().map(|s| (s.time_s, s.odom)).collect();
    let report = Map2dReport {
        log: args.clf.display().to_string(),
        score_from_s: args.score_from,
        score: score_relations(&trajectory, &relations, 1e-3),
        odometry: score_relations(&odometry, &relations, 1e-3),
        mapping,
        seconds,
        backend: device.backend_name().into(),
        adapter: device.adapter_name(),
    };
    if let Some(path) = &args.trajectory {
        let text: String = trajectory.iter().map(|(t, p)| format!("{t:.6} {:.5} {:.5} {:.6}\n", p[0], p[1], p[2])).collect();
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if !super::emit_report(&report, args.out.as_deref(), args.json)? {
        let (s, o) = (&report.score, &report.odometry);
        println!("{}: {} relations scored ({} unmatched)", report.log, s.relations, s.unmatched);
        println!("  NDT mapping: translation {:.4} +- {:.4} m, rotation {:.3} +- {:.3} deg", s.translation_error_m.mean, s.translation_error_m.std, s.rotation_error_deg.mean, s.rotation_error_deg.std);
        println!("  odometry:    translation {:.4} +- {:.4} m, rotation {:.3} +- {:.3} deg", o.translation_error_m.mean, o.translation_error_m.std, o.rotation_error_deg.mean, o.rotation_error_deg.std);
        let m = &report.mapping;
        println!("  {} keyframes, {} failed matches, {} loop closures of {} candidates, {:.1} s", m.keyframes, m.failed_matches, m.loop_closures, m.loop_candidates, seconds);
    }
    Ok(ExitCode::SUCCESS)
}
