//! `sheepdog eval perception`: the LiDAR + camera perception chain in the
//! simulator against its ground truth (`sheepdog_mission::eval_perception`):
//! the one control loop, the robot walking near the central crossing of the
//! built-in campus, the simulated RS-16's real MSOP packets decoded, the
//! simulated cameras' boxes (a detector's errors: size-proportional noise,
//! visible-part boxes, false boxes, misses, calibration error, stamp jitter:
//! `SimCameraConfig::detector_like`; the LiDAR `SimLidarConfig::rs16_datasheet`)
//! projected and located by `nav`, tracked in the world frame, grouped; what
//! the cycle itself builds (its social graph, its crowds, its confirmed
//! tracks) is scored. This command parses and prints.
//!
//! With `--detector` the cameras draw pictures instead (`SimCameraConfig::
//! rendered`: people cut from the PETS footage, the same mount error and
//! stamp jitter) and the real detector and re-id network run on them in the
//! loop; the detections are also scored against the pictures' truth boxes.

use std::process::ExitCode;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::eval_perception::{evaluate_with, PerceptionEvalConfig, PerceptionReport};
use sheepdog_perception::tracking::TrackerConfig;
use sheepdog_robot_io::sim::camera::SimCameraConfig;
use sheepdog_robot_io::sim::Scenario;
use sheepdog_robot_io::types::Pose2;

#[derive(clap::Args)]
pub struct PerceptionArgs {
    /// Seed of the simulated world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Simulated pedestrians.
    #[arg(long, default_value_t = 40)]
    pedestrians: usize,
    /// The robot stands instead of walking 4 m back and forth.
    #[arg(long)]
    stand: bool,
    /// auto | gpu | cpu (the projection's, and the networks' with --detector).
    #[arg(long)]
    backend: Option<String>,
    /// The cameras draw pictures and the detector and re-id network find
    /// the people in them (default: the cameras give boxes with a detector's errors).
    #[arg(long)]
    detector: bool,
    #[command(flatten)]
    nets: super::ModelFiles,
    /// Print the report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also write the JSON report here (e.g. benches/results/eval-perception-seed1.json).
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// Robot configuration (safety and social distances; see `sheepdog config`).
    #[arg(long)]
    robot: Option<std::path::PathBuf>,
    /// Tracker settings (TOML, every key optional; see `TrackerConfig`).
    #[arg(long, value_name = "FILE.toml")]
    tracker: Option<std::path::PathBuf>,
}

pub fn run(args: PerceptionArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.duration > 0.0, "--duration must be positive");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let adapter = device.adapter_name();
    eprintln!("adapter: {adapter} (backend {})", device.backend_name());
    // The robot starts just off the central crossing of the built-in campus.
    let defaults = Scenario::default();
    let scn = Scenario {
        seed: args.seed,
        duration_s: args.duration,
        start: Pose2 { x: 3.0, y: 3.0, yaw: 0.3 },
        crowd: sheepdog_robot_io::sim::peds::CrowdConfig { count: args.pedestrians, ..defaults.crowd.clone() },
        // The harder sensors: a detector's box errors (or pictures for the
        // detector itself), the RS-16's datasheet noise.
        camera: if args.detector { SimCameraConfig::rendered() } else { SimCameraConfig::detector_like() },
        lidar: sheepdog_robot_io::sim::lidar::SimLidarConfig::rs16_datasheet(),
        ..defaults
    };
    let robot_cfg = super::sim::robot_config_for(&scn, args.robot.as_deref())?;
    let mut cfg = PerceptionEvalConfig::default();
    if let Some(path) = &args.tracker {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        cfg.cycle.tracker = toml::from_str::<TrackerConfig>(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    if args.stand {
        cfg.walk_m = 0.0;
    }
    let (detector, embedder) = args.nets.load_if(args.detector, &device)?;
    let cameras = if args.detector {
        format!("rendered pictures (people cut from the PETS S2.L1 footage), detector {}, re-id {}", args.nets.model, args.nets.reid)
    } else {
        "boxes with a detector's errors, no pixels (no detector in the loop)".to_string()
    };
    let report = evaluate_with(&scn, &device, &robot_cfg, &cfg, detector, embedder)?;
    let mut v = serde_json::to_value(&report)?;
    v["adapter"] = serde_json::json!(adapter);
    v["cameras"] = serde_json::json!(cameras);
    let text = serde_json::to_string_pretty(&v)?;
    if let Some(out) = &args.out {
        std::fs::write(out, format!("{text}\n"))?;
    }
    if args.json {
        println!("{text}");
    } else {
        print_report(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_report(r: &PerceptionReport) {
    println!("seed {}: {} cycles, {} person-frames tracked, robot walked {:.1} m", r.seed, r.cycles, r.track_frames, r.robot_walked_m);
    println!("position error within the working range: median {:.3} m, p90 {:.3} m ({} samples)", r.position_error_m.median, r.position_error_m.p90, r.position_error_m.n);
    println!("coverage {:.3}, MOTA {:.3}, IDF1 {:.3}, ID switches per 100 track-frames {:.2}", r.coverage, r.mota, r.idf1, r.id_switches_per_100);
    for (name, b) in &r.by_range {
        println!(
            "  {name:>6}: error median {:.3} p90 {:.3}, coverage {:.3}, MOTA {:.3}, IDF1 {:.3}, switches/100 {:.2} ({} person-frames)",
            b.position_error_m.median, b.position_error_m.p90, b.coverage, b.mota, b.idf1, b.id_switches_per_100, b.person_frames
        );
    }
    println!("too-close pairs: precision {:.3} recall {:.3} ({} true)", r.pairs.precision, r.pairs.recall, r.pairs.truth);
    println!("crowds: precision {:.3} recall {:.3} F1 {:.3} ({} true)", r.crowds.precision, r.crowds.recall, r.crowds.f1, r.crowds.truth);
    if let Some(d) = &r.detection {
        println!("detector on the pictures (IoU {}): recall {:.3}, precision {:.3} ({} truth boxes, {} detections)", d.iou_threshold, d.recall, d.precision, d.truth_boxes, d.detections);
        println!("  people within the working range some picture shows >= 40 % visible: {:.3} of the person-frames (what any detector could find; tracks kept through occlusion cover more)", d.camera_visible_share);
        for b in &d.by_range {
            println!("  {:>6}: recall {:.3} precision {:.3} ({} truth boxes, {} false detections)", b.band, b.recall, b.precision, b.truth_boxes, b.false_detections);
        }
    }
}
