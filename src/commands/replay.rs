//! `sheepdog replay FILE.mcap`: feed a recording's sensor packets back
//! through the same RS-16 driver, in recorded order, and report per sweep.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_robot_io::mcap::{replay_lidar, McapFile};

#[derive(clap::Args)]
pub struct Args {
    pub file: PathBuf,
    /// One JSON object per sweep (as `sheepdog lidar --json`).
    #[arg(long)]
    pub json: bool,
    #[arg(long, default_value_t = 5)]
    pub first: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let file = McapFile::read(&args.file)?;
    let rep = replay_lidar(&file);
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (i, s) in rep.sweeps.iter().enumerate() {
        let first: Vec<serde_json::Value> = s
            .points
            .iter()
            .take(args.first)
            .map(|p| serde_json::json!([(p.x as f64 * 1e4).round() / 1e4, (p.y as f64 * 1e4).round() / 1e4, (p.z as f64 * 1e4).round() / 1e4, p.intensity, p.ring]))
            .collect();
        let r = if args.json {
            writeln!(out, "{}", serde_json::json!({"sweep": i, "points": s.points.len(), "first": first}))
        } else {
            writeln!(out, "sweep {i}: {} points, t={:.6}", s.points.len(), s.stamp)
        };
        match r {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break,
            r => r?,
        }
    }
    let mut topics: Vec<String> = Vec::new();
    for (id, c) in &file.channels {
        let n = file.messages.iter().filter(|m| m.channel_id == *id).count();
        topics.push(format!("{} ({n})", c.topic));
    }
    eprintln!("{}: {} messages on {}", args.file.display(), file.messages.len(), topics.join(", "));
    eprintln!(
        "replayed {} packets through the RS-16 driver: {} sweeps (recording holds {} point clouds), {} dropped, {} malformed records",
        rep.packets,
        rep.sweeps.len(),
        rep.recorded_clouds,
        rep.dropped,
        file.bad_records
    );
    Ok(ExitCode::SUCCESS)
}
