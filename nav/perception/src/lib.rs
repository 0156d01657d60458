//! sheepdog world-frame reasoning (see DESIGN.md).
//!
//! What lives here so far (issue 5, the CPU and world-frame parts):
//! - [`lp`]: the small 2D linear program of RVO2/ORCA.
//! - [`frvo`]: Frontal RVO pedestrian motion model, one- and multi-step prediction.
//! - [`eth_ucy`]: the ETH/UCY trajectory files, parsed with errors naming file and line.
//! - [`eval_predict`]: the standard 8-observed / 12-predicted ADE/FDE protocol.
//! - [`predict_tuning`]: the settings chosen on training scenes, and the leave-one-scene-out score.
//! - [`hungarian`]: maximum-weight rectangular assignment.
//! - [`mot`]: ID-switch bookkeeping against ground truth.
//! - [`mot_metrics`]: CLEAR MOT, IDF1 and HOTA as py-motmetrics and TrackEval compute them.
//! - [`box_tracker`]: image-plane tracker of one camera (DeepSORT / ByteTrack style), for videos.
//! - [`tracking`]: DensePeds-style tracker (F-RVO prediction, appearance then IoU matching).
//! - [`social_graph`]: social graph (safe / warning / danger edges) and crowd graph.
//! - [`draw`]: bird's-eye PNG of people, social edges and crowds.
//! - [`person_position`]: robust LiDAR depth (RANSAC) and visual fallback to a world position.
//! - [`perception`]: the assembled cycle (detect, embed, project, locate, track, graphs), timed per stage.
//! - [`shared`]: where the read-only shared data lives.

pub mod box_tracker;
pub mod draw;
pub mod error;
pub mod eth_ucy;
pub mod eval_predict;
pub mod frvo;
pub mod geometry;
pub mod hungarian;
pub mod lp;
pub mod mot;
pub mod mot_metrics;
pub mod perception;
pub mod predict_tuning;
pub mod person_position;
pub mod shared;
pub mod social_frame;
pub mod social_graph;
pub mod tracking;

pub use error::NavError;

/// 2D vector in metres (world frame, x forward, y left) or pixels, as the field says.
pub type Vec2 = nalgebra::Vector2<f64>;
