//! Mapping beside the loop: every sweep the loop sees, deskewed, in the
//! robot frame, without the people the perception saw, goes to the
//! localisation crate's scan-to-map [`Mapper`] with the odometry's
//! increment since the previous sweep as its prior. `sheepdog sim
//! --build-map` and `sheepdog eval localize` feed it from the loop's
//! observations and write its map as PCD.

use std::path::Path;

use nalgebra::Isometry3;
use sheepdog_engine::Device;
use sheepdog_localization::{write_pcd, Mapper, MappingConfig, MappingStep, PcdEncoding, PointCloud};
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::Pose2;

use crate::ndt_localiser::{prepare_scan, relative, NdtLocaliserConfig};

pub struct MapBuilder {
    mapper: Mapper,
    robot_from_lidar: Isometry3<f64>,
    scan: NdtLocaliserConfig,
    last_odom: Option<Pose2>,
    /// Odometry at the previous sweep.
    odom_at_sweep: Option<Pose2>,
    velocity: [f64; 3],
}

impl MapBuilder {
    pub fn new(device: &Device, start_world: Pose2, robot_from_lidar: Isometry3<f64>, config: MappingConfig) -> Self {
        let start = [start_world.x, start_world.y, 0.0, 0.0, 0.0, start_world.yaw];
        // The sweep is kept finer than the localiser matches it: the map is made of it.
        let scan = NdtLocaliserConfig { scan_leaf_m: config.keyframe_leaf_m, ..Default::default() };
        Self { mapper: Mapper::new(device, start, config), robot_from_lidar, scan, last_odom: None, odom_at_sweep: None, velocity: [0.0; 3] }
    }

    /// One loop step's observations; the mapping step when a sweep came.
    pub fn observe(&mut self, obs: &Observations, people_world: &[[f64; 2]]) -> sheepdog_localization::Result<Option<MappingStep>> {
        if let Some(s) = &obs.state {
            self.last_odom = Some(s.pose_odom_from_robot);
            self.velocity = [s.forward, s.side, s.yaw_rate];
        }
        let (Some(sweep), Some(odom)) = (obs.sweeps.last(), self.last_odom) else { return Ok(None) };
        let inc = self.odom_at_sweep.map_or(Pose2::default(), |prev| relative(prev, odom));
        self.odom_at_sweep = Some(odom);
        let p = self.mapper.pose();
        let here = Pose2 { x: p[0], y: p[1], yaw: p[5] };
        let scan = prepare_scan(sweep, &self.robot_from_lidar, self.velocity, crate::stages::compose(here, inc), people_world, &self.scan);
        self.mapper.add_scan(&scan, &[inc.x, inc.y, 0.0, 0.0, 0.0, inc.yaw]).map(Some)
    }

    pub fn mapper(&self) -> &Mapper {
        &self.mapper
    }

    /// The map so far, voxel-filtered.
    pub fn map(&self) -> sheepdog_localization::Result<PointCloud> {
        self.mapper.map_cloud()
    }

    /// Writes the map as binary PCD; returns its point count.
    pub fn write(&self, path: &Path) -> sheepdog_localization::Result<usize> {
        let cloud = self.map()?;
        write_pcd(path, &cloud, PcdEncoding::Binary)?;
        Ok(cloud.len())
    }
}
