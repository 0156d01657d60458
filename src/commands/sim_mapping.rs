//! `sheepdog sim --build-map MAP.pcd` and `--localiser ndt --map MAP.pcd`:
//! the map builder fed beside the loop, and the NDT localiser put into it.

use std::path::PathBuf;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_mission::map_builder::MapBuilder;
use sheepdog_mission::stages::Localiser;
use sheepdog_mission::{NdtLocaliser, NdtLocaliserConfig, RobotConfig};
use sheepdog_perception::perception::CycleOutput;

/// The localiser `--localiser` names: None keeps the loop's odometry.
pub fn localiser_of(name: &str, map: Option<&PathBuf>, backend: Option<&str>, cfg: &RobotConfig) -> anyhow::Result<Option<Box<dyn Localiser>>> {
    match name {
        "odometry" => Ok(None),
        "ndt" => {
            let path = map.ok_or_else(|| anyhow::anyhow!("--localiser ndt needs --map MAP.pcd (build one with --build-map)"))?;
            let device = Device::new(BackendKind::resolve(backend)?)?;
            eprintln!("localiser: NDT on {}, adapter {} (backend {})", path.display(), device.adapter_name(), device.backend_name());
            Ok(Some(Box::new(NdtLocaliser::from_pcd(path, &device, cfg.start_pose, cfg.robot_from_lidar(), NdtLocaliserConfig::default())?)))
        }
        other => anyhow::bail!("--localiser {other}: expected odometry or ndt"),
    }
}

/// A map builder when `--build-map` asks for one.
pub fn map_builder_of(path: Option<&PathBuf>, backend: Option<&str>, cfg: &RobotConfig) -> anyhow::Result<Option<MapBuilder>> {
    let Some(_) = path else { return Ok(None) };
    let device = Device::new(BackendKind::resolve(backend)?)?;
    Ok(Some(MapBuilder::new(&device, cfg.start_pose, cfg.robot_from_lidar(), Default::default())))
}

/// Where the perception's last cycle saw people (their returns stay out of the map).
pub fn people_of(cycle: Option<&CycleOutput>) -> Vec<[f64; 2]> {
    cycle.map(|c| c.graph.people.iter().map(|p| [p.position_world.x, p.position_world.y]).collect()).unwrap_or_default()
}

/// Writes the built map and says so.
pub fn finish_map(builder: &MapBuilder, path: &std::path::Path) -> anyhow::Result<()> {
    let points = builder.write(path)?;
    let m = builder.mapper();
    eprintln!("  map               {} ({} points, {} keyframes from {} sweeps, {} matches kept the odometry)", path.display(), points, m.keyframes().len(), m.sweeps, m.failed_matches);
    Ok(())
}

