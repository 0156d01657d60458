//! `sheepdog replay FILE.mcap`: feed a recording's sensor packets back
//! through the same RS-16 driver, in recorded order, and report per sweep;
//! with `--out NEW.mcap` (or `--loop`), run the recording through the whole
//! control loop instead (perception, localisation on the recorded odometry,
//! social graph, crowds, mission, safety) as a `Robot` over the recording,
//! and write what it computed as a new recording with the simulator's
//! channels. The file is streamed (one chunk in memory at a time); damaged
//! chunks are reported by byte offset and skipped, and the exit status is 1
//! when anything was skipped or the file has no footer (its writer died).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_robot_io::mcap::{recover, replay_stream, McapReader};
use sheepdog_robot_io::types::LidarSweep;

#[derive(clap::Args)]
pub struct Args {
    /// The MCAP recording to replay.
    pub file: PathBuf,
    /// One JSON object per sweep (as `sheepdog lidar --json`).
    #[arg(long)]
    pub json: bool,
    /// Points of each sweep shown with --json.
    #[arg(long, default_value_t = 5)]
    pub first: usize,
    /// Also write every readable message into a new, finished recording
    /// (summary and footer), e.g. to open a killed recording in Foxglove.
    #[arg(long, value_name = "OUT.mcap")]
    pub recover: Option<PathBuf>,
    #[command(flatten)]
    pub through_loop: LoopArgs,
}

/// Running the recording through the control loop.
#[derive(clap::Args)]
pub struct LoopArgs {
    /// Run the recording through the control loop and record what it
    /// computed here (the simulator's channels: clouds, frames, transforms
    /// from the loop's own estimate, people, edges, crowds, mission).
    /// Needs raw packets in the recording (`sim --record FILE --raw-packets`).
    #[arg(long, value_name = "NEW.mcap", conflicts_with_all = ["recover", "json"])]
    pub out: Option<PathBuf>,
    /// Run through the control loop without writing a recording (the summary only).
    #[arg(long = "loop", conflicts_with_all = ["recover", "json"])]
    pub through_loop: bool,
    /// With the loop: pace to this multiple of real time (1: as recorded)
    /// [default: as fast as possible].
    #[arg(long, value_parser = positive_f64)]
    pub speed: Option<f64>,
    /// With the loop: the social-distancing result of every perception cycle
    /// as JSON lines (people, edges, crowds) to this file, `-` for stdout.
    #[arg(long, value_name = "FILE")]
    pub social: Option<PathBuf>,
    /// With the loop: the loop's pose estimate and the recorded true pose
    /// (t, x, y, yaw, true x, true y, true yaw every 0.1 s) as CSV.
    #[arg(long, value_name = "FILE")]
    pub trajectory: Option<PathBuf>,
    /// With the loop: robot configuration (social distances, safety; the rig
    /// and start pose come from the recording when it has them).
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: Option<PathBuf>,
    /// With the loop: its period, seconds (the simulator's and `run`'s default).
    #[arg(long, default_value_t = 0.01, value_parser = positive_f64)]
    pub step: f64,
    /// With the loop: people within this range of the robot enter the social
    /// graph, metres; 0 turns the perception off.
    #[arg(long, default_value_t = 10.0)]
    pub perception_range: f64,
    /// With --out: also keep the raw RS-16 packets (so the new recording replays too).
    #[arg(long)]
    pub raw_packets: bool,
    /// With --out: thin each cloud to one return per voxel of this size,
    /// metres (0: every return).
    #[arg(long, default_value_t = 0.5)]
    pub cloud_voxel: f64,
    #[command(flatten)]
    pub nets: super::PerceptionModels,
}

fn positive_f64(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

fn sweep_line(i: usize, s: &LidarSweep, args: &Args) -> String {
    if !args.json {
        return format!("sweep {i}: {} points, t={:.6}", s.points.len(), s.stamp);
    }
    let first: Vec<serde_json::Value> = s
        .points
        .iter()
        .take(args.first)
        .map(|p| serde_json::json!([(p.x as f64 * 1e4).round() / 1e4, (p.y as f64 * 1e4).round() / 1e4, (p.z as f64 * 1e4).round() / 1e4, p.intensity, p.ring]))
        .collect();
    serde_json::json!({"sweep": i, "points": s.points.len(), "first": first}).to_string()
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.through_loop.out.is_some() || args.through_loop.through_loop {
        return super::replay_loop::run(&args.file, &args.through_loop);
    }
    if let Some(dst) = &args.recover {
        super::ensure_parent(dst)?;
    }
    let reader = McapReader::open(&args.file)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut write_err: Option<std::io::Error> = None;
    let rep = replay_stream(reader, |i, s| match writeln!(out, "{}", sweep_line(i, s, &args)) {
        Ok(()) => true,
        Err(e) => {
            write_err = Some(e);
            false
        }
    })?;
    let flushed = out.flush();
    match write_err.map_or(flushed, Err) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        r => r?,
    }
    let topics: Vec<String> = rep.topics.iter().map(|(t, n)| format!("{t} ({n})")).collect();
    eprintln!("{}: {} messages on {}", args.file.display(), rep.messages, topics.join(", "));
    eprintln!(
        "replayed {} packets through the RS-16 driver: {} sweeps (recording holds {} point clouds), {} dropped, {} damaged chunks or records",
        rep.packets,
        rep.sweeps,
        rep.recorded_clouds,
        rep.dropped,
        rep.damaged.len()
    );
    for d in &rep.damaged {
        eprintln!("damaged: {d}");
    }
    if !rep.finished {
        eprintln!("incomplete: the recording has no footer (its writer was killed?); read up to its last complete chunk");
    }
    if rep.unknown_channel > 0 {
        eprintln!("note: {} messages on channels whose definition was lost", rep.unknown_channel);
    }
    if let Some(dst) = &args.recover {
        let r = recover(&args.file, dst)?;
        eprintln!("recovered {} messages into {} ({} on lost channels dropped)", r.messages, dst.display(), r.unknown_channel);
    }
    // a file without its footer lost its last chunk in the writer: that counts as skipped too
    Ok(if rep.damaged.is_empty() && rep.finished { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
