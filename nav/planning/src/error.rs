//! The planning crate's error type.

use std::path::PathBuf;

/// What can go wrong in planning: points off the map, goals nobody can
/// reach, and heat-map files from outside.
#[derive(Debug, thiserror::Error)]
pub enum PlanningError {
    #[error("{what} ({x:.2}, {y:.2}) m is outside the grid")]
    OutsideGrid { what: &'static str, x: f64, y: f64 },
    #[error("{what} ({x:.2}, {y:.2}) m is in an obstacle or its inflation (no free cell within reach)")]
    Blocked { what: &'static str, x: f64, y: f64 },
    #[error("no path from ({from_x:.2}, {from_y:.2}) to ({to_x:.2}, {to_y:.2}) m")]
    NoPath { from_x: f64, from_y: f64, to_x: f64, to_y: f64 },
    #[error("invalid input: {0}")]
    Invalid(String),
    #[error("heat map file {path}: {source}")]
    HeatMapIo {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("heat map file {path}: malformed: {message}")]
    HeatMapFormat { path: PathBuf, message: String },
}
