//! The `sheepdog` command line. Each subcommand lives in `src/commands/<name>.rs`
//! and exposes `Args` (clap) and `run(args) -> anyhow::Result<ExitCode>`.
//! This file only parses and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod commands;

#[derive(Parser)]
#[command(name = "sheepdog", version, about = "Autonomous social-distancing patrol robot")]
struct Cli {
    /// Log filter (tracing's env-filter syntax), e.g. `info` or `sheepdog_engine=debug`.
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Detect objects (people) in images with a YOLO network on the engine.
    Detect(commands::detect::Args),
    /// Re-id embeddings of person boxes in an image (OSNet on the engine).
    Embed(commands::embed::Args),
    /// Convert an ONNX model (with external data) to one safetensors file.
    ImportOnnx(commands::import_onnx::Args),
    /// Benchmarks: ours beside the machine's ceiling or a peer.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
    // -- robot-io commands (lidar, sim, record, replay) are added below this line --
    /// Decode an RS-16 pcap or pcapng capture and print each sweep's points.
    Lidar(commands::lidar::Args),
    /// Run the control loop on the simulated robot (campus or a scene) and report.
    Sim(commands::sim::Args),
    /// Run the control loop on the real robot's interfaces (addresses from robot.toml).
    Run(commands::run::Args),
    /// The robot configuration (robot.toml): print the defaults or check a file.
    Config(commands::config::Args),
    /// Record the RS-16's traffic (UDP, or a pcap / pcapng capture) to MCAP.
    Record(commands::record::Args),
    /// Replay an MCAP recording through the drivers, or through the whole control loop (--out NEW.mcap).
    Replay(commands::replay::Args),
    // -- nav commands (eval, track) are added below this line --
    /// Evaluations against ground truth (trajectory prediction on ETH/UCY, ...).
    #[command(subcommand)]
    Eval(commands::eval::EvalCommand),
    /// Track people through a video (frames in a directory, or a video file or stream): YOLOv8n + OSNet + DensePeds.
    Track(commands::track::Args),
    /// NDT scan matching: align a scan against a map.
    #[command(subcommand)]
    Ndt(commands::ndt::NdtCommand),
    /// The occupancy grid of a map (PNG and the ROS map_server PGM/YAML).
    Occupancy(commands::ndt::OccupancyArgs),
    /// Build a map (PCD) from a recording: scan-to-map NDT, keyframes, loop closure.
    Map(commands::map::Args),
    /// Train a learned policy (CrowdMove) in the 2-D training world.
    #[command(subcommand)]
    Train(commands::train::TrainCommand),
}

/// A write to a closed pipe (`sheepdog detect --json | head`) ends the
/// process quietly, as it does for every Unix tool, instead of a panic.
fn quiet_broken_pipes() {
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal at start-up,
    // before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Mesa's Vulkan loader complains on stderr ("XDG_RUNTIME_DIR is invalid")
/// when the variable is unset or names no private folder, as in a service
/// or a container; give it a private one before any adapter is created.
fn private_runtime_dir() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    let valid = std::env::var_os("XDG_RUNTIME_DIR").map(std::path::PathBuf::from).and_then(|d| std::fs::metadata(d).ok()).is_some_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o077 == 0);
    if valid {
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-runtime-{uid}"));
    let made = std::fs::create_dir_all(&dir).and_then(|_| std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)));
    if made.is_ok() && std::fs::metadata(&dir).is_ok_and(|m| m.uid() == uid) {
        // Single-threaded here: nothing reads the environment concurrently.
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

fn main() -> ExitCode {
    quiet_broken_pipes();
    private_runtime_dir();
    let cli = Cli::parse();
    let filter = std::env::var("RUST_LOG").unwrap_or_else(|_| cli.log.clone());
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(filter))
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let result = match cli.command {
        Command::Detect(args) => commands::detect::run(args),
        Command::Embed(args) => commands::embed::run(args),
        Command::ImportOnnx(args) => commands::import_onnx::run(args),
        Command::Bench(cmd) => commands::bench::run(cmd),
        Command::Lidar(args) => commands::lidar::run(args),
        Command::Sim(args) => commands::sim::run(args),
        Command::Run(args) => commands::run::run(args),
        Command::Config(args) => commands::config::run(args),
        Command::Record(args) => commands::record::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::Eval(cmd) => commands::eval::run(cmd),
        Command::Track(args) => commands::track::run(args),
        Command::Ndt(cmd) => commands::ndt::run(cmd),
        Command::Occupancy(args) => commands::ndt::occupancy(args),
        Command::Map(args) => commands::map::run(args),
        Command::Train(cmd) => commands::train::run(cmd),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
