//! `sheepdog bench cycle`: the whole perception cycle (DESIGN.md) inside the
//! control loop, on real pictures: four campus video frames as the four cameras, one simulated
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
use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::HoldPosition;
use sheepdog_mission::{drive, ControlLoop, PerceptionStage, RobotConfig};
use sheepdog_perception::perception::StageTimings;
use sheepdog_robot_io::robot::{LinkStats, Observations, Robot, VoiceCue};
use sheepdog_robot_io::rs16::Rs16Decoder;
use sheepdog_robot_io::sim::lidar::SimLidar;
use sheepdog_robot_io::sim::peds::Crowd;
use sheepdog_robot_io::sim::world::{default_campus, World};
use sheepdog_robot_io::sim::Scenario;
use sheepdog_robot_io::types::{CameraFrame, CameraInfo, CameraIntrinsics, LidarSweep, PixelFormat, Pose2, RobotState, VelocityCommand};

use super::sim_perception::sim_config;

/// The target for the whole cycle with Yolo-FastestV2 on four cameras.
const BUDGET_MS: f64 = 250.0;

#[derive(clap::Args)]
pub struct CycleArgs {
    /// Detector run on the four cameras (a model file or a name).
    #[arg(long, default_value = "yolo-fastestv2")]
    model: String,
    /// Re-id network run on every person box (a model file or a name).
    #[arg(long, default_value = "osnet")]
    reid: String,
    /// Directory of model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Frames of a video: the first four are the four cameras (default: the
    /// shared folder's data/vtest).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Timed cycles after one warm-up (the median of each stage is reported).
    #[arg(long, default_value_t = 10)]
    runs: usize,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the JSON report here (e.g. benches/results/cycle-cpu.json).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// One sweep of the simulated RS-16 at the campus crossing, through the driver.
fn campus_sweep() -> anyhow::Result<LidarSweep> {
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
    sweeps.pop().ok_or_else(|| anyhow::anyhow!("the simulated LiDAR gave no full sweep in 0.3 s"))
}

/// A robot that sees the same scene every 0.1 s: the four pictures and the
/// one sweep, so that the control loop's perception is timed on real frames.
struct FixedScene {
    t: f64,
    cameras: Vec<CameraInfo>,
    frames: Vec<CameraFrame>,
    sweep: LidarSweep,
}

impl Robot for FixedScene {
    fn cameras(&self) -> &[CameraInfo] {
        &self.cameras
    }
    fn step(&mut self, _command: &VelocityCommand) -> sheepdog_robot_io::Result<Observations> {
        self.t += 0.1;
        let frames = self.frames.iter().map(|f| CameraFrame { stamp: self.t, ..f.clone() }).collect();
        Ok(Observations { time_s: self.t, sweeps: vec![self.sweep.clone()], frames, state: Some(RobotState { stamp: self.t, ..Default::default() }), ..Default::default() })
    }
    fn halt(&mut self) -> sheepdog_robot_io::Result<()> {
        Ok(())
    }
    fn say(&mut self, _cue: &VoiceCue) -> sheepdog_robot_io::Result<()> {
        Ok(())
    }
    fn time_s(&self) -> f64 {
        self.t
    }
    fn link_stats(&self) -> LinkStats {
        LinkStats::default()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

pub fn run(args: CycleArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1, "--runs must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let dir = args.dir.clone().unwrap_or_else(|| sheepdog_robot_io::shared_dir().join("data/vtest"));
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("jpg") || x.eq_ignore_ascii_case("png")))
        .collect();
    frames.sort();
    anyhow::ensure!(frames.len() >= 4, "{}: need four pictures, found {}", dir.display(), frames.len());
    let images: Vec<image::RgbaImage> = frames[..4]
        .iter()
        .map(|p| image::open(p).map(|i| i.to_rgba8()).map_err(|e| anyhow::anyhow!("{}: {e}", p.display())))
        .collect::<anyhow::Result<_>>()?;
    let (w, h) = images[0].dimensions();
    anyhow::ensure!(images.iter().all(|i| i.dimensions() == (w, h)), "{}: the four pictures differ in size", dir.display());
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
    let sweep = campus_sweep()?;
    let points = sweep.points.len();
    let frames: Vec<CameraFrame> = cameras
        .iter()
        .zip(&images)
        .map(|(c, img)| CameraFrame { stamp: 0.0, camera: c.clone(), format: PixelFormat::Rgb8, pixels: image::DynamicImage::ImageRgba8(img.clone()).to_rgb8().into_raw(), truth_boxes: Vec::new() })
        .collect();
    let cfg = RobotConfig { start_pose: Pose2 { x: 3.0, y: 3.0, yaw: 0.3 }, ..RobotConfig::default() };
    let stage = PerceptionStage::new(&device, &cameras, cfg.robot_from_lidar(), Some(detector), Some(embedder), sim_config(10.0))?;
    let mut control = ControlLoop::new(LoopParts::standard(&cfg, &cameras, Box::new(HoldPosition), Some(stage)));
    let mut robot = FixedScene { t: 0.0, cameras: cameras.clone(), frames, sweep };
    let mut all: Vec<StageTimings> = Vec::new();
    let mut boxes = 0;
    // One warm-up cycle (pipelines compile, buffers are planned), then the runs.
    let mut k = 0;
    drive(&mut robot, &mut control, |_, _, _, out| {
        if let Some(c) = &out.cycle {
            boxes = c.observations.len();
            if k > 0 {
                all.push(c.timings);
            }
        }
        k += 1;
        k <= args.runs
    })?;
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
        "sweep_points": points,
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
        println!("{} ({}), {} + {}, 4 cameras {w}x{h}, {} points, {} person boxes, median of {} cycles:", device.adapter_name(), device.backend_name(), args.model, args.reid, points, boxes, args.runs);
        println!("{:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}", "detect", "embed", "project", "locate", "track", "graphs", "total", "budget");
        println!(
            "{:>10.2} {:>10.2} {:>10.2} {:>10.3} {:>10.3} {:>10.3} {:>10.2} {:>10.0}",
            med.detect_ms, med.embed_ms, med.project_ms, med.locate_ms, med.track_ms, med.graphs_ms, med.total_ms, BUDGET_MS
        );
    }
    Ok(ExitCode::SUCCESS)
}
