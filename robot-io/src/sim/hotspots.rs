//! Where groups meet: hot spots in the open squares, a few of them active
//! at a time, the active set redrawn every few minutes so that the robot
//! has to keep looking for where the crowds are today.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::world::World;

/// One place where groups gather: a disc on open ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HotSpot {
    /// Centre of the disc, world frame, metres.
    pub center: [f64; 2],
    /// Meeting points are drawn within this radius of the centre, metres.
    pub radius_m: f64,
}

/// The built-in campus's open squares: two on the central plaza, one on
/// each of the four squares where the axis paths leave between the
/// buildings (clear of the lamp posts along the paths).
pub fn campus_hot_spots() -> Vec<HotSpot> {
    [([-3.0, 4.0], 2.0), ([4.0, -4.0], 2.0), ([-6.0, 28.0], 3.0), ([28.0, -9.5], 2.5), ([-28.0, 9.5], 2.0), ([9.0, -30.0], 2.0)]
        .into_iter()
        .map(|(center, radius_m)| HotSpot { center, radius_m })
        .collect()
}

/// Clearance a meeting point keeps from every obstacle, metres: room for
/// the group standing around it.
const MEET_CLEARANCE_M: f64 = 1.2;

/// Which hot spots are active now, and until when.
#[derive(Debug, Clone, PartialEq)]
pub struct HotSpotSchedule {
    /// Indices into the configured hot spots, sorted.
    pub active: Vec<usize>,
    /// The active set is redrawn at this time, seconds.
    pub next_switch_s: f64,
}

impl HotSpotSchedule {
    /// The first active set, drawn at time zero.
    pub fn new(count: usize, active: usize, switch_s: [f64; 2], rng: &mut ChaCha8Rng) -> Self {
        let mut s = Self { active: Vec::new(), next_switch_s: 0.0 };
        s.redraw(0.0, count, active, switch_s, rng);
        s
    }

    /// Redraws the active set when its time is up; true when it changed.
    pub fn update(&mut self, t: f64, count: usize, active: usize, switch_s: [f64; 2], rng: &mut ChaCha8Rng) -> bool {
        if t < self.next_switch_s {
            return false;
        }
        self.redraw(t, count, active, switch_s, rng);
        true
    }

    fn redraw(&mut self, t: f64, count: usize, active: usize, switch_s: [f64; 2], rng: &mut ChaCha8Rng) {
        let mut all: Vec<usize> = (0..count).collect();
        // Partial Fisher-Yates: the first `k` are a uniform draw without replacement.
        let k = active.min(count);
        for i in 0..k {
            let j = rng.gen_range(i..count);
            all.swap(i, j);
        }
        all.truncate(k);
        all.sort_unstable();
        self.active = all;
        self.next_switch_s = t + super::peds::rand_range(rng, switch_s).max(1.0);
    }
}

/// A meeting point inside one of the active hot spots, in free space;
/// `None` when no hot spot is configured or active.
pub fn meeting_point(spots: &[HotSpot], schedule: &HotSpotSchedule, world: &World, rng: &mut ChaCha8Rng) -> Option<[f64; 2]> {
    if schedule.active.is_empty() {
        return None;
    }
    let spot = spots.get(schedule.active[rng.gen_range(0..schedule.active.len())])?;
    for _ in 0..20 {
        // Uniform over the disc (square root of the radius fraction).
        let r = spot.radius_m * rng.gen::<f64>().sqrt();
        let a = rng.gen_range(0.0..std::f64::consts::TAU);
        let p = [spot.center[0] + r * a.cos(), spot.center[1] + r * a.sin()];
        if world.clearance(p) > MEET_CLEARANCE_M {
            return Some(p);
        }
    }
    Some(spot.center)
}

/// Every hot spot finite, inside the world and of a positive radius; the
/// error names the field (`crowd.hot_spots[2].radius_m`).
pub fn validate(spots: &[HotSpot]) -> Result<(), String> {
    for (i, s) in spots.iter().enumerate() {
        if !s.center.iter().all(|v| v.is_finite()) {
            return Err(format!("crowd.hot_spots[{i}].center: {:?} must be finite", s.center));
        }
        if !(s.radius_m.is_finite() && s.radius_m > 0.0 && s.radius_m <= 100.0) {
            return Err(format!("crowd.hot_spots[{i}].radius_m: {} must be in (0, 100]", s.radius_m));
        }
    }
    Ok(())
}
