//! `sheepdog replay FILE.mcap`: feed a recording's sensor packets back
//! through the same RS-16 driver, in recorded order, and report per sweep.
//! The file is streamed (one chunk in memory at a time); damaged chunks are
//! reported by byte offset and skipped, and the exit status is 1 when
//! anything was skipped or the file has no footer (its writer died).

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
