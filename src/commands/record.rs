//! `sheepdog record`: record the RS-16's traffic to MCAP, live from UDP or
//! from a pcap capture (a simulated run records with `sheepdog sim --record`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use sheepdog_robot_io::capture::{pcap_to_mcap, record_udp};
use sheepdog_robot_io::rs16::{DIFOP_PORT, MSOP_PORT};

#[derive(clap::Args)]
pub struct Args {
    /// Output MCAP file.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Convert this pcap capture instead of listening on UDP.
    #[arg(long)]
    pub pcap: Option<PathBuf>,
    /// Seconds to listen on UDP.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    #[arg(long, default_value_t = MSOP_PORT)]
    pub msop_port: u16,
    #[arg(long, default_value_t = DIFOP_PORT)]
    pub difop_port: u16,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let stats = match &args.pcap {
        Some(p) => pcap_to_mcap(p, &args.out)?,
        None => {
            anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0, "--duration must be positive");
            eprintln!("recording UDP {} (MSOP) and {} (DIFOP) for {} s", args.msop_port, args.difop_port, args.duration);
            record_udp(args.msop_port, args.difop_port, Duration::from_secs_f64(args.duration), &args.out)?
        }
    };
    eprintln!(
        "{}: {} MSOP, {} DIFOP packets, {} sweeps, {} points; dropped {:?}",
        args.out.display(),
        stats.msop,
        stats.difop,
        stats.sweeps,
        stats.points,
        stats.dropped
    );
    Ok(ExitCode::SUCCESS)
}
