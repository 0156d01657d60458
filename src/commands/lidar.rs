//! `sheepdog lidar FILE.pcap [--json]`: decode an RS-16 capture through the
//! driver and print, per sweep, its point count and first points.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_robot_io::capture::decode_pcap;

#[derive(clap::Args)]
pub struct Args {
    /// A pcap or pcapng capture (Wireshark's default; told by the magic) of the sensor's UDP traffic (MSOP 6699, DIFOP 7788).
    pub file: PathBuf,
    /// One JSON object per sweep: {"sweep", "points", "first": [[x, y, z, intensity, ring], ...]}.
    #[arg(long)]
    pub json: bool,
    /// How many points of each sweep to print.
    #[arg(long, default_value_t = 5)]
    pub first: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut i = 0usize;
    let mut write_err = None;
    let stats = decode_pcap(&args.file, |s| {
        let first: Vec<[f64; 5]> = s
            .points
            .iter()
            .take(args.first)
            .map(|p| [round4(p.x), round4(p.y), round4(p.z), p.intensity as f64, p.ring as f64])
            .collect();
        let r = if args.json {
            let first: Vec<serde_json::Value> =
                first.iter().map(|q| serde_json::json!([q[0], q[1], q[2], q[3] as u8, q[4] as u8])).collect();
            writeln!(out, "{}", serde_json::json!({"sweep": i, "points": s.points.len(), "first": first}))
        } else {
            let pts: Vec<String> = first.iter().map(|q| format!("({:.3}, {:.3}, {:.3}, i={}, ring={})", q[0], q[1], q[2], q[3], q[4])).collect();
            writeln!(out, "sweep {i}: {} points, t={:.6}; first: {}", s.points.len(), s.stamp, pts.join(" "))
        };
        if let Err(e) = r {
            write_err.get_or_insert(e);
        }
        i += 1;
    })?;
    if let Some(e) = write_err {
        // A closed pipe (e.g. `| head`) is not a decoding failure.
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(e.into());
        }
    }
    eprintln!(
        "{}: {} datagrams ({} MSOP, {} DIFOP, {} other), {} sweeps, {} points; dropped {} (last sweep may be partial)",
        args.file.display(),
        stats.datagrams,
        stats.msop,
        stats.difop,
        stats.other,
        stats.sweeps,
        stats.points,
        super::counts(&stats.dropped)
    );
    Ok(ExitCode::SUCCESS)
}

fn round4(v: f32) -> f64 {
    (v as f64 * 1e4).round() / 1e4
}
