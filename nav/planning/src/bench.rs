//! The planning benchmarks behind `sheepdog bench route`: crowd routing
//! (the branch and bound, exact and anytime, against exhaustive search) on
//! random crowds placed on a map's free cells, and the lattice planner's
//! time for paths of given lengths and for a re-plan.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::costmap::{CostMap, LETHAL};
use crate::lattice::{LatticeConfig, LatticePlanner};
use crate::routing::{exhaustive_route, plan_route, Crowd, LengthMatrix, RouteStart, RoutingConfig};
use crate::PlanningError;

/// Routing on one number of crowds, over several random instances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoutingRow {
    pub crowds: usize,
    pub instances: usize,
    /// Grid path lengths between all crowds and the robot (the routing's input), median ms.
    pub lengths_ms_median: f64,
    /// The branch and bound with an unbounded budget: median and worst ms, all proven optimal?
    pub exact_ms_median: f64,
    pub exact_ms_max: f64,
    pub exact_all_proven: bool,
    /// With the mission's 10 ms budget: median ms, how many proven, worst cost gap to the exact.
    pub anytime_ms_median: f64,
    pub anytime_proven: usize,
    pub anytime_worst_gap: f64,
    /// Exhaustive search (up to 10 crowds): median ms and whether the branch and bound matched it every time.
    pub exhaustive_ms_median: Option<f64>,
    pub matches_exhaustive: Option<bool>,
}

/// One lattice case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatticeRow {
    pub case: String,
    pub start_world: [f64; 3],
    pub goal_world: [f64; 2],
    pub length_m: f64,
    /// Wall time of the call (heuristic included unless re-used), median over the runs, ms.
    pub ms_median: f64,
    pub ms_max: f64,
    pub epsilon: f64,
    pub expansions: usize,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Random free cells with at least `clearance_m` of clearance.
fn free_points(costmap: &CostMap, n: usize, clearance_m: f64, rng: &mut impl Rng) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(n);
    let mut tries = 0;
    while out.len() < n && tries < 1_000_000 {
        tries += 1;
        let (c, r) = (rng.gen_range(0..costmap.width), rng.gen_range(0..costmap.height));
        if costmap.cost(c, r) < LETHAL && costmap.clearance_m(c, r) >= clearance_m {
            out.push(costmap.center_of(c, r));
        }
    }
    out
}

/// Routing for each crowd count, `instances` random instances each (seeded).
pub fn bench_routing(costmap: &CostMap, counts: &[usize], instances: usize, seed: u64) -> Result<Vec<RoutingRow>, PlanningError> {
    let coarse = costmap.coarsened(4);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    for &n in counts {
        let (mut len_ms, mut exact_ms, mut any_ms, mut exh_ms) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut all_proven, mut any_proven, mut worst_gap, mut matches) = (true, 0, 0.0f64, true);
        for _ in 0..instances {
            let pts = free_points(costmap, n + 1, 1.0, &mut rng);
            if pts.len() < n + 1 {
                return Err(PlanningError::Invalid(format!("bench: the map has fewer than {} free cells with 1 m clearance", n + 1)));
            }
            let crowds: Vec<Crowd> = pts[1..]
                .iter()
                .enumerate()
                .map(|(i, &p)| Crowd { id: i as u64, position_world: p, weight: rng.gen_range(2..8) as f64, window_end_s: rng.gen_range(60.0..600.0) })
                .collect();
            let start = RouteStart { position_world: pts[0], time_s: 0.0 };
            let t = Instant::now();
            let lengths = LengthMatrix::on_grid(&coarse, pts[0], &crowds, 2.0)?;
            len_ms.push(t.elapsed().as_secs_f64() * 1e3);
            let exact_cfg = RoutingConfig { time_budget_s: 60.0, ..RoutingConfig::default() };
            let t = Instant::now();
            let exact = plan_route(&start, &crowds, &lengths, &exact_cfg)?;
            exact_ms.push(t.elapsed().as_secs_f64() * 1e3);
            all_proven &= exact.proven_optimal;
            let any_cfg = RoutingConfig { time_budget_s: 0.01, ..RoutingConfig::default() };
            let t = Instant::now();
            let anytime = plan_route(&start, &crowds, &lengths, &any_cfg)?;
            any_ms.push(t.elapsed().as_secs_f64() * 1e3);
            any_proven += usize::from(anytime.proven_optimal);
            worst_gap = worst_gap.max(anytime.cost - exact.cost);
            if n <= 10 {
                let t = Instant::now();
                let exh = exhaustive_route(&start, &crowds, &lengths, &exact_cfg)?;
                exh_ms.push(t.elapsed().as_secs_f64() * 1e3);
                matches &= (exh.cost - exact.cost).abs() < 1e-9;
            }
        }
        rows.push(RoutingRow {
            crowds: n,
            instances,
            lengths_ms_median: median(&mut len_ms),
            exact_ms_median: median(&mut exact_ms),
            exact_ms_max: exact_ms.iter().copied().fold(0.0, f64::max),
            exact_all_proven: all_proven,
            anytime_ms_median: median(&mut any_ms),
            anytime_proven: any_proven,
            anytime_worst_gap: worst_gap,
            exhaustive_ms_median: (n <= 10).then(|| median(&mut exh_ms)),
            matches_exhaustive: (n <= 10).then_some(matches),
        });
        tracing::info!(crowds = n, "routing bench row done");
    }
    Ok(rows)
}

/// Plans each case `runs` times from a fresh planner (the heuristic built
/// each time), then re-plans: from a pose one metre along the last path to
/// the same goal (the heuristic re-used), as the loop does when the robot strays.
pub fn bench_lattice(costmap: &CostMap, cases: &[(String, [f64; 3], [f64; 2])], config: &LatticeConfig, runs: usize) -> Result<Vec<LatticeRow>, PlanningError> {
    let mut rows = Vec::new();
    for (name, start, goal) in cases {
        let mut ms = Vec::new();
        let mut last = None;
        for _ in 0..runs.max(1) {
            let mut planner = LatticePlanner::new(*config);
            let t = Instant::now();
            let p = planner.plan(costmap, *start, *goal)?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            last = Some((p, planner));
        }
        let Some((path, mut planner)) = last else { continue };
        let ms_max = ms.iter().copied().fold(0.0, f64::max);
        rows.push(LatticeRow { case: name.clone(), start_world: *start, goal_world: *goal, length_m: path.length_m, ms_median: median(&mut ms), ms_max, epsilon: path.epsilon, expansions: path.expansions });
        // The re-plan: one metre along, off the path by 0.3 m, the same goal.
        let k = path.poses_world.iter().position(|p| (p[0] - start[0]).hypot(p[1] - start[1]) >= 1.0).unwrap_or(0);
        let q = path.poses_world.get(k).copied().unwrap_or(*start);
        let from = [q[0] - 0.3 * q[2].sin(), q[1] + 0.3 * q[2].cos(), q[2]];
        let mut rms = Vec::new();
        let mut rp = None;
        for _ in 0..runs.max(1) {
            let t = Instant::now();
            let p = planner.plan(costmap, from, *goal)?;
            rms.push(t.elapsed().as_secs_f64() * 1e3);
            rp = Some(p);
        }
        if let Some(p) = rp {
            let ms_max = rms.iter().copied().fold(0.0, f64::max);
            rows.push(LatticeRow { case: format!("{name} re-plan"), start_world: from, goal_world: *goal, length_m: p.length_m, ms_median: median(&mut rms), ms_max, epsilon: p.epsilon, expansions: p.expansions });
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::CostMapConfig;
    use crate::test_maps::campus_like_grid;

    #[test]
    fn the_routing_bench_agrees_with_exhaustive_search_on_small_instances() {
        let cm = CostMap::from_grid(&campus_like_grid(), &CostMapConfig::default());
        let rows = bench_routing(&cm, &[2, 5], 3, 1).unwrap();
        assert_eq!(rows.len(), 2);
        for r in &rows {
            assert_eq!(r.matches_exhaustive, Some(true), "{r:?}");
            assert!(r.exact_all_proven && r.anytime_worst_gap.abs() < 1e-9, "{r:?}");
        }
    }
}
