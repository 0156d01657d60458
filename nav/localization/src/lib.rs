//! Localisation and mapping (DESIGN.md, "Localisation"): point clouds in
//! PCD, the NDT map, scoring and optimiser kept apart, the localiser, the
//! 3D-to-2D scan and the occupancy grid for planning.
//!
//! - [`grid`]: the occupancy grid, the map every planner reads.

pub mod grid;

pub use grid::{Cell, OccupancyGrid};
