//! `sheepdog record`: record the RS-16's traffic to MCAP, live from UDP or
//! from a pcap capture (a simulated run records with `sheepdog sim --record`).

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use sheepdog_robot_io::capture::pcap_to_mcap;
use sheepdog_robot_io::lidar_udp::{record_rs16_udp, Rs16UdpConfig};
use sheepdog_robot_io::rs16::{DIFOP_PORT, MSOP_PORT};

#[derive(clap::Args)]
pub struct Args {
    /// Output MCAP file.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Convert this pcap or pcapng capture instead of listening on UDP.
    #[arg(long)]
    pub pcap: Option<PathBuf>,
    /// Seconds to listen on UDP.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// UDP port of the RS-16's point packets (MSOP).
    #[arg(long, default_value_t = MSOP_PORT)]
    pub msop_port: u16,
    /// UDP port of the RS-16's device packets (DIFOP).
    #[arg(long, default_value_t = DIFOP_PORT)]
    pub difop_port: u16,
    /// Local address to listen on: the interface facing the sensor
    /// (e.g. 192.168.1.102). Loopback by default; 0.0.0.0 (every
    /// interface) only when asked for.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// The sensor's address: packets from any other sender are dropped and counted.
    #[arg(long, value_name = "IP")]
    pub lidar_addr: Option<IpAddr>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    super::ensure_parent(&args.out)?;
    let stats = match &args.pcap {
        Some(p) => pcap_to_mcap(p, &args.out)?,
        None => {
            anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 1e6, "--duration must be positive and at most 1e6 s");
            if args.bind.is_unspecified() && args.lidar_addr.is_none() {
                eprintln!("warning: listening on every interface with no --lidar-addr: any host on the network can inject LiDAR packets");
            }
            let sensor = args.lidar_addr.map_or_else(|| "any sender".to_string(), |a| format!("sensor {a} only"));
            eprintln!("recording UDP {}:{} (MSOP) and {}:{} (DIFOP), {sensor}, for {} s", args.bind, args.msop_port, args.bind, args.difop_port, args.duration);
            let config = Rs16UdpConfig { bind_ip: args.bind, msop_port: args.msop_port, difop_port: args.difop_port, sensor_ip: args.lidar_addr };
            record_rs16_udp(&config, Duration::from_secs_f64(args.duration), &args.out)?
        }
    };
    eprintln!(
        "{}: {} MSOP, {} DIFOP packets, {} sweeps, {} points; dropped {}",
        args.out.display(),
        stats.msop,
        stats.difop,
        stats.sweeps,
        stats.points,
        super::counts(&stats.dropped)
    );
    Ok(ExitCode::SUCCESS)
}
