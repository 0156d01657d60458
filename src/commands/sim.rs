//! `sheepdog sim`: run the campus simulator with a waypoint patrol; prints a
//! summary, writes a bird's-eye PNG and optionally a JSON report, an MCAP
//! recording and a pcap of the LiDAR traffic. The perception cycle rides
//! along (every decoded sweep with the simulated cameras' boxes) and its last
//! cycle's tracks, social graph and crowds are drawn over the picture.

use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_robot_io::capture::run_sim_recorded_with;
use sheepdog_robot_io::sim::{Scenario, SimEvent};
use sheepdog_robot_io::types::default_camera_rig;

use super::sim_perception::SimPerception;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML (every field optional; without it the built-in campus runs).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Pace to this multiple of real time (default: as fast as possible).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Number of simulated pedestrians.
    #[arg(long)]
    pub pedestrians: Option<usize>,
    /// Replay real ETH/UCY trajectories instead (e.g. biwi_eth, students001).
    #[arg(long)]
    pub replay_peds: Option<String>,
    /// Record the run to MCAP.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// With --record: keep every n-th sweep as a point cloud (raw packets are all kept).
    #[arg(long, default_value_t = 10)]
    pub cloud_every: u64,
    /// Also write the LiDAR's UDP traffic as a pcap capture.
    #[arg(long)]
    pub pcap: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Bird's-eye PNG (default: next to the JSON report, else sim.png).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Perception cycle: people within this range of the robot enter the
    /// social graph, metres; 0 turns the perception off.
    #[arg(long, default_value_t = 10.0)]
    pub perception_range: f64,
    /// auto | gpu | cpu (the perception's LiDAR projection).
    #[arg(long)]
    pub backend: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut scn = match &args.scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::default(),
    };
    if let Some(s) = args.seed {
        scn.seed = s;
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d >= 0.0, "--duration must be a non-negative number of seconds");
        scn.duration_s = d;
    }
    if let Some(n) = args.pedestrians {
        scn.crowd.count = n;
    }
    if let Some(r) = &args.replay_peds {
        scn.crowd.replay = Some(r.clone());
    }
    if let Some(x) = args.speed {
        anyhow::ensure!(x > 0.0, "--speed must be positive");
    }
    let png = args.png.clone().unwrap_or_else(|| match &args.json {
        Some(j) => j.with_extension("png"),
        None => PathBuf::from("sim.png"),
    });
    anyhow::ensure!(args.perception_range.is_finite() && args.perception_range >= 0.0, "--perception-range must be a non-negative number of metres");
    let mut perception = if args.perception_range > 0.0 {
        let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
        eprintln!("perception: adapter {} (backend {})", device.adapter_name(), device.backend_name());
        Some(SimPerception::new(&device, &default_camera_rig(), args.perception_range)?)
    } else {
        None
    };
    let perceiving = perception.is_some();
    let report = {
        let mut feed = |e: SimEvent<'_>| {
            if let Some(p) = perception.as_mut() {
                p.on_event(e);
            }
        };
        let observer: Option<&mut dyn FnMut(SimEvent<'_>)> = if perceiving { Some(&mut feed) } else { None };
        run_sim_recorded_with(&scn, args.speed, Some(&png), args.record.as_deref(), args.pcap.as_deref(), true, args.cloud_every, observer)?
    };
    let perception_summary = match &perception {
        Some(p) => {
            p.draw_over(&png)?;
            Some(p.summary()?)
        }
        None => None,
    };
    eprintln!("sheepdog sim: seed {}, {:.0} s simulated in {:.1} s ({:.1}x real time)", report.seed, report.sim_seconds, report.wall_seconds, report.realtime_factor);
    eprintln!("  pedestrians       {:>10}", report.pedestrians);
    eprintln!("  robot distance    {:>10.1} m ({} waypoints reached)", report.robot_distance_m, report.waypoints_reached);
    eprintln!("  lidar             {:>10} sweeps, {} points, {} packets", report.lidar_sweeps, report.lidar_points, report.lidar_packets);
    eprintln!("  cameras           {:>10} frames, {} person boxes", report.camera_frames, report.person_boxes);
    eprintln!("  link              {:>10} commands sent, {} states received", report.commands_sent, report.states_received);
    eprintln!("  collisions        {:>10} robot-pedestrian contacts", report.collisions);
    eprintln!("  dropped packets   {:>10}", report.dropped_packets);
    if let Some(p) = &perception_summary {
        let t = &p["timings_ms_per_cycle"];
        eprintln!(
            "  perception        {:>10} cycles, {:.2} ms each (projection {:.2} ms), up to {} people and {} crowds at once, {} crowds seen",
            p["cycles"], t["total_ms"].as_f64().unwrap_or(f64::NAN), t["project_ms"].as_f64().unwrap_or(f64::NAN), p["most_people_in_graph"], p["most_crowds"], p["crowds_seen"]
        );
    }
    eprintln!("  picture           {}", png.display());
    if let Some(r) = &args.record {
        eprintln!("  recording         {}", r.display());
    }
    if let Some(j) = &args.json {
        let mut value = serde_json::to_value(&report)?;
        if let (Some(p), Some(obj)) = (perception_summary, value.as_object_mut()) {
            obj.insert("perception".into(), p);
        }
        std::fs::write(j, serde_json::to_string_pretty(&value)?).map_err(|e| anyhow::anyhow!("{}: {e}", j.display()))?;
        eprintln!("  report            {}", j.display());
    }
    Ok(ExitCode::SUCCESS)
}
