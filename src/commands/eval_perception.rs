//! `sheepdog eval perception`: the LiDAR + camera perception chain in the
//! simulator against its ground truth, run by the one control loop with a
//! mission that holds the robot still at a crossing of the built-in campus;
//! every sweep the simulated RS-16's real MSOP packets arrive over loopback
//! and are decoded, the simulated cameras give (noisy) person boxes, the engine
//! projects the sweep into all four cameras for the per-box depths, `nav`
//! locates each person (robust LiDAR depth, visual fallback), tracks them
//! in the world frame and builds the social and crowd graphs. Scored: the
//! position error of confirmed tracks by range band, ID switches, too-close
//! pairs (warning or danger, < 2 m) and crowds (matched by Jaccard >= 0.5).
//! Pairs and crowds are scored within the robot's working range (10 m),
//! drawn on the truth as detection benchmarks draw their regions: the truth
//! is every visible person within 10 m, ours the confirmed tracks matched to
//! them this cycle, at our estimated positions (an estimate may fall just
//! outside the region; that is an error of distance, not of membership).
//!
//! Shortcut: the simulated cameras give ground-truth boxes with noise and
//! misses, not pixels, so the detector is not in this loop.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::process::ExitCode;

use serde_json::json;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::HoldPosition;
use sheepdog_mission::{drive, ControlLoop, PerceptionStage};
use sheepdog_perception::perception::{PerceptionConfig, StageTimings};
use sheepdog_perception::social_graph::{CrowdTracker, EdgeLabel, Person, SocialGraph, SocialGraphConfig};
use sheepdog_perception::tracking::TrackerConfig;
use sheepdog_perception::mot::IdSwitchCounter;
use sheepdog_perception::Vec2;
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::Pose2;

#[derive(clap::Args)]
pub struct PerceptionArgs {
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    #[arg(long, default_value_t = 40)]
    pedestrians: usize,
    /// auto | gpu | cpu (the projection's backend).
    #[arg(long)]
    backend: Option<String>,
    #[arg(long)]
    json: bool,
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// Bird's-eye PNG of the last cycle within the working range: tracks
    /// with their recent trails and IDs, the social graph's edges, the
    /// crowds, and the true positions (grey) beside them.
    #[arg(long)]
    png: Option<std::path::PathBuf>,
    /// Robot configuration (safety and social distances; see `sheepdog config`).
    #[arg(long)]
    robot: Option<std::path::PathBuf>,
    /// Tracker settings (TOML, every key optional; see `TrackerConfig`).
    #[arg(long, value_name = "FILE.toml")]
    tracker: Option<std::path::PathBuf>,
}

/// Pairs and crowds are scored within this distance of the robot.
const WORKING_RANGE_M: f64 = 10.0;

const BANDS: [(f64, f64, &str); 4] = [(0.0, 5.0, "0-5m"), (5.0, 10.0, "5-10m"), (10.0, 20.0, "10-20m"), (20.0, f64::INFINITY, "20m+")];

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Connected components (size >= 2) of `pairs` over `nodes`.
fn components(nodes: &BTreeSet<u32>, pairs: &BTreeSet<(u32, u32)>) -> Vec<BTreeSet<u32>> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for &n in nodes {
        if seen.contains(&n) {
            continue;
        }
        let (mut comp, mut stack) = (BTreeSet::new(), vec![n]);
        while let Some(x) = stack.pop() {
            if comp.insert(x) {
                stack.extend(pairs.iter().filter_map(|&(a, b)| if a == x { Some(b) } else if b == x { Some(a) } else { None }));
            }
        }
        seen.extend(comp.iter().copied());
        if comp.len() >= 2 {
            out.push(comp);
        }
    }
    out
}

fn jaccard(a: &BTreeSet<u32>, b: &BTreeSet<u32>) -> f64 {
    a.intersection(b).count() as f64 / a.union(b).count().max(1) as f64
}

pub fn run(args: PerceptionArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.duration > 0.0, "--duration must be positive");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let adapter = device.adapter_name();
    eprintln!("adapter: {adapter} (backend {})", device.backend_name());
    // The robot stands just off the central crossing of the built-in campus.
    let robot = Pose2 { x: 3.0, y: 3.0, yaw: 0.3 };
    let defaults = Scenario::default();
    let scn = Scenario { seed: args.seed, duration_s: args.duration, start: robot, crowd: sheepdog_robot_io::sim::peds::CrowdConfig { count: args.pedestrians, ..defaults.crowd.clone() }, ..defaults };
    let cfg = super::sim::robot_config_for(&scn, args.robot.as_deref())?;
    let tracker_cfg: TrackerConfig = match &args.tracker {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => TrackerConfig::default(),
    };
    let cycle_cfg = PerceptionConfig { tracker: tracker_cfg, ..super::sim_perception::sim_config(WORKING_RANGE_M) };
    let mut sim = Sim::new(&scn)?;
    let rig = sim.cameras().to_vec();
    // The simulated cameras give boxes, not pictures: no detector, no embedder.
    let stage = PerceptionStage::new(&device, &rig, cfg.robot_from_lidar(), None, None, cycle_cfg)?;
    let mut control = ControlLoop::new(LoopParts::standard(&cfg, &rig, Box::new(HoldPosition), Some(stage)));
    let graph_cfg = SocialGraphConfig::default();
    let mut crowds = CrowdTracker::new(graph_cfg.clone());

    let steps = (args.duration / scn.step_s).round() as u64;
    let mut errors: Vec<(f64, f64)> = Vec::new(); // (range, error)
    let mut id_switches: IdSwitchCounter<u32> = IdSwitchCounter::default();
    let (mut near_switches, mut near_frames) = (0usize, 0usize);
    let mut band_counts = [(0usize, 0usize); BANDS.len()]; // (switches, track-frames)
    let (mut pair_tp, mut pair_fp, mut pair_fn) = (0usize, 0usize, 0usize);
    let (mut crowd_tp, mut crowd_fp, mut crowd_fn) = (0usize, 0usize, 0usize);
    let (mut timings, mut cycles) = (StageTimings::default(), 0usize);
    let mut trails: BTreeMap<u64, Vec<Vec2>> = BTreeMap::new();
    let mut last_scene: Option<(SocialGraph, Vec<sheepdog_perception::social_graph::Crowd>, Vec<[f64; 2]>)> = None;
    let mut k = 0u64;
    drive(&mut sim, &mut control, |sim, control, obs, step| {
        k += 1;
        let (Some(out), Some(stage)) = (&step.cycle, control.perception()) else { return k < steps };
        let t = obs.time_s;
        let truth_now = sim.truth();
        let peds = truth_now.pedestrians;
        // The cycle keeps the boxes in input order, camera by camera, and so
        // do the boxes' owners.
        let owners = &stage.last_owners;
        timings.accumulate(&out.timings);
        let tracker = stage.cycle().tracker();
        let mut matched: BTreeMap<u64, u32> = BTreeMap::new(); // confirmed track -> GT person
        for (o, pid) in out.observations.iter().zip(owners) {
            if let Some(id) = o.track_id {
                if tracker.tracks().iter().any(|tr| tr.id == id && tr.is_confirmed()) {
                    matched.insert(id, *pid);
                }
            }
        }
        let truth: HashMap<u32, [f64; 2]> = peds.iter().map(|p| (p.id, p.pos)).collect();
        let mut people = Vec::new();
        for (tid, pid) in &matched {
            let Some(track) = tracker.tracks().iter().find(|tr| tr.id == *tid) else { continue };
            let Some(ped) = &track.pedestrian else { continue };
            let Some(gt) = truth.get(pid) else { continue };
            let range = ((gt[0] - robot.x).powi(2) + (gt[1] - robot.y).powi(2)).sqrt();
            errors.push((range, (ped.position - Vec2::new(gt[0], gt[1])).norm()));
            let switched = id_switches.record(*pid, Some(*tid));
            let in_range = range < WORKING_RANGE_M;
            near_frames += usize::from(in_range);
            near_switches += usize::from(in_range && switched);
            let band = BANDS.iter().position(|(lo, hi, _)| range >= *lo && range < *hi).unwrap_or(BANDS.len() - 1);
            band_counts[band].1 += 1;
            band_counts[band].0 += usize::from(switched);
            if in_range {
                people.push(Person { id: *tid, position_world: ped.position });
            }
        }
        // Too-close pairs among the people tracked this cycle: ours vs truth.
        let graph = SocialGraph::build(&people, &graph_cfg);
        let ours: BTreeSet<(u32, u32)> = graph
            .edges
            .iter()
            .filter(|e| e.label != EdgeLabel::Safe)
            .filter_map(|e| Some((matched.get(&e.a).copied()?, matched.get(&e.b).copied()?)))
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        let near = |p: &[f64; 2]| ((p[0] - robot.x).powi(2) + (p[1] - robot.y).powi(2)).sqrt() < WORKING_RANGE_M;
        let seen: BTreeSet<u32> = owners.iter().copied().filter(|pid| truth.get(pid).is_some_and(near)).collect();
        let mut gt_pairs = BTreeSet::new();
        for &a in &seen {
            for &b in seen.iter().filter(|&&b| b > a) {
                let (pa, pb) = (truth[&a], truth[&b]);
                if ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt() < graph_cfg.warning_m {
                    gt_pairs.insert((a, b));
                }
            }
        }
        pair_tp += ours.intersection(&gt_pairs).count();
        pair_fp += ours.difference(&gt_pairs).count();
        pair_fn += gt_pairs.difference(&ours).count();
        // Crowds.
        let current = crowds.update(&graph, t).to_vec();
        for p in &people {
            let trail = trails.entry(p.id).or_default();
            trail.push(p.position_world);
            if trail.len() > 30 {
                trail.remove(0);
            }
        }
        let ours_crowds: Vec<BTreeSet<u32>> = current
            .iter()
            .map(|c| c.members.iter().filter_map(|m| matched.get(m).copied()).collect::<BTreeSet<u32>>())
            .filter(|c| c.len() >= 2)
            .collect();
        let gt_crowds = components(&seen, &gt_pairs);
        let tp = gt_crowds.iter().filter(|g| ours_crowds.iter().any(|o| jaccard(g, o) >= 0.5)).count();
        crowd_tp += tp;
        crowd_fn += gt_crowds.len() - tp;
        crowd_fp += ours_crowds.iter().filter(|o| !gt_crowds.iter().any(|g| jaccard(g, o) >= 0.5)).count();
        cycles += 1;
        if args.png.is_some() {
            let gt: Vec<[f64; 2]> = peds.iter().map(|p| p.pos).filter(|p| near(p)).collect();
            last_scene = Some((graph, current, gt));
        }
        k < steps
    })?;
    if let (Some(path), Some((graph, current, gt))) = (&args.png, &last_scene) {
        draw_scene(path, graph, current, gt, &trails, Vec2::new(robot.x, robot.y))?;
    }
    let ratio = |a: usize, b: usize| if a + b == 0 { f64::NAN } else { a as f64 / (a + b) as f64 };
    let (cp, cr) = (ratio(crowd_tp, crowd_fp), ratio(crowd_tp, crowd_fn));
    let mut all: Vec<f64> = errors.iter().map(|e| e.1).collect();
    let mut bands = serde_json::Map::new();
    for (lo, hi, name) in BANDS {
        let mut v: Vec<f64> = errors.iter().filter(|e| e.0 >= lo && e.0 < hi).map(|e| e.1).collect();
        let n = v.len();
        bands.insert(name.into(), json!({ "median": percentile(&mut v, 0.5), "p90": percentile(&mut v, 0.9), "n": n }));
    }
    let mut within10: Vec<f64> = errors.iter().filter(|e| e.0 < 10.0).map(|e| e.1).collect();
    let report = json!({
        "adapter": adapter,
        "seed": args.seed,
        "sim_seconds": args.duration,
        "cycles": cycles,
        "pedestrians": args.pedestrians,
        "position_error_m": { "median": percentile(&mut all, 0.5), "p90": percentile(&mut all, 0.9), "within_10m_median": percentile(&mut within10, 0.5), "by_band": bands },
        "id_switches_per_100": id_switches.switches_per_100(),
        "id_switches_per_100_within_10m": 100.0 * near_switches as f64 / near_frames.max(1) as f64,
        "id_switches_per_100_by_band": BANDS.iter().zip(&band_counts).map(|((_, _, name), (s, n))| (name.to_string(), json!(100.0 * *s as f64 / (*n).max(1) as f64))).collect::<serde_json::Map<_, _>>(),
        "track_frames": id_switches.track_frames(),
        "pairs": { "precision": ratio(pair_tp, pair_fp), "recall": ratio(pair_tp, pair_fn), "true": pair_tp + pair_fn },
        "crowds": { "precision": cp, "recall": cr, "f1": 2.0 * cp * cr / (cp + cr), "true": crowd_tp + crowd_fn },
        "timings_ms_per_cycle": timings.scaled(1.0 / cycles.max(1) as f64),
        "shortcut": "simulated cameras give ground-truth boxes with noise and misses (no detector in the loop)",
    });
    let text = serde_json::to_string_pretty(&report)?;
    if let Some(out) = &args.out {
        std::fs::write(out, format!("{text}\n"))?;
    }
    if args.json {
        println!("{text}");
    } else {
        println!("{cycles} cycles, {} track-frames", id_switches.track_frames());
        println!("position error: median {:.3} m, p90 {:.3} m (within 10 m: median {:.3} m)", report["position_error_m"]["median"].as_f64().unwrap_or(f64::NAN), report["position_error_m"]["p90"].as_f64().unwrap_or(f64::NAN), report["position_error_m"]["within_10m_median"].as_f64().unwrap_or(f64::NAN));
        for (_, _, name) in BANDS {
            let b = &report["position_error_m"]["by_band"][name];
            println!("  {name:>7}: median {:.3} p90 {:.3} ({} samples)", b["median"].as_f64().unwrap_or(f64::NAN), b["p90"].as_f64().unwrap_or(f64::NAN), b["n"]);
        }
        println!(
            "ID switches per 100 track-frames: {:.2} (within 10 m: {:.2}; {})",
            report["id_switches_per_100"].as_f64().unwrap_or(f64::NAN),
            report["id_switches_per_100_within_10m"].as_f64().unwrap_or(f64::NAN),
            BANDS.iter().map(|(_, _, name)| format!("{name} {:.2}", report["id_switches_per_100_by_band"][name].as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(", ")
        );
        println!("too-close pairs: precision {:.3} recall {:.3}", report["pairs"]["precision"].as_f64().unwrap_or(f64::NAN), report["pairs"]["recall"].as_f64().unwrap_or(f64::NAN));
        println!("crowds: precision {:.3} recall {:.3} F1 {:.3}", cp, cr, report["crowds"]["f1"].as_f64().unwrap_or(f64::NAN));
    }
    Ok(ExitCode::SUCCESS)
}

/// The bird's-eye picture of one cycle (see `--png`).
fn draw_scene(
    path: &std::path::Path,
    graph: &SocialGraph,
    current: &[sheepdog_perception::social_graph::Crowd],
    truth: &[[f64; 2]],
    trails: &BTreeMap<u64, Vec<Vec2>>,
    robot: Vec2,
) -> anyhow::Result<()> {
    use sheepdog_perception::draw::{disc, draw_birds_eye, line, BirdsEyeView};
    let view = BirdsEyeView { width_px: 720, height_px: 720, center_world: robot, px_per_m: 34.0, draw_safe_edges: false };
    let mut img = draw_birds_eye(graph, current, &view);
    for p in truth {
        disc(&mut img, view.to_pixel(Vec2::new(p[0], p[1])), 3.0, image::Rgb([150, 150, 150]));
    }
    for (id, trail) in trails {
        if !graph.people.iter().any(|p| p.id == *id) {
            continue;
        }
        for w in trail.windows(2) {
            line(&mut img, view.to_pixel(w[0]), view.to_pixel(w[1]), 1.5, image::Rgb([60, 90, 200]));
        }
    }
    let r = view.to_pixel(robot);
    disc(&mut img, r, 8.0, image::Rgb([220, 30, 30]));
    let mut rgba = image::DynamicImage::ImageRgb8(img).to_rgba8();
    for p in &graph.people {
        let q = view.to_pixel(p.position_world);
        sheepdog_engine::draw::draw_text(&mut rgba, (q.x + 6.0).max(0.0) as u32, (q.y - 4.0).max(0.0) as u32, &p.id.to_string(), 1, image::Rgba([20, 20, 20, 255]));
    }
    rgba.save(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}
