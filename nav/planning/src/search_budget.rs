//! When an anytime search (the lattice ARA*'s refinements, the routing's
//! branch and bound) stops and returns its best answer so far.
//!
//! On the robot the budget is wall-clock time: the loop's period is real
//! and a plan that takes longer is late. In a stepped simulation the wall
//! clock is not the world's clock: a budget in seconds there makes the
//! answer depend on the machine's load, and one different path makes the
//! whole run diverge. There the budget is a count of work (expansions,
//! search nodes), so that a seed replays exactly on any machine.

use serde::{Deserialize, Serialize};

/// What an anytime search's budget counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchClock {
    /// Seconds of wall-clock time since the search started (the robot).
    #[default]
    Wall,
    /// Units of work (the search's own count); for stepped simulations.
    Work,
}
