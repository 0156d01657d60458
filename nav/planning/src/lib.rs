//! Planning (DESIGN.md, "The mission"): where to go and how to get there.
//!
//! - [`costmap`]: the inflated cost map from the occupancy grid, grid
//!   distances (Dijkstra / A*) between world points.
//! - [`routing`]: crowd-aware routing, the paper's depth-first branch and
//!   bound over crowds with time windows.
//! - [`lattice`]: the state-lattice planner (motion primitives, ARA*).
//! - [`patrol_graph`]: the topological graph of the free space, drawn.
//! - [`heat_map`]: the crowd heat map over its nodes, learned, decaying, saved as JSON.
//! - [`patrol`]: the choice of direction at each node.
//! - [`search_budget`]: what the anytime searches' budgets count (wall clock or work).
//! - [`follower`]: the pure-pursuit path follower.
//! - [`test_maps`]: synthetic grids for tests and benchmarks.
//! - [`bench`]: routing and lattice timings for `sheepdog bench route`.

pub mod bench;
pub mod costmap;
pub mod error;
pub mod follower;
pub mod heat_map;
pub mod lattice;
pub mod patrol;
pub mod patrol_graph;
pub mod routing;
pub mod search_budget;
pub mod test_maps;

pub use costmap::{grid_path_length, path_lengths_from, CostMap, CostMapConfig, DistanceField, UnknownCells};
pub use routing::{evaluate_route, exhaustive_route, plan_route, Crowd, LengthMatrix, Route, RouteStart, RoutingConfig};
pub use error::PlanningError;
pub use lattice::{LatticeConfig, LatticePath, LatticePlanner, Motion};
pub use patrol_graph::{annotate, draw, draw_marker, draw_path, grid_legend, grid_px, NodeKind, PatrolEdge, PatrolGraph, PatrolGraphConfig, PatrolNode};
pub use heat_map::{draw_heat, HeatMap};
pub use patrol::{choose_next, PatrolWeights};
pub use search_budget::SearchClock;
pub use follower::{FollowCommand, PurePursuit, PurePursuitConfig};
