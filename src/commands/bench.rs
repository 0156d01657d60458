//! `sheepdog bench ...`: benchmarks that print ours beside the adapter's
//! ceiling (or a peer) measured in the same run.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressStyle};
use sheepdog_engine::bench::{bench_detect, BenchRow};
use sheepdog_engine::detect::resolve_model;
use sheepdog_engine::{BackendKind, Device};

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Detector network latency and GFLOP/s beside the adapter's GEMM ceiling (the engine's
    /// own WGSL GEMM on the same adapter) and onnxruntime for ONNX models. Times the network
    /// alone on an already letterboxed tensor: letterbox and NMS are not in the figure.
    Detect(DetectArgs),
    /// Re-id embedder latency on a batch of crops, beside the ceiling and onnxruntime.
    Embed(EmbedArgs),
    /// LiDAR-to-camera projection of a sweep into four cameras, beside the CPU reference.
    Project(ProjectArgs),
    /// The whole perception cycle on four camera pictures and one sweep, per stage.
    Cycle(super::bench_cycle::CycleArgs),
    /// NDT alignment, ours (CPU backend, GPU adapter) beside PCL's: time, iterations, error, basin.
    Ndt(super::bench_ndt::NdtArgs),
    /// Crowd routing (exact, anytime, exhaustive) and lattice planning times on the campus grid.
    Route(super::bench_route::RouteArgs),
}

#[derive(clap::Args)]
pub struct ProjectArgs {
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Points per sweep (an RS-16 sweep at 10 Hz has about 30,000).
    #[arg(long, default_value_t = 30_000)]
    points: usize,
    /// Timed runs after one warm-up (the median is reported).
    #[arg(long, default_value_t = 20)]
    runs: usize,
    /// Print the row as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the row as JSON to this file (e.g. benches/results/projection-gpu.json).
    #[arg(long)]
    out: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
pub struct EmbedArgs {
    /// Re-id network: a model file or a name looked up in --models, $SHEEPDOG_MODELS, the shared folder's models/.
    #[arg(long, default_value = "osnet")]
    model: String,
    /// Directory of model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Crops per submission (256x128 each).
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Timed runs after one warm-up (the median is reported).
    #[arg(long, default_value_t = 10)]
    runs: usize,
    /// Rounds of ours and the peers alternated; each side's smallest round
    /// median is reported (a shared machine's load shifts between rounds).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Leave the peers (onnxruntime, OpenVINO) out.
    #[arg(long)]
    no_peers: bool,
    /// Print the row as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also append the JSON row to this file (e.g. benches/results/embed.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also print one profiled run per node and per kernel.
    #[arg(long)]
    profile: bool,
}

#[derive(clap::Args)]
pub struct DetectArgs {
    /// Detector: a model file or a name (yolov8n, yolo-fastestv2) looked up in --models, $SHEEPDOG_MODELS, the shared folder's models/.
    #[arg(long, default_value = "yolov8n")]
    model: String,
    /// Directory of model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Network input side (a multiple of 32; ONNX models bring their own).
    #[arg(long, default_value_t = 640)]
    size: usize,
    /// Images per submission.
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Timed runs after one warm-up (the median is reported).
    #[arg(long, default_value_t = 10)]
    runs: usize,
    /// Rounds of ours and the peers alternated; each side's smallest round
    /// median is reported (a shared machine's load shifts between rounds).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Leave the peers (onnxruntime, OpenVINO) out.
    #[arg(long)]
    no_peers: bool,
    /// Print the row as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also append the JSON row to this file (e.g. benches/results/detect.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also print one profiled run: per node the kernel that ran, its time,
    /// FLOPs and GFLOP/s, and the totals per kernel.
    #[arg(long)]
    profile: bool,
    /// The picture of the end-to-end row (letterbox + network + NMS), given
    /// to every image of the batch (default: the first frame of the shared
    /// folder's campus video, data/vtest; without it the row is left out).
    #[arg(long, value_name = "IMAGE")]
    image: Option<PathBuf>,
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Detect(args) => detect(args),
        BenchCommand::Embed(args) => embed(args),
        BenchCommand::Project(args) => project(args),
        BenchCommand::Cycle(args) => super::bench_cycle::run(args),
        BenchCommand::Ndt(args) => super::bench_ndt::run(args),
        BenchCommand::Route(args) => super::bench_route::run(args),
    }
}

fn project(args: ProjectArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1 && args.points >= 1, "--runs and --points must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let row = sheepdog_engine::bench::bench_projection(&device, args.points, args.runs)?;
    if let Some(out) = &args.out {
        std::fs::write(out, format!("{}\n", serde_json::to_string_pretty(&row)?))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&row)?);
    } else {
        println!("{:<46} {:<7} {:>7} {:>7} {:>5} {:>10} {:>13} {:>11}", "adapter", "backend", "points", "cameras", "boxes", "median ms", "+images ms", "CPU ref ms");
        println!(
            "{:<46} {:<7} {:>7} {:>7} {:>5} {:>10.2} {:>13.2} {:>11.2}",
            row.adapter, row.backend, row.points, row.cameras, row.boxes, row.median_ms, row.with_depth_images_ms, row.cpu_reference_ms
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn embed(args: EmbedArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1 && args.batch >= 1, "--runs and --batch must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let model = resolve_model(&args.model, args.models.as_deref())?;
    anyhow::ensure!(args.rounds >= 1, "--rounds must be at least 1");
    let bar = progress(args.runs * args.rounds, format!("{} batch {}", model.display(), args.batch));
    let row = sheepdog_engine::bench::bench_embed(&device, &model, args.batch, args.runs, args.rounds, !args.no_peers, &|i| bar.set_position(i as u64))?;
    bar.finish_and_clear();
    if args.profile {
        print_profile(&sheepdog_engine::bench::profile_embed(&device, &model, args.batch)?, args.json);
    }
    report(&row, args.json, args.out.as_deref())
}

/// The profile table on stdout, or on stderr when stdout carries JSON.
fn print_profile(profile: &[sheepdog_engine::kernel::ProfileEntry], json: bool) {
    let table = sheepdog_engine::bench::profile_table(profile);
    if json {
        eprint!("{table}");
    } else {
        print!("{table}");
    }
}

fn progress(runs: usize, msg: String) -> ProgressBar {
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} runs").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(msg);
    bar
}

fn report(row: &BenchRow, json: bool, out: Option<&std::path::Path>) -> anyhow::Result<ExitCode> {
    let line = serde_json::to_string(row)?;
    if json {
        println!("{line}");
    } else {
        println!("{}\n{}", BenchRow::table_header(), row.table_line());
        for p in &row.peers {
            println!("peer: {:<40} {:>8.1} ms  (ours / peer {:.2}x)", p.peer, p.median_ms, row.median_ms / p.median_ms);
        }
        if row.rounds > 1 {
            println!("(ours and peers alternated over {} rounds; each figure the smallest round median)", row.rounds);
        }
        if let (Some(ms), Some(input)) = (row.end_to_end_ms, &row.end_to_end_input) {
            println!("end to end (letterbox + network + decode + NMS): {ms:.1} ms on {input}");
        }
    }
    if let Some(out) = out {
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(out)?;
        writeln!(f, "{line}")?;
    }
    Ok(ExitCode::SUCCESS)
}

fn detect(args: DetectArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1 && args.batch >= 1, "--runs and --batch must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let model = resolve_model(&args.model, args.models.as_deref())?;
    anyhow::ensure!(args.rounds >= 1, "--rounds must be at least 1");
    let bar = progress(args.runs * args.rounds, format!("{} {}x{} batch {}", model.display(), args.size, args.size, args.batch));
    let mut row = bench_detect(&device, &model, args.size, args.batch, args.runs, args.rounds, !args.no_peers, &|i| bar.set_position(i as u64))?;
    bar.finish_and_clear();
    if let Some(path) = args.image.clone().or_else(default_bench_picture) {
        let img = image::open(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?.to_rgba8();
        let images = vec![&img; args.batch];
        let (ms, found) = sheepdog_engine::bench::time_detect_end_to_end(&device, &model, args.size, &images, args.runs)?;
        row.end_to_end_ms = Some(ms);
        row.end_to_end_input = Some(format!("{} ({}x{}) x{}, {found} detections", path.display(), img.width(), img.height(), args.batch));
    }
    if args.profile {
        print_profile(&sheepdog_engine::bench::profile_detect(&device, &model, args.size, args.batch)?, args.json);
    }
    report(&row, args.json, args.out.as_deref())
}

/// The first frame of the campus video in the shared folder, if it is there.
fn default_bench_picture() -> Option<PathBuf> {
    let dir = sheepdog_robot_io::shared_dir().join("data/vtest");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir).ok()?.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("jpg"))).collect();
    frames.sort();
    frames.into_iter().next()
}
