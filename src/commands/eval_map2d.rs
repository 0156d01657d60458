//! `sheepdog eval map2d --clf LOG.clf[.bz2] [--relations FILE] --json`:
//! the 2D graph-SLAM mapper (scan-to-map ICP, keyframes, correlative loop
//! closure, robust pose graph) over a real Radish laser log, scored with the
//! relations metric of Kuemmerle et al. (2009) against the log's
//! ground-truth relations: over all of them, the short ones (local
//! accuracy) and the long ones (loop closure) apart, and the raw odometry
//! beside it. Without relations (intel) it maps and draws.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;
use sheepdog_localization::carmen::{read_flaser, read_relations, Relation};
use sheepdog_localization::loop_closure2d::{LoopCheck, LoopOutcome};
use sheepdog_localization::map_picture::MapPicture;
use sheepdog_localization::relations::{score_relations, RelationsScore};
use sheepdog_localization::slam2d::{map_log, ScanMatch, Slam2dConfig, Slam2dReport};

/// Relations spanning at most this long (s) are "short": the robot's local
/// accuracy; longer ones join a place to a revisit of it (loop closure).
const SHORT_SPAN_S: f64 = 10.0;

#[derive(clap::Args)]
pub struct Map2dArgs {
    /// The CARMEN log (`.clf` or `.clf.bz2`).
    #[arg(long, value_name = "LOG.clf[.bz2]")]
    clf: PathBuf,
    /// The relations file (`t1 t2 x y z roll pitch yaw`); without it the run is mapped and drawn, not scored.
    #[arg(long, value_name = "FILE")]
    relations: Option<PathBuf>,
    /// Only the first N scans (0: all).
    #[arg(long, default_value_t = 0)]
    scans: usize,
    /// Also score, apart, the relations that start at or after this log time
    /// (s): the part of a log not tuned on (`held_out` in the report).
    #[arg(long, value_name = "T")]
    score_from: Option<f64>,
    /// Without loop closure (scan-to-map odometry only).
    #[arg(long)]
    no_loops: bool,
    /// Print the report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also write the JSON report here (e.g. benches/results/eval-map2d-aces-cpu.json).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Write the trajectory (time x y yaw per line) here.
    #[arg(long, value_name = "FILE.txt")]
    trajectory: Option<PathBuf>,
    /// Draw the map, the trajectory (red), the odometry (blue) and the loop closures (green) here.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Write every scan match's health and every loop candidate's checks here.
    #[arg(long, value_name = "FILE.json")]
    diagnostics: Option<PathBuf>,
}

/// The mapper and the odometry on one set of relations.
#[derive(Serialize)]
struct Scored {
    mapping: RelationsScore,
    odometry: RelationsScore,
}

/// All relations of a set, and its short and long ones apart.
#[derive(Serialize)]
struct Split {
    relations: Scored,
    short: Scored,
    long: Scored,
}

#[derive(Serialize)]
struct Map2dReport {
    log: String,
    scans: usize,
    /// The held-out part starts at this log time (None: no held-out part).
    score_from_s: Option<f64>,
    /// Over all the relations (absent without a relations file).
    #[serde(flatten)]
    score: Option<RelationsScore>,
    /// The raw odometry scored the same way, for scale.
    odometry: Option<RelationsScore>,
    /// Relations of at most `short_span_s` (local accuracy) and longer ones (loops).
    short_span_s: f64,
    short: Option<Scored>,
    long: Option<Scored>,
    /// The same scores over the relations from `score_from_s` on only.
    held_out: Option<Split>,
    mapping: Slam2dReport,
    /// Loop candidates by the check that decided them.
    loop_outcomes: std::collections::BTreeMap<String, usize>,
    /// Wall time of the mapping (s), on a machine shared with other jobs.
    seconds: f64,
}

#[derive(Serialize)]
struct Diagnostics<'a> {
    matches: &'a [ScanMatch],
    loop_checks: &'a [LoopCheck],
}

pub fn run(args: Map2dArgs) -> anyhow::Result<ExitCode> {
    let mut scans = read_flaser(&args.clf)?;
    if args.scans > 0 {
        scans.truncate(args.scans);
    }
    let relations = match &args.relations {
        Some(path) => {
            Some(read_relations(path)?)
        }
        None => None,
    };
    let mut config = Slam2dConfig::default();
    if args.no_loops {
        config.loops.enabled = false;
    }
    eprintln!("eval map2d: {} scans, {} relations", scans.len(), relations.as_ref().map_or(0, |r| r.len()));
    let started = Instant::now();
    let slam = map_log(&scans, config)?;
    let seconds = started.elapsed().as_secs_f64();
    let trajectory = slam.trajectory();
    let odometry: Vec<(f64, [f64; 3])> = scans.iter().map(|s| (s.time_s, s.odom)).collect();
    let score = |rels: &[Relation]| Scored { mapping: score_relations(&trajectory, rels, 1e-3), odometry: score_relations(&odometry, rels, 1e-3) };
    let split = |short: bool| -> Option<Scored> {
        let rels: Vec<Relation> = relations.as_ref()?.iter().copied().filter(|r| (r.t2 - r.t1 <= SHORT_SPAN_S) == short).collect();
        Some(score(&rels))
    };
    let all = relations.as_deref().map(score);
    let held_out = match (&relations, args.score_from) {
        (Some(rels), Some(t)) => {
            let held: Vec<Relation> = rels.iter().copied().filter(|r| r.t1 >= t).collect();
            let part = |short: bool| -> Vec<Relation> { held.iter().copied().filter(|r| (r.t2 - r.t1 <= SHORT_SPAN_S) == short).collect() };
            Some(Split { relations: score(&held), short: score(&part(true)), long: score(&part(false)) })
        }
        _ => None,
    };
    let mut loop_outcomes = std::collections::BTreeMap::new();
    for c in &slam.loop_checks {
        *loop_outcomes.entry(format!("{:?}", c.outcome)).or_insert(0) += 1;
    }
    let report = Map2dReport {
        log: args.clf.display().to_string(),
        scans: scans.len(),
        score_from_s: args.score_from,
        score: all.as_ref().map(|s| s.mapping.clone()),
        odometry: all.map(|s| s.odometry),
        short_span_s: SHORT_SPAN_S,
        short: split(true),
        long: split(false),
        held_out,
        mapping: slam.report.clone(),
        loop_outcomes,
        seconds,
    };
    if let Some(path) = &args.trajectory {
        let text: String = trajectory.iter().map(|(t, p)| format!("{t:.6} {:.5} {:.5} {:.6}\n", p[0], p[1], p[2])).collect();
        super::ensure_parent(path)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        super::ensure_parent(path)?;
        let map = slam.map_points();
        let traj: Vec<[f64; 2]> = trajectory.iter().map(|(_, p)| [p[0], p[1]]).collect();
        // The odometry from the same start as the estimate, so the two can be compared by eye.
        let start = trajectory.first().map_or([0.0; 3], |t| t.1);
        let o0 = odometry.first().map_or([0.0; 3], |o| o.1);
        let odo: Vec<[f64; 2]> = odometry.iter().map(|(_, o)| sheepdog_localization::pose_graph::compose(start, sheepdog_localization::pose_graph::between(o0, *o))).map(|p| [p[0], p[1]]).collect();
        let kf = slam.keyframe_poses();
        let loops: Vec<([f64; 2], [f64; 2])> = slam.loop_checks.iter().filter(|c| c.outcome == LoopOutcome::Accepted).map(|c| ([kf[c.old][0], kf[c.old][1]], [kf[c.keyframe][0], kf[c.keyframe][1]])).collect();
        MapPicture { map_points: &map, trajectory: &traj, reference: &odo, loop_edges: &loops, resolution_m: 0.05 }.write_png(path, 2400)?;
    }
    if let Some(path) = &args.diagnostics {
        super::emit_report(&Diagnostics { matches: &slam.matches, loop_checks: &slam.loop_checks }, Some(path), false)?;
    }
    if !super::emit_report(&report, args.out.as_deref(), args.json)? {
        println!("{}: {} scans", report.log, report.scans);
        let line = |name: &str, s: &RelationsScore| println!("  {name:<22} {:4} relations: translation {:.4} +- {:.4} m, rotation {:.3} +- {:.3} deg", s.relations, s.translation_error_m.mean, s.translation_error_m.std, s.rotation_error_deg.mean, s.rotation_error_deg.std);
        if let (Some(s), Some(o)) = (&report.score, &report.odometry) {
            line("mapping, all", s);
            line("odometry, all", o);
        }
        for (name, part) in [("short", &report.short), ("long", &report.long)] {
            if let Some(p) = part {
                line(&format!("mapping, {name}"), &p.mapping);
                line(&format!("odometry, {name}"), &p.odometry);
            }
        }
        if let (Some(h), Some(t)) = (&report.held_out, report.score_from_s) {
            line(&format!("held out (from {t} s)"), &h.relations.mapping);
            line("held out, short", &h.short.mapping);
            line("held out, long", &h.long.mapping);
        }
        let m = &report.mapping;
        println!("  {} keyframes, {} failed matches, {} loop closures of {} candidates ({:?}), {:.1} s", m.keyframes, m.failed_matches, m.loop_closures, m.loop_candidates, report.loop_outcomes, seconds);
    }
    Ok(ExitCode::SUCCESS)
}
