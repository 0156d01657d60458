//! `sheepdog bench cycle`: the whole perception cycle (DESIGN.md) on real
//! pictures: four campus video frames as the four cameras, one simulated
//! RS-16 sweep of the campus decoded from its real packets, Yolo-FastestV2
//! on all four cameras in one batch, OSNet on every person box, projection,
//! positions, tracking and graphs; the median of every stage over the runs,
//! beside the 250 ms budget.

use std::path::PathBuf;
use std::process::ExitCode;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use sheepdog_engine::detect::resolve_model;
use sheepdog_engine::{BackendKind, DetectConfig, Detector, Device, Embedder};
use sheepdog_perception::perception::{CameraInput, CycleInput, PerceptionCycle, StageTimings};
use sheepdog_robot_io::rs16::Rs16Decoder;
use sheepdog_robot_io::sim::lidar::SimLidar;
use sheepdog_robot_io::sim::peds::Crowd;
use sheepdog_robot_io::sim::world::{default_campus, World};
use sheepdog_robot_io::sim::Scenario;
use sheepdog_robot_io::types::{robot_from_lidar, CameraInfo, CameraIntrinsics, Pose2};

use super::sim_perception::{rig_of, sim_config, world_from_robot};

/// The target for the whole cycle with Yolo-FastestV2 on four cameras.
const BUDGET_MS: f64 = 250.0;

#[derive(clap::Args)]
pub struct CycleArgs {
    #[arg(long, default_value = "yolo-fastestv2")]
    model: String,
    #[arg(long, default_value = "osnet")]
    reid: String,
    #[arg(long)]
    models: Option<PathBuf>,
    /// Frames of a video: the first four are the four cameras.
    #[arg(long, default_value = "../shared/data/vtest")]
    dir: PathBuf,
    #[arg(long)]
    backend: Option<String>,
    #[arg(long, default_value_t = 10)]
    runs: usize,
    #[arg(long)]
    json: bool,
    #[arg(long)]
    out: Option<PathBuf>,
}

/// One sweep of the simulated RS-16 at the campus crossing, through the driver.
fn campus_sweep() -> anyhow::Result<Vec<[f32; 3]>> {
    let scn = Scenario::default();
    let world = World::new(default_campus());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let crowd = Crowd::new(scn.crowd.clone(), &world, &mut rng)?;
    let mut lidar = SimLidar::new(scn.lidar);
    let mut decoder = Rs16Decoder::default();
    let (mut packets, mut sweeps) = (Vec::new(), Vec::new());
    let robot = Pose2 { x: 3.0, y: 3.0, yaw: 0.3 };
    for step in 1..=3 {
        packets.clear();
        lidar.emit(step as f64 * 0.1, robot, &world, &crowd.peds, &mut rng, &mut packets);
        for p in &packets {
            decoder.push_packet(p, &mut sweeps)?;
        }
    }
    let sweep = sweeps.pop().ok_or_else(|| anyhow::anyhow!("the simulated LiDAR gave no full sweep in 0.3 s"))?;
    Ok(sweep.points.iter().map(|p| [p.x, p.y, p.z]).collect())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

pub fn run(args: CycleArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1, "--runs must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.dir)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("jpg") || x.eq_ignore_ascii_case("png")))
        .collect();
    frames.sort();
    anyhow::ensure!(frames.len() >= 4, "{}: need four pictures, found {}", args.dir.display(), frames.len());
    let images: Vec<image::RgbaImage> = frames[..4]
        .iter()
        .map(|p| image::open(p).map(|i| i.to_rgba8()).map_err(|e| anyhow::anyhow!("{}: {e}", p.display())))
        .collect::<anyhow::Result<_>>()?;
    let (w, h) = images[0].dimensions();
    anyhow::ensure!(images.iter().all(|i| i.dimensions() == (w, h)), "{}: the four pictures differ in size", args.dir.display());
    // The robot's rig, at the pictures' size.
    let intrinsics = CameraIntrinsics::from_hfov(w, h, 80f64.to_radians());
    let cameras: Vec<CameraInfo> = ["front", "left", "back", "right"]
        .iter()
        .enumerate()
        .map(|(i, name)| CameraInfo::looking_at_yaw(i as u8, name, intrinsics, [0.0, 0.0, 0.5], i as f64 * std::f64::consts::FRAC_PI_2))
        .collect();
    let detector_path = resolve_model(&args.model, args.models.as_deref())?;
    let reid_path = resolve_model(&args.reid, args.models.as_deref())?;
    let detector = Detector::load(device.clone(), &detector_path, DetectConfig::default())?;
    let embedder = Embedder::load(device.clone(), &reid_path)?;
    let points = campus_sweep()?;
    let mut cycle = PerceptionCycle::new(&device, rig_of(&cameras), robot_from_lidar(), Some(detector), Some(embedder), sim_config(10.0), 60_000)?;
    let pose = world_from_robot(Pose2 { x: 3.0, y: 3.0, yaw: 0.3 });
    let mut all: Vec<StageTimings> = Vec::new();
    let mut boxes = 0;
    // One warm-up cycle (pipelines compile, buffers are planned), then the runs.
    for k in 0..=args.runs {
        let input = CycleInput { time_s: 0.1 * k as f64, cameras: images.iter().map(CameraInput::Image).collect(), sweep_lidar: &points, pose_world_from_robot: pose };
        let out = cycle.run(&input)?;
        boxes = out.observations.len();
        if k > 0 {
            all.push(out.timings);
        }
    }
    let stage = |f: fn(&StageTimings) -> f64| median(all.iter().map(f).collect());
    let med = StageTimings {
        detect_ms: stage(|t| t.detect_ms),
        embed_ms: stage(|t| t.embed_ms),
        project_ms: stage(|t| t.project_ms),
        locate_ms: stage(|t| t.locate_ms),
        track_ms: stage(|t| t.track_ms),
        graphs_ms: stage(|t| t.graphs_ms),
        total_ms: stage(|t| t.total_ms),
    };
    let row = json!({
        "adapter": device.adapter_name(),
        "backend": device.backend_name(),
        "detector": args.model,
        "reid": args.reid,
        "cameras": 4,
        "image": [w, h],
        "sweep_points": points.len(),
        "person_boxes": boxes,
        "runs": args.runs,
        "median_ms": med,
        "budget_ms": BUDGET_MS,
        "within_budget": med.total_ms <= BUDGET_MS,
    });
    if let Some(out) = &args.out {
        std::fs::write(out, format!("{}\n", serde_json::to_string_pretty(&row)?)).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&row)?);
    } else {
        println!("{} ({}), {} + {}, 4 cameras {w}x{h}, {} points, {} person boxes, median of {} cycles:", device.adapter_name(), device.backend_name(), args.model, args.reid, points.len(), boxes, args.runs);
        println!("{:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}", "detect", "embed", "project", "locate", "track", "graphs", "total", "budget");
        println!(
            "{:>10.2} {:>10.2} {:>10.2} {:>10.3} {:>10.3} {:>10.3} {:>10.2} {:>10.0}",
            med.detect_ms, med.embed_ms, med.project_ms, med.locate_ms, med.track_ms, med.graphs_ms, med.total_ms, BUDGET_MS
        );
    }
    Ok(ExitCode::SUCCESS)
}
