//! Localisation and mapping (DESIGN.md, "Localisation"): point clouds in
//! PCD, the NDT map, scoring and optimiser kept apart, the localiser, the
//! 3D-to-2D scan and the occupancy grid for planning.
//!
//! - [`bench_ndt`]: ours beside PCL's NDT on one scene: time, iterations, error, basin.
//! - [`correlative`]: correlative 2D scan matching (branch and bound over x, y, yaw).
//! - [`carmen`]: CARMEN laser logs (Radish) and relation files.
//! - [`relations`]: the relations metric of Kuemmerle et al. (2009).
//! - [`slam2d`]: 2D graph SLAM of a laser log: scan-to-map ICP, keyframes, loop closure, pose graph.
//! - [`icp2d`]: point-to-line ICP in 2D (the matcher's refinement stage), with a pose prior.
//! - [`loop_closure2d`]: loop-closure candidates, correlative search and its checks.
//! - [`map_picture`]: a PNG of a 2D mapping run (map, trajectories, loop edges).
//! - [`cloud`]: the point cloud, voxel-grid downsampling and cropping.
//! - [`pcd`]: PCD read (ASCII, binary, binary_compressed) and write.
//! - [`scan2d`]: the 3D-to-2D scan (closest return per bearing in a height band).
//! - [`ndt_map`]: the NDT map (voxels at several resolutions), cached beside its PCD.
//! - [`ndt_score`]: pose parametrisation, the scorer trait, NVTL; sums on the engine.
//! - [`ndt_optimize`]: Newton with backtracking, coarse to fine; the result and its health.
//! - [`pose_graph`]: SE(2) pose-graph optimisation (Gauss-Newton, sparse PCG, DCS robust kernel) for loop closure.
//! - [`occupancy`]: the grid from the map and live log-odds; PNG and map_server PGM/YAML.
//! - [`mapping`]: scan-to-map NDT odometry with keyframes; the map as a cloud.
//! - [`grid`]: the occupancy grid, the map every planner reads.
//! - [`synthetic`]: 16-beam sweeps ray-cast into the simulator's world (tests, benchmarks).

pub mod bench_ndt;
pub mod carmen;
pub mod cloud;
pub mod correlative;
pub mod error;
pub mod grid;
pub mod icp2d;
pub mod loop_closure2d;
pub mod loop_refine2d;
pub mod map_picture;
pub mod mapping;
pub mod ndt_incremental;
pub mod ndt_map;
pub mod ndt_optimize;
pub mod ndt_score;
pub mod occupancy;
pub mod pcd;
pub mod pose_graph;
pub mod relations;
pub mod scan2d;
pub mod slam2d;
pub mod synthetic;
/// The synthetic sweeps under the name tests use.
#[cfg(feature = "testing")]
pub mod testing {
    pub use crate::synthetic::*;
}

pub use cloud::{crop, voxel_grid, PointCloud};
pub use correlative::{CorrelativeGrid, SearchWindow};
pub use error::{LocalizationError, PcdPlace, Result};
pub use grid::{Cell, OccupancyGrid};
pub use pcd::{encode_pcd, parse_pcd, read_pcd, read_pcd_with, write_pcd, NanPolicy, PcdEncoding, PcdReadOptions};
pub use mapping::{Keyframe, Mapper, MappingConfig, MappingStep};
pub use ndt_incremental::IncrementalNdtMap;
pub use ndt_map::{NdtLayer, NdtMap, NdtMapConfig, NdtVoxel};
pub use ndt_score::{EngineScorer, NdtScorer, Pose6};
pub use scan2d::{scan2d, scan2d_from_lidar, Scan2d, Scan2dConfig};
pub use ndt_optimize::{NdtAlignConfig, NdtAligner, NdtResult};
pub use occupancy::{occupancy_from_map, read_map_server, read_png, write_map_server, write_png, LogOddsConfig, LogOddsGrid, OccupancyConfig};
