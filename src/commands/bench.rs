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
    /// Detector latency and GFLOP/s beside the adapter's GEMM ceiling.
    Detect(DetectArgs),
}

#[derive(clap::Args)]
pub struct DetectArgs {
    #[arg(long, default_value = "yolov8n")]
    model: String,
    #[arg(long)]
    models: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    #[arg(long, default_value_t = 640)]
    size: usize,
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Timed runs after one warm-up (the median is reported).
    #[arg(long, default_value_t = 10)]
    runs: usize,
    /// Print the row as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also append the JSON row to this file (e.g. benches/results/detect.json).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Detect(args) => detect(args),
    }
}

fn detect(args: DetectArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.runs >= 1, "--runs must be at least 1");
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    eprintln!("adapter: {} (backend {})", device.adapter_name(), device.backend_name());
    let model = resolve_model(&args.model, args.models.as_deref())?;
    let bar = ProgressBar::new(args.runs as u64);
    bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} runs").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(format!("{} {}x{} batch {}", model.display(), args.size, args.size, args.batch));
    let row = bench_detect(&device, &model, args.size, args.batch, args.runs, &|i| bar.set_position(i as u64))?;
    bar.finish_and_clear();
    let line = serde_json::to_string(&row)?;
    if args.json {
        println!("{line}");
    } else {
        println!("{}\n{}", BenchRow::table_header(), row.table_line());
    }
    if let Some(out) = &args.out {
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(out)?;
        writeln!(f, "{line}")?;
    }
    Ok(ExitCode::SUCCESS)
}
