//! Localisation and mapping (DESIGN.md, "Localisation"): point clouds in
//! PCD, the NDT map, scoring and optimiser kept apart, the localiser, the
//! 3D-to-2D scan and the occupancy grid for planning.
//!
//! - [`cloud`]: the point cloud, voxel-grid downsampling and cropping.
//! - [`pcd`]: PCD read (ASCII, binary, binary_compressed) and write.
//! - [`grid`]: the occupancy grid, the map every planner reads.

pub mod cloud;
pub mod error;
pub mod grid;
pub mod pcd;

pub use cloud::{crop, voxel_grid, PointCloud};
pub use error::{LocalizationError, PcdPlace, Result};
pub use grid::{Cell, OccupancyGrid};
pub use pcd::{encode_pcd, parse_pcd, read_pcd, read_pcd_with, write_pcd, NanPolicy, PcdEncoding, PcdReadOptions};
