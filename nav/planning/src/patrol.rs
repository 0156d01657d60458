//! The patrol's choice at a node: which neighbour to walk to next. Each
//! node is worth its expected crowding (the heat map, scaled to the hottest
//! node) times how much of it can have gathered again since the last visit
//! (a crowd seen and cued there just now is no reason to turn back; one
//! that stands 1-4 minutes can have formed again after a few), plus how
//! long ago it was last visited (so that cold junctions are still covered;
//! at ends and corners the staleness of a visited node counts half: the
//! coverage is of the junctions);
//! a direction is worth the best node reached first through it, discounted
//! by the walk there along the graph. Past a coverage
//! deadline a node's staleness grows ten times faster, so that the heat
//! can pull hard without leaving a junction unvisited for long.

use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::costmap::MinKey;
use crate::heat_map::HeatMap;
use crate::patrol_graph::{NodeKind, PatrolGraph};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PatrolWeights {
    /// Weight of the expected crowding (1 at the hottest node).
    pub heat: f64,
    /// Weight of staleness, per `recency_horizon_s` since the last visit.
    pub recency: f64,
    pub recency_horizon_s: f64,
    /// Staleness of a node never visited (in horizons).
    pub never_visited: f64,
    /// The heat of a node counts fully again this long after a visit
    /// (`1 - exp(-age / heat_refill_s)`): about how long a crowd stands, seconds.
    pub heat_refill_s: f64,
    /// A node this far along the graph counts half, metres.
    pub distance_scale_m: f64,
    /// Going back the way the robot came is worth this fraction (unless it is the only way).
    pub u_turn_factor: f64,
    /// A node not visited for this long is overdue, seconds ...
    pub coverage_deadline_s: f64,
    /// ... and its staleness grows this many times faster from then on.
    pub overdue_factor: f64,
    /// Staleness counts this fraction at nodes that are not junctions (the
    /// ends of dead-end spurs, corners): the coverage asked for is of the
    /// junctions, and a walk to the end of an empty spur and back is time
    /// the hot spots do not get. Their heat counts in full, and so does
    /// the staleness of one never visited.
    pub non_junction_recency: f64,
}

impl Default for PatrolWeights {
    fn default() -> Self {
        Self { heat: 4.0, recency: 1.0, recency_horizon_s: 300.0, never_visited: 3.0, heat_refill_s: 150.0, distance_scale_m: 40.0, u_turn_factor: 0.3, coverage_deadline_s: 600.0, overdue_factor: 10.0, non_junction_recency: 0.5 }
    }
}

/// What a node is worth now.
fn node_value(graph: &PatrolGraph, heat: &HeatMap, max_heat: f64, visit_times_s: &[f64], node: usize, now_s: f64, w: &PatrolWeights) -> f64 {
    let h = if max_heat > 0.0 { heat.expected(node, now_s) / max_heat } else { 0.0 };
    let age = visit_times_s.get(node).copied().filter(|t| t.is_finite()).map(|t| (now_s - t).max(0.0));
    let stale = match age {
        Some(age) => (age + (w.overdue_factor - 1.0).max(0.0) * (age - w.coverage_deadline_s).max(0.0)) / w.recency_horizon_s,
        None => w.never_visited,
    };
    let refilled = match age {
        Some(age) if w.heat_refill_s > 0.0 => 1.0 - (-age / w.heat_refill_s).exp(),
        _ => 1.0,
    };
    // A node never visited keeps its full staleness wherever it is: that
    // staleness does not grow, so a quarter of it would leave an end that
    // the robot has never been to below every junction for good.
    let junction = graph.nodes.get(node).is_some_and(|n| n.kind == NodeKind::Junction);
    let recency = if junction || age.is_none() { w.recency } else { w.recency * w.non_junction_recency };
    w.heat * h * refilled + recency * stale
}

/// The neighbour of `at_node` to walk to next, or `None` for a node without
/// neighbours. `visit_times_s[i]` is when node i was last visited
/// (`f64::NEG_INFINITY` or a missing entry: never); `came_from` is the node
/// the robot arrived from.
pub fn choose_next(graph: &PatrolGraph, heat: &HeatMap, at_node: usize, came_from: Option<usize>, visit_times_s: &[f64], now_s: f64, weights: &PatrolWeights) -> Option<usize> {
    let neighbours = graph.neighbours(at_node);
    if neighbours.is_empty() {
        return None;
    }
    let (dist, first_hop) = first_hops(graph, at_node);
    let max_heat = (0..graph.nodes.len()).map(|i| heat.expected(i, now_s)).fold(0.0, f64::max);
    let mut best_per_hop = vec![f64::NEG_INFINITY; graph.nodes.len()];
    for m in 0..graph.nodes.len() {
        let (Some(hop), true) = (first_hop[m], m != at_node) else { continue };
        let score = node_value(graph, heat, max_heat, visit_times_s, m, now_s, weights) / (1.0 + dist[m] / weights.distance_scale_m);
        best_per_hop[hop] = best_per_hop[hop].max(score);
    }
    let only_way = neighbours.iter().all(|&(n, _)| Some(n) == came_from);
    neighbours
        .iter()
        .map(|&(n, _)| {
            let s = best_per_hop[n];
            (n, if Some(n) == came_from && !only_way { s * weights.u_turn_factor } else { s })
        })
        .max_by(|a, b| a.1.total_cmp(&b.1).then_with(|| b.0.cmp(&a.0)))
        .map(|(n, _)| n)
}

/// Shortest graph distances from `from` and, per node, the neighbour of
/// `from` its shortest path starts with.
fn first_hops(graph: &PatrolGraph, from: usize) -> (Vec<f64>, Vec<Option<usize>>) {
    let n = graph.nodes.len();
    let (mut dist, mut hop) = (vec![f64::INFINITY; n], vec![None; n]);
    if from >= n {
        return (dist, hop);
    }
    dist[from] = 0.0;
    let mut heap = BinaryHeap::from([MinKey(0.0, from as u32)]);
    while let Some(MinKey(d, i)) = heap.pop() {
        let i = i as usize;
        if d > dist[i] {
            continue;
        }
        for &(j, e) in graph.neighbours(i) {
            let nd = d + graph.edges[e].length_m;
            if nd < dist[j] {
                dist[j] = nd;
                hop[j] = if i == from { Some(j) } else { hop[i] };
                heap.push(MinKey(nd, j as u32));
            }
        }
    }
    (dist, hop)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patrol_graph::{PatrolEdge, PatrolNode};

    /// A k x k lattice of nodes 10 m apart.
    fn grid_graph(k: usize) -> PatrolGraph {
        let nodes = (0..k * k).map(|i| PatrolNode { position_world: [10.0 * (i % k) as f64, 10.0 * (i / k) as f64], kind: NodeKind::Junction }).collect();
        let mut edges = Vec::new();
        for i in 0..k * k {
            let p = [10.0 * (i % k) as f64, 10.0 * (i / k) as f64];
            if i % k + 1 < k {
                edges.push(PatrolEdge { a: i, b: i + 1, length_m: 10.0, polyline_world: vec![p, [p[0] + 10.0, p[1]]] });
            }
            if i / k + 1 < k {
                edges.push(PatrolEdge { a: i, b: i + k, length_m: 10.0, polyline_world: vec![p, [p[0], p[1] + 10.0]] });
            }
        }
        PatrolGraph::from_parts(nodes, edges).unwrap()
    }

    /// Walks `steps` edges at 1 m/s from node 0 by `choose_next`, crowds
    /// reported at `hot` all the while; returns the visit steps per node.
    fn walk(g: &PatrolGraph, hot: usize, steps: usize) -> Vec<Vec<usize>> {
        let mut heat = HeatMap::uniform(g.nodes.len(), 0.0, 600.0, 0.0).unwrap();
        let w = PatrolWeights::default();
        let (mut at, mut from, mut t) = (0usize, None, 0.0);
        let mut visits = vec![Vec::new(); g.nodes.len()];
        let mut times = vec![f64::NEG_INFINITY; g.nodes.len()];
        visits[0].push(0);
        times[0] = 0.0;
        for step in 1..=steps {
            heat.observe(g, g.nodes[hot].position_world, 5.0, t);
            let next = choose_next(g, &heat, at, from, &times, t, &w).unwrap();
            assert!(g.neighbours(at).iter().any(|&(n, _)| n == next), "a neighbour");
            t += 10.0;
            (from, at) = (Some(at), next);
            times[at] = t;
            visits[at].push(step);
        }
        visits
    }

    #[test]
    fn walking_by_choose_next_covers_every_node_even_with_a_hot_branch() {
        let g = grid_graph(5);
        let hot = 24; // the far corner
        let visits = walk(&g, hot, 1200);
        let first: Vec<usize> = visits.iter().map(|v| *v.first().expect("every node visited")).collect();
        let cover = *first.iter().max().unwrap();
        eprintln!("5x5 grid graph: all 25 nodes visited within {cover} steps; hot node visited {} times in 1200, mean {:.1}", visits[hot].len(), 1200.0 / 25.0);
        assert!(cover <= 100, "covered after {cover} steps");
        // And again and again: no node waits more than a bounded number of steps between visits.
        for (i, v) in visits.iter().enumerate() {
            let gap = v.windows(2).map(|p| p[1] - p[0]).chain(std::iter::once(1200 - v.last().unwrap())).max().unwrap();
            assert!(gap <= 150, "node {i}: {gap} steps between visits");
        }
        // The heat matters: the hot corner is visited more than the average node.
        assert!(visits[hot].len() as f64 > 1.5 * 1200.0 / 25.0, "{}", visits[hot].len());
    }

    #[test]
    fn campus_patrol_revisits_every_junction_within_a_bounded_time() {
        use crate::costmap::{CostMap, CostMapConfig};
        use crate::patrol_graph::PatrolGraphConfig;
        let grid = crate::test_maps::campus_like_grid();
        let g = PatrolGraph::from_costmap(&CostMap::from_grid(&grid, &CostMapConfig::default()), &PatrolGraphConfig::default());
        let total_m: f64 = g.edges.iter().map(|e| e.length_m).sum();
        let speed = 0.8;
        // Crowds keep gathering at the corridor crossing (110, 70) m, a corner of the campus.
        let hot = g.nearest_node([110.0, 70.0]).unwrap();
        let (with_heat, worst_gap) = campus_walk(&g, Some(hot), speed);
        let (without, _) = campus_walk(&g, None, speed);
        let junction_gap = (0..g.nodes.len()).filter(|&i| g.nodes[i].kind == NodeKind::Junction).map(|i| worst_gap[i]).fold(0.0, f64::max);
        let one_tour_s = total_m / speed;
        eprintln!("campus patrol at {speed} m/s: graph {} nodes, {total_m:.0} m ({:.1} min to walk every edge once); longest wait between visits of a junction {:.1} min, of any node {:.1} min; the hot node visited {} times in 4 h, {} without the heat", g.nodes.len(), one_tour_s / 60.0, junction_gap / 60.0, worst_gap.iter().fold(0.0f64, |a, &b| a.max(b)) / 60.0, with_heat[hot], without[hot]);
        // Every junction within 15 minutes (the coverage target), every node within 30, the hot one more often.
        // Measured (heat counted as far as a crowd can have formed again since the last visit, 150 s):
        // 86 visits in 4 h against 75 without the heat, junctions at most 14.1 min apart; 1.3x before the
        // refill, when the heat pulled the robot straight back to the node it had just left. With the
        // staleness of visited ends and corners at half: 75 against 63, junctions at most 12.8 min apart
        // (at a quarter: 66 against 56 and 15.2 min, the target missed).
        assert!(junction_gap <= 15.0 * 60.0, "{junction_gap} s");
        assert!(worst_gap.iter().all(|&g| g <= 30.0 * 60.0));
        assert!(with_heat[hot] as f64 > 1.1 * without[hot] as f64, "{} visits with the heat, {} without", with_heat[hot], without[hot]);
    }

    /// Four hours of patrol at `speed` from the (10, 10) m crossing, crowds
    /// reported at `hot` all along; visits and the longest wait between
    /// visits per node.
    fn campus_walk(g: &PatrolGraph, hot: Option<usize>, speed: f64) -> (Vec<usize>, Vec<f64>) {
        let mut heat = HeatMap::uniform(g.nodes.len(), 0.0, 600.0, 0.0).unwrap();
        let w = PatrolWeights::default();
        let (mut at, mut from, mut t) = (g.nearest_node([10.0, 10.0]).unwrap(), None, 0.0);
        let mut times = vec![f64::NEG_INFINITY; g.nodes.len()];
        let (mut worst_gap, mut visits) = (vec![0.0f64; g.nodes.len()], vec![0usize; g.nodes.len()]);
        times[at] = 0.0;
        let end_s = 4.0 * 3600.0;
        while t < end_s {
            if let Some(h) = hot {
                heat.observe(g, g.nodes[h].position_world, 3.0, t);
            }
            let next = choose_next(g, &heat, at, from, &times, t, &w).unwrap();
            let edge = g.neighbours(at).iter().filter(|&&(n, _)| n == next).map(|&(_, e)| g.edges[e].length_m).fold(f64::INFINITY, f64::min);
            t += edge / speed;
            (from, at) = (Some(at), next);
            worst_gap[at] = worst_gap[at].max(if times[at].is_finite() { t - times[at] } else { t });
            times[at] = t;
            visits[at] += 1;
        }
        for (i, n) in g.nodes.iter().enumerate() {
            assert!(times[i].is_finite(), "node {i} {n:?} never visited");
            worst_gap[i] = worst_gap[i].max(end_s - times[i]);
        }
        (visits, worst_gap)
    }

    #[test]
    fn at_a_junction_the_hot_branch_wins_among_equally_fresh_ones() {
        // A star: centre 0, arms 1..=3; everything visited just now except the arm ends, equally stale.
        let nodes = vec![PatrolNode { position_world: [0.0, 0.0], kind: NodeKind::Junction }; 4];
        let edges = (1..4).map(|i| PatrolEdge { a: 0, b: i, length_m: 10.0, polyline_world: vec![] }).collect();
        let g = PatrolGraph::from_parts(nodes, edges).unwrap();
        let mut heat = HeatMap::uniform(4, 0.0, 600.0, 0.0).unwrap();
        heat.observe(&g, [0.0, 0.0], 1.0, 0.0); // node 0
        let times = vec![100.0, 50.0, 50.0, 50.0];
        let w = PatrolWeights::default();
        // No heat at the arms: ties break to the lowest index; the way back is penalised.
        assert_eq!(choose_next(&g, &heat, 0, Some(1), &times, 100.0, &w), Some(2));
        let mut heat = HeatMap::uniform(4, 0.0, 600.0, 0.0).unwrap();
        let g_pos = PatrolGraph::from_parts((0..4).map(|i| PatrolNode { position_world: [i as f64 * 10.0, 0.0], kind: NodeKind::Junction }).collect(), g.edges.clone()).unwrap();
        heat.observe(&g_pos, [30.0, 0.0], 3.0, 0.0);
        assert_eq!(choose_next(&g_pos, &heat, 0, None, &times, 100.0, &w), Some(3));
        // A long-unvisited arm beats the hot one.
        let times = vec![100.0, -2000.0, 50.0, 90.0];
        assert_eq!(choose_next(&g_pos, &heat, 0, None, &times, 100.0, &w), Some(1));
        // A dead end: back the only way.
        assert_eq!(choose_next(&g_pos, &heat, 3, Some(0), &times, 100.0, &w), Some(0));
        // Two equally hot arms: the one whose crowd was seen (and cued) just now loses to the one left for ten minutes.
        let mut heat = HeatMap::uniform(4, 0.0, 1e9, 0.0).unwrap();
        heat.observe(&g_pos, [20.0, 0.0], 3.0, 0.0);
        heat.observe(&g_pos, [30.0, 0.0], 3.0, 0.0);
        let times = vec![700.0, 650.0, 690.0, 100.0];
        assert_eq!(choose_next(&g_pos, &heat, 0, None, &times, 700.0, &w), Some(3));
        let times = vec![700.0, 650.0, 100.0, 690.0];
        assert_eq!(choose_next(&g_pos, &heat, 0, None, &times, 700.0, &w), Some(2));
    }
}
