//! The crowd heat map over the patrol graph's nodes: where crowds are to be
//! expected. Learned online from the crowds seen (each adds its weight to
//! the nearest node), forgetting with a half-life towards the prior it was
//! seeded with, and kept between runs in a JSON file.

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use sheepdog_localization::OccupancyGrid;

use crate::costmap::dist2;
use crate::patrol_graph::{plot_disc, PatrolGraph};
use crate::PlanningError;

/// The file format's version; a file with another is refused.
const VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeatMap {
    version: u32,
    /// The learned excess over the prior halves in this time, seconds.
    pub half_life_s: f64,
    /// Crowds further than this from every node are not counted, metres.
    pub max_distance_m: f64,
    /// Mission time the values are decayed to, seconds.
    time_s: f64,
    /// Long-run expectation per node (what the map returns to).
    prior: Vec<f64>,
    values: Vec<f64>,
    /// The graph's node positions when the map was made for one (empty: not recorded).
    #[serde(default)]
    nodes_world: Vec<[f64; 2]>,
}

/// Node positions further apart than this mean another patrol graph, metres.
const SAME_NODE_M: f64 = 0.5;

impl HeatMap {
    /// A map seeded from a per-node prior (non-negative, finite).
    pub fn new(prior: Vec<f64>, half_life_s: f64, now_s: f64) -> Result<Self, PlanningError> {
        let map = Self { version: VERSION, half_life_s, max_distance_m: 8.0, time_s: now_s, values: prior.clone(), prior, nodes_world: Vec::new() };
        map.check().map_err(PlanningError::Invalid)?;
        Ok(map)
    }

    /// The same prior everywhere.
    pub fn uniform(n_nodes: usize, prior: f64, half_life_s: f64, now_s: f64) -> Result<Self, PlanningError> {
        Self::new(vec![prior; n_nodes], half_life_s, now_s)
    }

    /// A map for this graph (its node positions recorded, so that a file
    /// for another graph is refused), seeded from a per-node prior.
    pub fn for_graph(graph: &PatrolGraph, prior: Vec<f64>, half_life_s: f64, now_s: f64) -> Result<Self, PlanningError> {
        let mut map = Self::new(prior, half_life_s, now_s)?;
        map.check_matches(graph)?;
        map.nodes_world = graph.nodes.iter().map(|n| n.position_world).collect();
        Ok(map)
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Expected crowding at a node at time `now_s` (not before the last update).
    pub fn expected(&self, node: usize, now_s: f64) -> f64 {
        match (self.values.get(node), self.prior.get(node)) {
            (Some(&v), Some(&p)) => p + (v - p) * self.decay_factor(now_s),
            _ => 0.0,
        }
    }

    fn decay_factor(&self, now_s: f64) -> f64 {
        let dt = (now_s - self.time_s).max(0.0);
        if self.half_life_s > 0.0 {
            0.5f64.powf(dt / self.half_life_s)
        } else {
            0.0
        }
    }

    /// Brings the values to `now_s` (earlier times are ignored).
    pub fn decay_to(&mut self, now_s: f64) {
        if now_s <= self.time_s {
            return;
        }
        let f = self.decay_factor(now_s);
        for (v, &p) in self.values.iter_mut().zip(&self.prior) {
            *v = p + (*v - p) * f;
        }
        self.time_s = now_s;
    }

    /// A crowd of this weight seen at a world point at `now_s`: its weight
    /// goes to the nearest node (within `max_distance_m`); returns that node.
    pub fn observe(&mut self, graph: &PatrolGraph, position_world: [f64; 2], weight: f64, now_s: f64) -> Option<usize> {
        if !weight.is_finite() || weight <= 0.0 || graph.nodes.len() != self.values.len() {
            return None;
        }
        self.decay_to(now_s);
        let node = graph.nearest_node(position_world).filter(|&n| dist2(graph.nodes[n].position_world, position_world) <= self.max_distance_m)?;
        self.values[node] += weight;
        Some(node)
    }

    /// A mission clock that restarted (a new run): the values are kept as
    /// they were at the end of the last one.
    pub fn restart_clock(&mut self, now_s: f64) {
        self.time_s = now_s;
    }

    /// Refuses a map made for another graph.
    pub fn check_matches(&self, graph: &PatrolGraph) -> Result<(), PlanningError> {
        if self.values.len() != graph.nodes.len() {
            return Err(PlanningError::Invalid(format!("heat map has {} nodes, the patrol graph {}", self.values.len(), graph.nodes.len())));
        }
        if let Some(i) = self.nodes_world.iter().zip(&graph.nodes).position(|(&p, n)| dist2(p, n.position_world) > SAME_NODE_M) {
            let (p, q) = (self.nodes_world[i], graph.nodes[i].position_world);
            return Err(PlanningError::Invalid(format!("heat map node {i} is at ({:.1}, {:.1}) m, the patrol graph's at ({:.1}, {:.1}) m: made for another graph", p[0], p[1], q[0], q[1])));
        }
        Ok(())
    }

    fn check(&self) -> Result<(), String> {
        if self.version != VERSION {
            return Err(format!("version {} (expected {VERSION})", self.version));
        }
        if !(self.half_life_s.is_finite() && self.half_life_s > 0.0 && self.max_distance_m.is_finite() && self.time_s.is_finite()) {
            return Err(format!("half-life {} s, max distance {} m and time {} s must be finite, the half-life > 0", self.half_life_s, self.max_distance_m, self.time_s));
        }
        if !self.nodes_world.is_empty() && self.nodes_world.len() != self.values.len() {
            return Err(format!("{} node positions for {} nodes", self.nodes_world.len(), self.values.len()));
        }
        if self.prior.len() != self.values.len() {
            return Err(format!("{} prior values for {} nodes", self.prior.len(), self.values.len()));
        }
        if let Some(i) = self.values.iter().chain(&self.prior).position(|v| !v.is_finite() || *v < 0.0) {
            return Err(format!("value {} is negative or not finite", i % self.values.len().max(1)));
        }
        Ok(())
    }

    /// Writes the map as JSON.
    pub fn save(&self, path: &Path) -> Result<(), PlanningError> {
        let json = serde_json::to_string_pretty(self).map_err(|e| PlanningError::HeatMapFormat { path: path.to_path_buf(), message: e.to_string() })?;
        std::fs::write(path, json).map_err(|source| PlanningError::HeatMapIo { path: path.to_path_buf(), source })
    }

    /// Reads a map written by [`HeatMap::save`]; a missing, truncated or
    /// malformed file is an error naming it (the caller may warn and start
    /// a fresh map).
    pub fn load(path: &Path) -> Result<Self, PlanningError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanningError::HeatMapIo { path: path.to_path_buf(), source })?;
        let map: Self = serde_json::from_str(&text).map_err(|e| PlanningError::HeatMapFormat { path: path.to_path_buf(), message: e.to_string() })?;
        map.check().map_err(|message| PlanningError::HeatMapFormat { path: path.to_path_buf(), message })?;
        Ok(map)
    }

    /// [`HeatMap::load`], and the map must be for this graph.
    pub fn load_for(path: &Path, graph: &PatrolGraph) -> Result<Self, PlanningError> {
        let map = Self::load(path)?;
        map.check_matches(graph).map_err(|e| PlanningError::HeatMapFormat { path: path.to_path_buf(), message: e.to_string() })?;
        Ok(map)
    }
}

/// Draws the heat over a patrol-graph picture: a disc per node, its radius
/// growing with the expected crowding (up to 1.5 m at the map's maximum),
/// from yellow to red.
pub fn draw_heat(img: &mut RgbImage, grid: &OccupancyGrid, graph: &PatrolGraph, heat: &HeatMap, now_s: f64) {
    let max = (0..graph.nodes.len()).map(|i| heat.expected(i, now_s)).fold(0.0, f64::max);
    if max <= 0.0 {
        return;
    }
    for (i, n) in graph.nodes.iter().enumerate() {
        let f = heat.expected(i, now_s) / max;
        if f > 0.02 {
            plot_disc(img, grid, n.position_world, 0.4 + 1.1 * f, Rgb([255, (220.0 * (1.0 - f)) as u8, 0]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patrol_graph::{NodeKind, PatrolEdge, PatrolNode};

    fn line_graph() -> PatrolGraph {
        let nodes = (0..3).map(|i| PatrolNode { position_world: [10.0 * i as f64, 0.0], kind: NodeKind::Junction }).collect();
        let edges = (0..2).map(|i| PatrolEdge { a: i, b: i + 1, length_m: 10.0, polyline_world: vec![[10.0 * i as f64, 0.0], [10.0 * (i + 1) as f64, 0.0]] }).collect();
        PatrolGraph::from_parts(nodes, edges).unwrap()
    }

    #[test]
    fn heat_halves_at_one_half_life_towards_the_prior() {
        let g = line_graph();
        let mut heat = HeatMap::uniform(3, 0.0, 600.0, 0.0).unwrap();
        assert_eq!(heat.observe(&g, [9.0, 1.0], 4.0, 0.0), Some(1));
        assert_eq!(heat.observe(&g, [50.0, 0.0], 4.0, 0.0), None, "too far from every node");
        assert!((heat.expected(1, 600.0) - 2.0).abs() < 1e-12);
        assert!((heat.expected(1, 1200.0) - 1.0).abs() < 1e-12);
        assert_eq!(heat.expected(0, 600.0), 0.0);
        // With a prior, the excess over it halves.
        let mut seeded = HeatMap::new(vec![1.0, 0.5, 0.0], 100.0, 10.0).unwrap();
        seeded.observe(&g, [0.0, 0.0], 3.0, 10.0);
        assert!((seeded.expected(0, 110.0) - (1.0 + 1.5)).abs() < 1e-12);
        seeded.decay_to(110.0);
        assert!((seeded.expected(0, 110.0) - 2.5).abs() < 1e-12);
        // Observations add to the decayed value.
        seeded.observe(&g, [0.0, 0.0], 1.0, 210.0);
        assert!((seeded.expected(0, 210.0) - (1.0 + 0.75 + 1.0)).abs() < 1e-12);
        assert!(HeatMap::new(vec![-1.0], 10.0, 0.0).is_err());
        assert!(HeatMap::uniform(2, 0.0, 0.0, 0.0).is_err());
    }

    #[test]
    fn the_hottest_node_is_drawn_largest_and_red() {
        use crate::costmap::{CostMap, CostMapConfig};
        use crate::patrol_graph::{draw, PatrolGraphConfig};
        let grid = crate::test_maps::plus_grid();
        let g = PatrolGraph::from_costmap(&CostMap::from_grid(&grid, &CostMapConfig::default()), &PatrolGraphConfig::default());
        let mut heat = HeatMap::uniform(g.nodes.len(), 0.0, 600.0, 0.0).unwrap();
        let centre = heat.observe(&g, [10.0, 10.0], 6.0, 0.0).unwrap();
        let end = heat.observe(&g, [10.0, 2.0], 2.0, 0.0).unwrap();
        let mut img = draw(&grid, &g);
        draw_heat(&mut img, &grid, &g, &heat, 0.0);
        let count = |node: usize, colour: Rgb<u8>| {
            let p = g.nodes[node].position_world;
            let (cx, cy) = ((p[0] / 0.1) as i64, 199 - (p[1] / 0.1) as i64);
            (-20..=20).flat_map(|dy| (-20..=20).map(move |dx| (cx + dx, cy + dy))).filter(|&(x, y)| x >= 0 && y >= 0 && x < 200 && y < 200 && img.get_pixel(x as u32, y as u32) == &colour).count()
        };
        assert!(count(centre, Rgb([255, 0, 0])) > 200, "a red disc of 1.5 m at the hottest node");
        assert_eq!(count(end, Rgb([255, 0, 0])), 0);
        assert!(count(end, Rgb([255, 146, 0])) > 30, "an orange disc at the cooler node");
    }

    #[test]
    fn heat_map_files_round_trip_and_bad_files_are_named_errors() {
        let dir = std::env::temp_dir().join(format!("sheepdog-heat-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = line_graph();
        let mut heat = HeatMap::uniform(3, 0.2, 300.0, 0.0).unwrap();
        heat.observe(&g, [20.0, 0.0], 5.0, 12.0);
        let path = dir.join("heat.json");
        heat.save(&path).unwrap();
        assert_eq!(HeatMap::load_for(&path, &g).unwrap(), heat);
        let missing = dir.join("missing.json");
        let e = HeatMap::load(&missing).unwrap_err();
        assert!(matches!(e, PlanningError::HeatMapIo { .. }) && e.to_string().contains("missing.json"), "{e}");
        let text = std::fs::read_to_string(&path).unwrap();
        for (name, bad) in [("truncated.json", text[..text.len() / 2].to_string()), ("garbage.json", "not json".into()), ("negative.json", text.replace("5.2", "-5.2")), ("short.json", text.replacen("0.2,", "", 1))] {
            let p = dir.join(name);
            std::fs::write(&p, bad).unwrap();
            let e = HeatMap::load(&p).unwrap_err();
            assert!(matches!(e, PlanningError::HeatMapFormat { .. }) && e.to_string().contains(name), "{name}: {e}");
        }
        // A map for another graph.
        let other = HeatMap::uniform(5, 0.0, 300.0, 0.0).unwrap();
        other.save(&dir.join("other.json")).unwrap();
        let e = HeatMap::load_for(&dir.join("other.json"), &g).unwrap_err();
        assert!(e.to_string().contains("other.json") && e.to_string().contains("5 nodes"), "{e}");
        // A map made for a graph of the same size whose nodes lie elsewhere.
        let bound = HeatMap::for_graph(&g, vec![0.0; 3], 300.0, 0.0).unwrap();
        bound.save(&dir.join("bound.json")).unwrap();
        assert_eq!(HeatMap::load_for(&dir.join("bound.json"), &g).unwrap(), bound);
        let moved = PatrolGraph::from_parts(g.nodes.iter().map(|n| PatrolNode { position_world: [n.position_world[0], 3.0], ..*n }).collect(), g.edges.clone()).unwrap();
        let e = HeatMap::load_for(&dir.join("bound.json"), &moved).unwrap_err();
        assert!(e.to_string().contains("bound.json") && e.to_string().contains("another graph"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
