//! `sheepdog ndt align --map MAP.pcd --scan SCAN.pcd --init x,y,z,roll,pitch,yaw
//! [--res 1.0] [--backend] --json`: one NDT alignment of a scan against a map,
//! printed with its health; and `sheepdog occupancy --map MAP.pcd -o grid.png`:
//! the map's occupancy grid as PNG and as the ROS map_server pair.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde_json::json;
use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::{occupancy_from_map, read_pcd, write_map_server, NdtAlignConfig, NdtAligner, NdtMap, NdtMapConfig, OccupancyConfig, OccupancyGrid, Pose6};
use sheepdog_planning::{CostMap, CostMapConfig, PatrolGraph, PatrolGraphConfig};

#[derive(clap::Subcommand)]
pub enum NdtCommand {
    /// Align a scan (PCD, scan frame) against a map (PCD) from an initial pose.
    Align(AlignArgs),
}

#[derive(clap::Args)]
pub struct AlignArgs {
    /// The map (PCD) to align against.
    #[arg(long, value_name = "MAP.pcd")]
    map: PathBuf,
    /// The scan (PCD) to align.
    #[arg(long, value_name = "SCAN.pcd")]
    scan: PathBuf,
    /// The initial `world_from_scan`: x,y,z (m),roll,pitch,yaw (rad).
    #[arg(long, allow_hyphen_values = true, value_name = "x,y,z,roll,pitch,yaw")]
    init: String,
    /// One resolution (metres) instead of the map's 2, 1, 0.5 coarse to fine.
    #[arg(long)]
    res: Option<f64>,
    /// auto | gpu | cpu.
    #[arg(long)]
    backend: Option<String>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// Six comma-separated finite numbers.
fn parse_pose(s: &str) -> anyhow::Result<Pose6> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>().with_context(|| format!("--init {s}: {x:?} is not a number"))).collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(v.len() == 6 && v.iter().all(|x| x.is_finite()), "--init {s}: expected six finite numbers x,y,z,roll,pitch,yaw");
    Ok([v[0], v[1], v[2], v[3], v[4], v[5]])
}

pub fn run(cmd: NdtCommand) -> anyhow::Result<ExitCode> {
    let NdtCommand::Align(args) = cmd;
    let init = parse_pose(&args.init)?;
    let config = match args.res {
        Some(r) => NdtMapConfig { resolutions_m: vec![r], ..Default::default() },
        None => NdtMapConfig::default(),
    };
    let map = NdtMap::load_or_build(&args.map, &config)?;
    let scan = read_pcd(&args.scan)?.points;
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let mut aligner = NdtAligner::new(&map, &device, scan.len().max(1), NdtAlignConfig::default())?;
    let t0 = Instant::now();
    let r = aligner.align(&scan, &init)?;
    let align_ms = t0.elapsed().as_secs_f64() * 1e3;
    let out = json!({
        "pose": r.pose, "iterations": r.iterations, "converged": r.converged, "score": r.score, "nvtl": r.nvtl,
        "align_ms": align_ms, "backend": device.backend_name(), "adapter": device.adapter_name(),
        "degenerate_directions": r.degenerate_directions,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let p = r.pose;
        println!("pose x {:.4} y {:.4} z {:.4} m, roll {:.3} pitch {:.3} yaw {:.3} deg", p[0], p[1], p[2], p[3].to_degrees(), p[4].to_degrees(), p[5].to_degrees());
        println!("converged {} after {} iterations, score {:.1}, NVTL {:.3}, {align_ms:.1} ms on {}", r.converged, r.iterations, r.score, r.nvtl, device.adapter_name());
    }
    Ok(if r.converged { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

#[derive(clap::Args)]
pub struct OccupancyArgs {
    /// The map (PCD) whose occupancy grid is drawn.
    #[arg(long, value_name = "MAP.pcd")]
    map: PathBuf,
    /// The picture (grid, patrol graph, legend, scale bar); the map itself
    /// is the map_server pair (.pgm + .yaml) written beside it.
    #[arg(short, long, value_name = "grid.png")]
    out: PathBuf,
    /// Cell size, metres.
    #[arg(long, default_value_t = 0.1)]
    resolution: f64,
}

pub fn occupancy(args: OccupancyArgs) -> anyhow::Result<ExitCode> {
    let cloud = read_pcd(&args.map)?;
    let grid = occupancy_from_map(&cloud.points, &OccupancyConfig { resolution_m: args.resolution, ..Default::default() })?;
    super::ensure_parent(&args.out)?;
    let yaml = write_map_server(&grid, &args.out.with_extension("yaml"))?;
    let graph = occupancy_picture(&grid, &args.map, &args.out)?;
    eprintln!(
        "occupancy: {} x {} cells of {} m from {} points: {} (+ .pgm), picture {} (patrol graph: {} nodes, {} edges)",
        grid.width,
        grid.height,
        grid.resolution_m,
        cloud.len(),
        yaml.display(),
        args.out.display(),
        graph.nodes.len(),
        graph.edges.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// The picture a person reads: the grid, the patrol graph the mission
/// would derive from it (cost map with the planner's defaults), a title,
/// a legend and a metre scale bar.
pub fn occupancy_picture(grid: &OccupancyGrid, source: &Path, png: &Path) -> anyhow::Result<PatrolGraph> {
    let costmap = CostMap::from_grid(grid, &CostMapConfig::default());
    let graph = PatrolGraph::from_costmap(&costmap, &PatrolGraphConfig::default());
    let mut img = sheepdog_planning::draw(grid, &graph);
    let name = source.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let head = format!("occupancy grid of {name}");
    let sub = format!("{} x {} cells of {} m ({:.0} x {:.0} m)", grid.width, grid.height, grid.resolution_m, grid.width as f64 * grid.resolution_m, grid.height as f64 * grid.resolution_m);
    sheepdog_planning::annotate(&mut img, grid, &[&head, &sub], &sheepdog_planning::grid_legend(&graph));
    img.save(png).map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))?;
    Ok(graph)
}
