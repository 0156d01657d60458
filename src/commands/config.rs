//! `sheepdog config`: the robot configuration (`robot.toml`): print every
//! default, or check a file.

use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_mission::RobotConfig;

#[derive(clap::Args)]
pub struct Args {
    /// Print the whole configuration with its defaults (the paper's robot).
    #[arg(long)]
    pub print_defaults: bool,
    /// Check a robot.toml: parse it, validate every value, print the result.
    #[arg(long)]
    pub check: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.print_defaults {
        print!("{}", RobotConfig::defaults_toml()?);
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(path) = &args.check {
        let cfg = RobotConfig::load(path)?;
        eprintln!("{}: valid ({} cameras, LiDAR from {}, Laikago at {})", path.display(), cfg.cameras.len(), cfg.lidar.sensor_ip, cfg.laikago.robot);
        print!("{}", toml::to_string_pretty(&cfg)?);
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!("sheepdog config: give --print-defaults or --check FILE");
    Ok(ExitCode::from(2))
}
