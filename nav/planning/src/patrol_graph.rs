//! The patrol graph: a topological graph of the free space. The cells the
//! robot can stand on are thinned to a one-cell skeleton (Zhang-Suen), short
//! spurs are pruned, and the skeleton becomes nodes (junctions, ends,
//! corners where a corridor turns) and edges along it with their lengths.
//! Drawn over the grid for the report.

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use sheepdog_localization::{Cell, OccupancyGrid};
use sheepdog_viz::{legend, scale_bar, title, Corner, LegendEntry, Mark};

use crate::costmap::{dist2, grid_path_length, CostMap};
use crate::PlanningError;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PatrolGraphConfig {
    /// Skeleton branches ending within this length of a junction are thinning noise, metres.
    pub min_spur_m: f64,
    /// A corridor turning by more than this is a corner node, radians.
    pub corner_angle_rad: f64,
    /// Douglas-Peucker tolerance that finds the corners, metres.
    pub corner_tolerance_m: f64,
    /// Junctions closer than this along the skeleton are one junction, metres.
    pub merge_junctions_m: f64,
    /// Obstacles (with their inflation) smaller than this are ignored, so
    /// that a pole or a tree is no loop in the graph, square metres.
    pub min_hole_m2: f64,
    /// No two nodes are closer than this (straight line or along an edge):
    /// closer ones are merged into one. At least twice the patrol's reach
    /// radius, so that standing at one node never also reaches the next;
    /// metres.
    pub min_node_spacing_m: f64,
}

impl Default for PatrolGraphConfig {
    fn default() -> Self {
        Self { min_spur_m: 1.5, corner_angle_rad: 40f64.to_radians(), corner_tolerance_m: 0.4, merge_junctions_m: 1.5, min_hole_m2: 4.0, min_node_spacing_m: 3.0 }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum NodeKind {
    /// Three or more corridors meet.
    Junction,
    /// A dead end.
    End,
    /// A corridor turns (or a loop without junctions needs a node).
    Corner,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PatrolNode {
    pub position_world: [f64; 2],
    pub kind: NodeKind,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatrolEdge {
    pub a: usize,
    pub b: usize,
    /// Along the skeleton, metres.
    pub length_m: f64,
    /// The skeleton from a to b (cell centres), world metres.
    pub polyline_world: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatrolGraph {
    pub nodes: Vec<PatrolNode>,
    pub edges: Vec<PatrolEdge>,
    /// Per node: (neighbour, edge index).
    adjacency: Vec<Vec<(usize, usize)>>,
}

impl PatrolGraph {
    /// A graph from its parts (edges naming nodes out of range are an error).
    pub fn from_parts(nodes: Vec<PatrolNode>, edges: Vec<PatrolEdge>) -> Result<Self, PlanningError> {
        let mut adjacency = vec![Vec::new(); nodes.len()];
        for (k, e) in edges.iter().enumerate() {
            if e.a >= nodes.len() || e.b >= nodes.len() || e.a == e.b {
                return Err(PlanningError::Invalid(format!("patrol graph: edge {k} joins nodes {} and {} of {}", e.a, e.b, nodes.len())));
            }
            adjacency[e.a].push((e.b, k));
            adjacency[e.b].push((e.a, k));
        }
        Ok(Self { nodes, edges, adjacency })
    }

    /// The skeleton graph of the cost map's traversable cells. Small
    /// obstacles are ignored (edges may cross them: the lattice planner
    /// goes round); nodes lie on traversable cells.
    pub fn from_costmap(costmap: &CostMap, config: &PatrolGraphConfig) -> Self {
        let (w, h) = (costmap.width, costmap.height);
        let mut skel: Vec<bool> = (0..w * h).map(|i| !costmap.is_lethal(i % w, i / w)).collect();
        fill_small_holes(&mut skel, w, h, (config.min_hole_m2 / (costmap.resolution_m * costmap.resolution_m)) as usize);
        zhang_suen(&mut skel, w, h);
        let spur_cells = (config.min_spur_m / costmap.resolution_m).ceil() as usize;
        for _ in 0..3 {
            prune_spurs(&mut skel, w, h, spur_cells);
        }
        let raw = trace_graph(&skel, w, h, costmap);
        let merged = merge_close_junctions(raw, config.merge_junctions_m);
        let mut graph = split_corners(merged, config);
        for n in &mut graph.nodes {
            if costmap.cost_at_world(n.position_world) >= crate::costmap::LETHAL {
                if let Some((c, r)) = costmap.nearest_free_cell(n.position_world, 3.0) {
                    n.position_world = costmap.center_of(c, r);
                }
            }
        }
        let graph = enforce_spacing(graph, config.min_node_spacing_m);
        let graph = join_components(graph, costmap);
        tracing::debug!(nodes = graph.nodes.len(), edges = graph.edges.len(), "patrol graph");
        graph
    }

    /// (neighbour, edge index) of a node.
    pub fn neighbours(&self, node: usize) -> &[(usize, usize)] {
        self.adjacency.get(node).map_or(&[], |a| a.as_slice())
    }

    /// The node nearest to a world point (straight-line).
    pub fn nearest_node(&self, world: [f64; 2]) -> Option<usize> {
        (0..self.nodes.len()).min_by(|&a, &b| dist2(self.nodes[a].position_world, world).total_cmp(&dist2(self.nodes[b].position_world, world)))
    }

    pub fn count(&self, kind: NodeKind) -> usize {
        self.nodes.iter().filter(|n| n.kind == kind).count()
    }
}

/// 8-neighbour offsets in Zhang-Suen's order P2..P9 (north, then clockwise).
const RING: [(i64, i64); 8] = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)];

fn at(img: &[bool], w: usize, h: usize, c: i64, r: i64) -> bool {
    c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h && img[r as usize * w + c as usize]
}

/// Marks as open the closed regions (4-connected) of at most `max_cells`
/// cells that do not touch the map's edge.
fn fill_small_holes(open: &mut [bool], w: usize, h: usize, max_cells: usize) {
    let mut seen = vec![false; w * h];
    for s in 0..w * h {
        if open[s] || seen[s] {
            continue;
        }
        let (mut stack, mut region, mut edge) = (vec![s], Vec::new(), false);
        seen[s] = true;
        while let Some(i) = stack.pop() {
            region.push(i);
            let (c, r) = (i % w, i / w);
            edge |= c == 0 || r == 0 || c + 1 == w || r + 1 == h;
            for j in [(c > 0).then(|| i - 1), (c + 1 < w).then(|| i + 1), (r > 0).then(|| i - w), (r + 1 < h).then(|| i + w)].into_iter().flatten() {
                if !open[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if !edge && region.len() <= max_cells {
            region.into_iter().for_each(|i| open[i] = true);
        }
    }
}

/// Zhang-Suen thinning in place, visiting only the current border.
fn zhang_suen(img: &mut [bool], w: usize, h: usize) {
    let border = |img: &[bool], i: usize| RING.iter().any(|&(dc, dr)| !at(img, w, h, (i % w) as i64 + dc, (i / w) as i64 + dr));
    let mut cand: Vec<usize> = (0..w * h).filter(|&i| img[i] && border(img, i)).collect();
    let mut queued = vec![false; w * h];
    loop {
        let mut deleted_any = false;
        for step in 0..2 {
            let del: Vec<usize> = cand.iter().copied().filter(|&i| img[i] && deletable(img, w, h, i, step)).collect();
            for &i in &del {
                img[i] = false;
            }
            deleted_any |= !del.is_empty();
            cand.retain(|&i| img[i]);
            cand.iter().for_each(|&i| queued[i] = true);
            for &i in &del {
                for &(dc, dr) in &RING {
                    let (c, r) = ((i % w) as i64 + dc, (i / w) as i64 + dr);
                    if at(img, w, h, c, r) && !queued[r as usize * w + c as usize] {
                        queued[r as usize * w + c as usize] = true;
                        cand.push(r as usize * w + c as usize);
                    }
                }
            }
            cand.iter().for_each(|&i| queued[i] = false);
        }
        if !deleted_any {
            return;
        }
    }
}

fn deletable(img: &[bool], w: usize, h: usize, i: usize, step: usize) -> bool {
    let (c, r) = ((i % w) as i64, (i / w) as i64);
    let p: [bool; 8] = std::array::from_fn(|k| at(img, w, h, c + RING[k].0, r + RING[k].1));
    let b = p.iter().filter(|&&x| x).count();
    let a = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
    let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
    // Step one keeps south-east borders for step two and the other way round.
    let cond = if step == 0 { !(p4 && p6 && (p2 || p8)) } else { !(p2 && p8 && (p4 || p6)) };
    (2..=6).contains(&b) && a == 1 && cond
}

/// Skeleton neighbours of a cell: the 4-neighbours, and a diagonal only
/// where no 4-neighbour already links to it (a staircase is a line, not a
/// junction).
fn skel_neighbours(img: &[bool], w: usize, h: usize, i: usize) -> Vec<usize> {
    let (c, r) = ((i % w) as i64, (i / w) as i64);
    let mut out = Vec::with_capacity(4);
    for &(dc, dr) in &RING {
        if !at(img, w, h, c + dc, r + dr) {
            continue;
        }
        if dc != 0 && dr != 0 && (at(img, w, h, c + dc, r) || at(img, w, h, c, r + dr)) {
            continue;
        }
        out.push((r + dr) as usize * w + (c + dc) as usize);
    }
    out
}

/// Removes branches that end within `max_cells` of a junction.
fn prune_spurs(img: &mut [bool], w: usize, h: usize, max_cells: usize) {
    let ends: Vec<usize> = (0..w * h).filter(|&i| img[i] && skel_neighbours(img, w, h, i).len() == 1).collect();
    let mut remove = Vec::new();
    for e in ends {
        let (mut path, mut prev, mut cur) = (vec![e], usize::MAX, e);
        let reached_junction = loop {
            let next: Vec<usize> = skel_neighbours(img, w, h, cur).into_iter().filter(|&n| n != prev).collect();
            match next.len() {
                1 if path.len() <= max_cells => {
                    (prev, cur) = (cur, next[0]);
                    if skel_neighbours(img, w, h, cur).len() > 2 {
                        break true;
                    }
                    path.push(cur);
                }
                _ => break false,
            }
        };
        if reached_junction {
            remove.extend(path);
        }
    }
    for i in remove {
        img[i] = false;
    }
}

/// Nodes at the skeleton's junction clusters and ends, edges traced between them.
fn trace_graph(img: &[bool], w: usize, h: usize, costmap: &CostMap) -> PatrolGraph {
    let deg: Vec<usize> = (0..w * h).map(|i| if img[i] { skel_neighbours(img, w, h, i).len() } else { 0 }).collect();
    let mut node_of = vec![usize::MAX; w * h];
    let mut nodes = Vec::new();
    let world = |i: usize| costmap.center_of(i % w, i / w);
    // Junction clusters (8-connected cells of degree >= 3) become one node each.
    for s in 0..w * h {
        if deg[s] < 3 || node_of[s] != usize::MAX {
            continue;
        }
        let id = nodes.len();
        let (mut stack, mut members) = (vec![s], Vec::new());
        node_of[s] = id;
        while let Some(i) = stack.pop() {
            members.push(i);
            for &(dc, dr) in &RING {
                let (c, r) = ((i % w) as i64 + dc, (i / w) as i64 + dr);
                if at(img, w, h, c, r) {
                    let j = r as usize * w + c as usize;
                    if deg[j] >= 3 && node_of[j] == usize::MAX {
                        node_of[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        let mean = members.iter().fold([0.0, 0.0], |m, &i| [m[0] + world(i)[0], m[1] + world(i)[1]]);
        nodes.push(PatrolNode { position_world: [mean[0] / members.len() as f64, mean[1] / members.len() as f64], kind: NodeKind::Junction });
    }
    for i in 0..w * h {
        if deg[i] <= 1 && img[i] {
            node_of[i] = nodes.len();
            nodes.push(PatrolNode { position_world: world(i), kind: NodeKind::End });
        }
    }
    let mut edges = Vec::new();
    let mut used = vec![false; w * h];
    for s in 0..w * h {
        if node_of[s] == usize::MAX {
            continue;
        }
        for first in skel_neighbours(img, w, h, s) {
            if node_of[first] == node_of[s] || used[first] && node_of[first] == usize::MAX {
                continue;
            }
            if let Some(e) = trace_edge((img, w, h), s, first, &node_of, &mut used, &world) {
                // Two adjacent node cells would be traced from both sides.
                if !(e.polyline_world.len() == 2 && edges.iter().any(|x: &PatrolEdge| (x.a, x.b) == (e.b, e.a))) {
                    edges.push(e);
                }
            }
        }
    }
    // Loops with no junction: a corner node where each starts, the loop split in two.
    for s in 0..w * h {
        if img[s] && !used[s] && node_of[s] == usize::MAX && deg[s] == 2 {
            let a = nodes.len();
            node_of[s] = a;
            nodes.push(PatrolNode { position_world: world(s), kind: NodeKind::Corner });
            used[s] = true;
            if let Some(first) = skel_neighbours(img, w, h, s).first().copied() {
                if let Some(e) = trace_edge((img, w, h), s, first, &node_of, &mut used, &world) {
                    edges.push(e);
                }
            }
        }
    }
    let edges = edges.into_iter().flat_map(|e| split_loop(e, &mut nodes)).collect();
    assemble(nodes, edges)
}

/// A graph from parts built here; an edge that would be invalid (a
/// self-loop too short to split) is dropped with a warning.
fn assemble(nodes: Vec<PatrolNode>, edges: Vec<PatrolEdge>) -> PatrolGraph {
    let n = nodes.len();
    let (good, bad): (Vec<PatrolEdge>, Vec<PatrolEdge>) = edges.into_iter().partition(|e| e.a < n && e.b < n && e.a != e.b);
    if !bad.is_empty() {
        tracing::warn!(dropped = bad.len(), "patrol graph: degenerate skeleton edges dropped");
    }
    let mut adjacency = vec![Vec::new(); n];
    for (k, e) in good.iter().enumerate() {
        adjacency[e.a].push((e.b, k));
        adjacency[e.b].push((e.a, k));
    }
    PatrolGraph { nodes, edges: good, adjacency }
}

/// Walks the skeleton from node cell `s` through `first` to the next node cell.
fn trace_edge((img, w, h): (&[bool], usize, usize), s: usize, first: usize, node_of: &[usize], used: &mut [bool], world: &dyn Fn(usize) -> [f64; 2]) -> Option<PatrolEdge> {
    let mut poly = vec![world(s), world(first)];
    let (mut prev, mut cur) = (s, first);
    while node_of[cur] == usize::MAX {
        used[cur] = true;
        let around: Vec<usize> = skel_neighbours(img, w, h, cur).into_iter().filter(|&n| n != prev).collect();
        // Arriving at a node comes first; back at the start's own cluster only after a real loop.
        let arrive = around.iter().copied().find(|&n| node_of[n] != usize::MAX && (node_of[n] != node_of[s] || poly.len() > 3));
        let next = arrive.or_else(|| around.iter().copied().find(|&n| node_of[n] == usize::MAX && !used[n]));
        match next {
            Some(nx) => {
                (prev, cur) = (cur, nx);
                poly.push(world(cur));
            }
            None => return None,
        }
    }
    let length_m = poly.windows(2).map(|p| dist2(p[0], p[1])).sum();
    Some(PatrolEdge { a: node_of[s], b: node_of[cur], length_m, polyline_world: poly })
}

/// A loop edge from a node back to itself, split at its middle by a new corner node.
fn split_loop(e: PatrolEdge, nodes: &mut Vec<PatrolNode>) -> Vec<PatrolEdge> {
    if e.a != e.b || e.polyline_world.len() < 4 {
        return if e.a != e.b { vec![e] } else { Vec::new() };
    }
    let mid = e.polyline_world.len() / 2;
    let m = nodes.len();
    nodes.push(PatrolNode { position_world: e.polyline_world[mid], kind: NodeKind::Corner });
    let part = |pts: &[[f64; 2]], a, b| PatrolEdge { a, b, length_m: pts.windows(2).map(|p| dist2(p[0], p[1])).sum(), polyline_world: pts.to_vec() };
    vec![part(&e.polyline_world[..=mid], e.a, m), part(&e.polyline_world[mid..], m, e.a)]
}

/// Contracts edges shorter than `merge_m` between junctions (a square's or
/// a wide crossing's skeleton has several junction clusters close together).
fn merge_close_junctions(g: PatrolGraph, merge_m: f64) -> PatrolGraph {
    let n = g.nodes.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while p[r] != r {
            r = p[r];
        }
        p[i] = r;
        r
    }
    for e in &g.edges {
        if e.length_m < merge_m && g.nodes[e.a].kind == NodeKind::Junction && g.nodes[e.b].kind == NodeKind::Junction {
            let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
            parent[ra] = rb;
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
    let mut new_id = vec![usize::MAX; n];
    let mut nodes: Vec<PatrolNode> = Vec::new();
    let mut sums: Vec<([f64; 2], f64)> = Vec::new();
    for (i, &r) in roots.iter().enumerate() {
        if new_id[r] == usize::MAX {
            new_id[r] = nodes.len();
            nodes.push(g.nodes[i]);
            sums.push(([0.0, 0.0], 0.0));
        }
        let k = new_id[r];
        sums[k].0[0] += g.nodes[i].position_world[0];
        sums[k].0[1] += g.nodes[i].position_world[1];
        sums[k].1 += 1.0;
    }
    for (node, (s, c)) in nodes.iter_mut().zip(&sums) {
        node.position_world = [s[0] / c, s[1] / c];
    }
    let mut edges: Vec<PatrolEdge> = Vec::new();
    for e in g.edges {
        let (a, b) = (new_id[roots[e.a]], new_id[roots[e.b]]);
        if a == b {
            continue;
        }
        // Parallel edges (both sides of a pillar) stay: they are different ways round.
        edges.push(PatrolEdge { a, b, ..e });
    }
    assemble(nodes, edges)
}

/// Merges nodes closer than `spacing_m` (straight line, or along an edge
/// between them) until no two are, and names each node by its degree
/// afterwards (three or more corridors: a junction; one: an end; two: a
/// corner). A noisy self-built map thins to many short branches and kinks;
/// without this the patrol reaches several nodes at once and decides again
/// at every step. A merged node stands where its most important member
/// stood (a junction before an end before a corner, then the one with more
/// edges), so that node positions stay on traversable cells.
fn enforce_spacing(g: PatrolGraph, spacing_m: f64) -> PatrolGraph {
    if !(spacing_m > 0.0) {
        return g;
    }
    let rank = |k: NodeKind| match k {
        NodeKind::Junction => 2,
        NodeKind::End => 1,
        NodeKind::Corner => 0,
    };
    let mut g = g;
    loop {
        let n = g.nodes.len();
        // The closest pair first, so that chains of close nodes collapse towards their middle.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for e in &g.edges {
            let d = e.length_m.min(dist2(g.nodes[e.a].position_world, g.nodes[e.b].position_world));
            if d < spacing_m {
                pairs.push((d, e.a.min(e.b), e.a.max(e.b)));
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                let d = dist2(g.nodes[a].position_world, g.nodes[b].position_world);
                if d < spacing_m {
                    pairs.push((d, a, b));
                }
            }
        }
        if pairs.is_empty() {
            return g;
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        // One merge per node per round: positions move, so distances are measured again.
        let mut taken = vec![false; n];
        let mut into: Vec<usize> = (0..n).collect();
        let mut nodes = g.nodes.clone();
        for &(_, a, b) in &pairs {
            if taken[a] || taken[b] {
                continue;
            }
            (taken[a], taken[b]) = (true, true);
            let (na, nb) = (g.nodes[a], g.nodes[b]);
            // The survivor keeps a position that already was a node's (on a traversable cell).
            let key = |i: usize, k: NodeKind| (rank(k), g.adjacency[i].len());
            let keep_b = key(b, nb.kind) > key(a, na.kind);
            nodes[a] = if keep_b { nb } else { na };
            into[b] = a;
        }
        // Renumber the survivors; edges follow their ends, those that became loops go.
        let mut new_id = vec![usize::MAX; n];
        let mut kept = Vec::new();
        for i in 0..n {
            if into[i] == i {
                new_id[i] = kept.len();
                kept.push(nodes[i]);
            }
        }
        let edges: Vec<PatrolEdge> = g
            .edges
            .into_iter()
            .filter_map(|e| {
                let (a, b) = (new_id[into[e.a]], new_id[into[e.b]]);
                (a != b).then_some(PatrolEdge { a, b, ..e })
            })
            .collect();
        let mut graph = assemble(kept, edges);
        for i in 0..graph.nodes.len() {
            let degree = graph.adjacency[i].len();
            graph.nodes[i].kind = match degree {
                0 | 1 => NodeKind::End,
                2 => NodeKind::Corner,
                _ => NodeKind::Junction,
            };
        }
        g = graph;
    }
}

/// Connected components of the graph: per node, its component's index
/// (components numbered in order of their lowest node).
fn components(g: &PatrolGraph) -> Vec<usize> {
    let mut comp = vec![usize::MAX; g.nodes.len()];
    let mut next = 0;
    for s in 0..g.nodes.len() {
        if comp[s] != usize::MAX {
            continue;
        }
        let mut stack = vec![s];
        comp[s] = next;
        while let Some(i) = stack.pop() {
            for &(j, _) in g.neighbours(i) {
                if comp[j] == usize::MAX {
                    comp[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    comp
}

/// One connected graph of the free space the robot can walk. The skeleton
/// of a self-built map falls into pieces where the thinning or the pruning
/// cut a narrow passage, and it also traces free pockets the robot can
/// never reach (inside a building, beyond the map's rim). A piece the grid
/// connects to the largest one is joined to it by one edge between their
/// closest nodes (its length the grid path's: the lattice planner walks
/// it); a piece the grid does not connect is dropped. A patrol on a
/// graph in pieces never visits the junctions of the others.
fn join_components(g: PatrolGraph, costmap: &CostMap) -> PatrolGraph {
    let comp = components(&g);
    let count = comp.iter().copied().max().map_or(0, |m| m + 1);
    if count <= 1 {
        return g;
    }
    // The main piece: the longest (total edge length), nodes as a tie-break.
    let mut length = vec![0.0f64; count];
    let mut size = vec![0usize; count];
    for e in &g.edges {
        length[comp[e.a]] += e.length_m;
    }
    for &c in &comp {
        size[c] += 1;
    }
    let main = (0..count).max_by(|&a, &b| length[a].total_cmp(&length[b]).then(size[a].cmp(&size[b]))).unwrap_or(0);
    let mut joined: Vec<bool> = (0..count).map(|c| c == main).collect();
    let mut dropped = vec![false; count];
    let mut edges = g.edges.clone();
    // Joined pieces become part of the main one, so a chain of pieces joins in turn.
    loop {
        let mut best: Option<(f64, usize, usize)> = None;
        for a in (0..g.nodes.len()).filter(|&a| !joined[comp[a]] && !dropped[comp[a]]) {
            for b in (0..g.nodes.len()).filter(|&b| joined[comp[b]]) {
                let d = dist2(g.nodes[a].position_world, g.nodes[b].position_world);
                if best.is_none_or(|(bd, ..)| d < bd) {
                    best = Some((d, a, b));
                }
            }
        }
        let Some((_, a, b)) = best else { break };
        let (pa, pb) = (g.nodes[a].position_world, g.nodes[b].position_world);
        match grid_path_length(costmap, pa, pb, 1.0) {
            Ok(len) => {
                tracing::debug!(from = ?pa, to = ?pb, len, "patrol graph: a piece joined to the main one");
                edges.push(PatrolEdge { a, b, length_m: len, polyline_world: vec![pa, pb] });
                joined[comp[a]] = true;
            }
            Err(_) => {
                tracing::debug!(at = ?pa, nodes = size[comp[a]], "patrol graph: a piece the robot cannot reach dropped");
                dropped[comp[a]] = true;
            }
        }
    }
    let keep: Vec<bool> = comp.iter().map(|&c| !dropped[c]).collect();
    let mut new_id = vec![usize::MAX; g.nodes.len()];
    let mut nodes = Vec::new();
    for i in 0..g.nodes.len() {
        if keep[i] {
            new_id[i] = nodes.len();
            nodes.push(g.nodes[i]);
        }
    }
    let edges = edges.into_iter().filter(|e| keep[e.a] && keep[e.b]).map(|e| PatrolEdge { a: new_id[e.a], b: new_id[e.b], ..e }).collect();
    let mut graph = assemble(nodes, edges);
    for i in 0..graph.nodes.len() {
        graph.nodes[i].kind = match graph.adjacency[i].len() {
            0 | 1 => NodeKind::End,
            2 => NodeKind::Corner,
            _ => NodeKind::Junction,
        };
    }
    graph
}

/// Splits edges at the corners Douglas-Peucker finds along them.
fn split_corners(g: PatrolGraph, config: &PatrolGraphConfig) -> PatrolGraph {
    let mut nodes = g.nodes;
    let mut edges = Vec::new();
    for e in g.edges {
        let keep = douglas_peucker(&e.polyline_world, config.corner_tolerance_m);
        let corners: Vec<usize> = keep.windows(3).filter(|k| turn_angle(e.polyline_world[k[0]], e.polyline_world[k[1]], e.polyline_world[k[2]]) > config.corner_angle_rad).map(|k| k[1]).collect();
        let mut ends = vec![(0usize, e.a)];
        for c in corners {
            ends.push((c, nodes.len()));
            nodes.push(PatrolNode { position_world: e.polyline_world[c], kind: NodeKind::Corner });
        }
        ends.push((e.polyline_world.len() - 1, e.b));
        for w in ends.windows(2) {
            let pts = &e.polyline_world[w[0].0..=w[1].0];
            edges.push(PatrolEdge { a: w[0].1, b: w[1].1, length_m: pts.windows(2).map(|p| dist2(p[0], p[1])).sum(), polyline_world: pts.to_vec() });
        }
    }
    assemble(nodes, edges)
}

fn turn_angle(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
    let cross = u[0] * v[1] - u[1] * v[0];
    let dot = u[0] * v[0] + u[1] * v[1];
    cross.atan2(dot).abs()
}

/// Indices of the points Douglas-Peucker keeps (first and last included).
fn douglas_peucker(pts: &[[f64; 2]], tol: f64) -> Vec<usize> {
    fn rec(pts: &[[f64; 2]], lo: usize, hi: usize, tol: f64, out: &mut Vec<usize>) {
        let (a, b) = (pts[lo], pts[hi]);
        let len = dist2(a, b);
        let far = (lo + 1..hi)
            .map(|i| {
                let p = pts[i];
                let d = if len < 1e-12 { dist2(p, a) } else { ((b[0] - a[0]) * (a[1] - p[1]) - (a[0] - p[0]) * (b[1] - a[1])).abs() / len };
                (i, d)
            })
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((i, _)) = far.filter(|&(_, d)| d > tol) {
            rec(pts, lo, i, tol, out);
            out.push(i);
            rec(pts, i, hi, tol, out);
        }
    }
    if pts.len() < 2 {
        return (0..pts.len()).collect();
    }
    let mut out = vec![0];
    rec(pts, 0, pts.len() - 1, tol, &mut out);
    out.push(pts.len() - 1);
    out
}

/// Colours of a grid picture's cells and of the patrol graph.
pub const FREE: Rgb<u8> = Rgb([255, 255, 255]);
pub const OCCUPIED: Rgb<u8> = Rgb([0, 0, 0]);
pub const UNKNOWN: Rgb<u8> = Rgb([160, 160, 160]);
pub const EDGE: Rgb<u8> = Rgb([40, 90, 230]);
pub const JUNCTION: Rgb<u8> = Rgb([220, 30, 30]);
pub const END: Rgb<u8> = Rgb([20, 170, 40]);
pub const CORNER: Rgb<u8> = Rgb([240, 150, 20]);

/// A world point in a grid picture's pixels (the cell's centre; image row 0
/// is the top, the highest y).
pub fn grid_px(grid: &OccupancyGrid, world: [f64; 2]) -> (f32, f32) {
    let x = (world[0] - grid.origin_world[0]) / grid.resolution_m;
    let y = grid.height as f64 - (world[1] - grid.origin_world[1]) / grid.resolution_m;
    (x as f32 - 0.5, y as f32 - 0.5)
}

/// Line widths for a grid picture: about 0.2 m, at least 2 px.
fn stroke_px(grid: &OccupancyGrid) -> f32 {
    ((0.2 / grid.resolution_m) as f32).clamp(2.0, 6.0)
}

/// The grid (free white, occupied black, unknown grey; image row 0 is the
/// top, the highest y) with the graph's edges in blue and its nodes (over
/// an ink outline): junctions red, ends green, corners orange.
pub fn draw(grid: &OccupancyGrid, graph: &PatrolGraph) -> RgbImage {
    let cell = |c: usize, r: usize| grid.cells.get(r * grid.width + c).copied().unwrap_or(Cell::Unknown);
    let mut img = RgbImage::from_fn(grid.width as u32, grid.height as u32, |x, y| match cell(x as usize, grid.height - 1 - y as usize) {
        Cell::Free => FREE,
        Cell::Occupied => OCCUPIED,
        Cell::Unknown => UNKNOWN,
    });
    let w = stroke_px(grid);
    for e in &graph.edges {
        let pts: Vec<(f32, f32)> = e.polyline_world.iter().map(|p| grid_px(grid, *p)).collect();
        sheepdog_viz::shapes::polyline(&mut img, &pts, w, EDGE);
    }
    let r = ((0.3 / grid.resolution_m) as f32).max(3.0);
    for n in &graph.nodes {
        let colour = match n.kind {
            NodeKind::Junction => JUNCTION,
            NodeKind::End => END,
            NodeKind::Corner => CORNER,
        };
        sheepdog_viz::shapes::outlined_disc(&mut img, grid_px(grid, n.position_world), r, colour, 1.5, Rgb([25, 25, 25]));
    }
    img
}

/// The legend of [`draw`]'s marks (cells, and the graph when it has nodes).
pub fn grid_legend(graph: &PatrolGraph) -> Vec<LegendEntry> {
    let mut e = vec![
        LegendEntry::new(Mark::Square(FREE), "free"),
        LegendEntry::new(Mark::Square(OCCUPIED), "occupied"),
        LegendEntry::new(Mark::Square(UNKNOWN), "unknown"),
    ];
    if !graph.nodes.is_empty() {
        e.push(LegendEntry::new(Mark::Line(EDGE, 3.0), format!("patrol graph ({} edges)", graph.edges.len())));
        e.push(LegendEntry::new(Mark::Disc(JUNCTION), format!("junction ({})", graph.count(NodeKind::Junction))));
        e.push(LegendEntry::new(Mark::Disc(END), format!("end ({})", graph.count(NodeKind::End))));
        e.push(LegendEntry::new(Mark::Disc(CORNER), format!("corner ({})", graph.count(NodeKind::Corner))));
    }
    e
}

/// Adds the title lines (top left), the legend (bottom right) and a metre
/// scale bar (bottom left) to a grid picture; text grows with the picture.
pub fn annotate(img: &mut RgbImage, grid: &OccupancyGrid, title_lines: &[&str], entries: &[LegendEntry]) {
    let px = sheepdog_viz::text_px_for(img.width(), img.height()).min(16.0);
    if !title_lines.is_empty() {
        title(img, Corner::TopLeft, title_lines, 1.2 * px);
    }
    legend(img, Corner::BottomRight, entries, px);
    scale_bar(img, Corner::BottomLeft, 1.0 / grid.resolution_m, px);
}

/// Draws a polyline (a planned path, a route between crowds) over a grid
/// picture from [`draw`], about 0.2 m wide.
pub fn draw_path(img: &mut RgbImage, grid: &OccupancyGrid, points_world: &[[f64; 2]], colour: Rgb<u8>) {
    let pts: Vec<(f32, f32)> = points_world.iter().map(|p| grid_px(grid, *p)).collect();
    sheepdog_viz::shapes::polyline(img, &pts, stroke_px(grid), colour);
}

/// Marks a world point (a crowd, a cue, the robot) with a filled disc.
pub fn draw_marker(img: &mut RgbImage, grid: &OccupancyGrid, world: [f64; 2], radius_m: f64, colour: Rgb<u8>) {
    plot_disc(img, grid, world, radius_m, colour);
}

/// Fills a disc of radius `radius_m` (at least one pixel) at a world point.
pub(crate) fn plot_disc(img: &mut RgbImage, grid: &OccupancyGrid, world: [f64; 2], radius_m: f64, colour: Rgb<u8>) {
    let r_px = (radius_m / grid.resolution_m).round() as i64;
    let cx = ((world[0] - grid.origin_world[0]) / grid.resolution_m).floor() as i64;
    let cy = grid.height as i64 - 1 - ((world[1] - grid.origin_world[1]) / grid.resolution_m).floor() as i64;
    for dy in -r_px..=r_px {
        for dx in -r_px..=r_px {
            let (x, y) = (cx + dx, cy + dy);
            if dx * dx + dy * dy <= r_px * r_px && x >= 0 && y >= 0 && x < img.width() as i64 && y < img.height() as i64 {
                img.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::CostMapConfig;
    use crate::test_maps::{campus_like_grid, free_rect, plus_grid};

    #[test]
    fn plus_shaped_corridors_give_one_junction_and_four_ends() {
        let grid = plus_grid();
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let g = PatrolGraph::from_costmap(&cm, &PatrolGraphConfig::default());
        assert_eq!(g.count(NodeKind::Junction), 1, "{:?}", g.nodes);
        assert_eq!(g.count(NodeKind::End), 4, "{:?}", g.nodes);
        assert_eq!(g.count(NodeKind::Corner), 0, "{:?}", g.nodes);
        assert_eq!(g.edges.len(), 4);
        let j = g.nodes.iter().position(|n| n.kind == NodeKind::Junction).unwrap();
        assert!(dist2(g.nodes[j].position_world, [10.0, 10.0]) < 0.3, "{:?}", g.nodes[j]);
        assert_eq!(g.neighbours(j).len(), 4);
        for e in &g.edges {
            // Each arm runs from the centre to near its end: 9 m less the lethal band at the end.
            assert!(e.length_m > 7.5 && e.length_m < 9.2, "{}", e.length_m);
            let end = g.nodes[if e.a == j { e.b } else { e.a }].position_world;
            let off_axis = (end[0] - 10.0).abs().min((end[1] - 10.0).abs());
            assert!(off_axis < 0.3, "end {end:?} on an arm's axis");
        }
    }

    #[test]
    fn an_l_corridor_has_a_corner_and_a_ring_has_nodes() {
        let mut grid = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 200, Cell::Occupied);
        free_rect(&mut grid, 2.0, 2.0, 4.0, 18.0, Cell::Free);
        free_rect(&mut grid, 2.0, 2.0, 18.0, 4.0, Cell::Free);
        let g = PatrolGraph::from_costmap(&CostMap::from_grid(&grid, &CostMapConfig::default()), &PatrolGraphConfig::default());
        assert_eq!((g.count(NodeKind::End), g.count(NodeKind::Corner), g.count(NodeKind::Junction)), (2, 1, 0), "{:?}", g.nodes);
        let c = g.nodes.iter().find(|n| n.kind == NodeKind::Corner).unwrap();
        assert!(dist2(c.position_world, [3.0, 3.0]) < 0.8, "{c:?}");
        // A square ring corridor: no junctions and no ends; corners at its four turns.
        let mut ring = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 200, Cell::Occupied);
        free_rect(&mut ring, 2.0, 2.0, 18.0, 18.0, Cell::Free);
        free_rect(&mut ring, 4.0, 4.0, 16.0, 16.0, Cell::Occupied);
        let g = PatrolGraph::from_costmap(&CostMap::from_grid(&ring, &CostMapConfig::default()), &PatrolGraphConfig::default());
        assert_eq!(g.count(NodeKind::End) + g.count(NodeKind::Junction), 0, "{:?}", g.nodes);
        assert!(g.count(NodeKind::Corner) >= 4, "{:?}", g.nodes);
        let total: f64 = g.edges.iter().map(|e| e.length_m).sum();
        assert!((total - 4.0 * 14.0).abs() < 4.0, "ring length {total}");
        assert!(g.nodes.iter().all(|n| g.neighbours(g.nodes.iter().position(|m| m == n).unwrap()).len() == 2));
    }

    #[test]
    fn a_pole_in_a_room_changes_nothing() {
        let mut room = OccupancyGrid::new(0.1, [0.0, 0.0], 120, 80, Cell::Occupied);
        free_rect(&mut room, 1.0, 1.0, 11.0, 7.0, Cell::Free);
        let mut with_pole = room.clone();
        free_rect(&mut with_pole, 5.8, 3.8, 6.2, 4.2, Cell::Occupied);
        let graph = |g: &OccupancyGrid| PatrolGraph::from_costmap(&CostMap::from_grid(g, &CostMapConfig::default()), &PatrolGraphConfig::default());
        let (a, b) = (graph(&room), graph(&with_pole));
        assert_eq!((a.nodes.len(), a.edges.len()), (b.nodes.len(), b.edges.len()), "{:?}\n{:?}", a.nodes, b.nodes);
        let cm = CostMap::from_grid(&with_pole, &CostMapConfig::default());
        assert!(b.nodes.iter().all(|n| cm.cost_at_world(n.position_world) < crate::costmap::LETHAL), "{:?}", b.nodes);
        // Counted as an obstacle when holes that small are kept: a loop round it.
        let kept = PatrolGraph::from_costmap(&cm, &PatrolGraphConfig { min_hole_m2: 0.0, ..Default::default() });
        assert!(kept.edges.len() > b.edges.len(), "{} vs {}", kept.edges.len(), b.edges.len());
    }

    /// The smallest distance between two nodes: straight line, and along each edge.
    fn closest_nodes_m(g: &PatrolGraph) -> f64 {
        let mut m = f64::INFINITY;
        for a in 0..g.nodes.len() {
            for b in a + 1..g.nodes.len() {
                m = m.min(dist2(g.nodes[a].position_world, g.nodes[b].position_world));
            }
        }
        g.edges.iter().map(|e| e.length_m).fold(m, f64::min)
    }

    #[test]
    fn no_two_nodes_are_closer_than_the_spacing_even_on_a_noisy_map() {
        // The campus-like map with speckle: isolated occupied cells and small
        // blobs scattered over the corridors and the square (a deterministic
        // LCG), as a one-walk log-odds map has them; and its free space
        // ragged along the walls.
        let mut grid = campus_like_grid();
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..4000 {
            let (x, y) = (5.0 + 110.0 * next(), 5.0 + 70.0 * next());
            let s = 0.05 + 0.5 * next();
            let cell = if next() < 0.8 { Cell::Occupied } else { Cell::Free };
            free_rect(&mut grid, x - s, y - s, x + s, y + s, cell);
        }
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let clean = PatrolGraph::from_costmap(&CostMap::from_grid(&campus_like_grid(), &CostMapConfig::default()), &PatrolGraphConfig::default());
        for spacing in [3.0, 5.0] {
            let g = PatrolGraph::from_costmap(&cm, &PatrolGraphConfig { min_node_spacing_m: spacing, ..Default::default() });
            let closest = closest_nodes_m(&g);
            eprintln!("noisy campus, spacing {spacing} m: {} nodes ({} junctions), closest pair {closest:.2} m", g.nodes.len(), g.count(NodeKind::Junction));
            assert!(closest >= spacing, "two nodes {closest:.2} m apart with a spacing of {spacing} m");
            for n in &g.nodes {
                assert!(cm.cost_at_world(n.position_world) < crate::costmap::LETHAL, "{n:?}");
            }
            // Kinds follow the degrees.
            for (i, n) in g.nodes.iter().enumerate() {
                let d = g.neighbours(i).len();
                assert_eq!(n.kind, if d >= 3 { NodeKind::Junction } else if d == 2 { NodeKind::Corner } else { NodeKind::End }, "node {i}: degree {d}");
            }
        }
        // Without the spacing the speckle gives nodes far closer together than the reach radius.
        let raw = PatrolGraph::from_costmap(&cm, &PatrolGraphConfig { min_node_spacing_m: 0.0, ..Default::default() });
        assert!(closest_nodes_m(&raw) < 1.5 && raw.nodes.len() > clean.nodes.len(), "{} nodes, closest {:.2} m", raw.nodes.len(), closest_nodes_m(&raw));
        assert!(closest_nodes_m(&clean) >= 3.0);
    }

    #[test]
    fn pieces_the_grid_connects_are_joined_and_unreachable_ones_dropped() {
        // Two corridors along y = 5 m, x 1..19 and 25..44, joined by an open gap at x 19..25
        // (the skeleton's two pieces are made by hand); a walled-in room at (40, 15) m.
        let mut grid = OccupancyGrid::new(0.1, [0.0, 0.0], 450, 200, Cell::Occupied);
        free_rect(&mut grid, 1.0, 3.0, 44.0, 7.0, Cell::Free);
        free_rect(&mut grid, 36.0, 12.0, 44.0, 18.0, Cell::Free);
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let node = |x: f64, y: f64| PatrolNode { position_world: [x, y], kind: NodeKind::End };
        let edge = |a: usize, b: usize, pa: [f64; 2], pb: [f64; 2]| PatrolEdge { a, b, length_m: dist2(pa, pb), polyline_world: vec![pa, pb] };
        let nodes = vec![node(3.0, 5.0), node(17.0, 5.0), node(27.0, 5.0), node(42.0, 5.0), node(38.0, 15.0), node(42.0, 15.0)];
        let p: Vec<[f64; 2]> = nodes.iter().map(|n| n.position_world).collect();
        let edges = vec![edge(0, 1, p[0], p[1]), edge(2, 3, p[2], p[3]), edge(4, 5, p[4], p[5])];
        let g = join_components(PatrolGraph::from_parts(nodes, edges).unwrap(), &cm);
        // The room's two nodes are gone; one edge joins (17, 5) to (27, 5), its length the grid path's 10 m.
        assert_eq!(g.nodes.len(), 4);
        assert!(g.nodes.iter().all(|n| n.position_world[1] < 10.0));
        assert_eq!(g.edges.len(), 3);
        let xs = |e: &PatrolEdge| { let (a, b) = (g.nodes[e.a].position_world[0], g.nodes[e.b].position_world[0]); (a.min(b), a.max(b)) };
        let bridge = g.edges.iter().find(|e| xs(e) == (17.0, 27.0)).expect("a bridge from (17, 5) to (27, 5)");
        assert!((bridge.length_m - 10.0).abs() < 0.2, "{}", bridge.length_m);
        assert_eq!(components(&g).iter().max(), Some(&0), "one piece");
        // Kinds follow the degrees: the ends of the bridge are corners now.
        assert_eq!(g.count(NodeKind::Corner), 2);
        assert_eq!(g.count(NodeKind::End), 2);
    }

    #[test]
    fn campus_graph_finds_the_nine_crossings_and_draws() {
        let grid = campus_like_grid();
        let cm = CostMap::from_grid(&grid, &CostMapConfig::default());
        let t0 = std::time::Instant::now();
        let g = PatrolGraph::from_costmap(&cm, &PatrolGraphConfig::default());
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        eprintln!("campus patrol graph: {} nodes ({} junctions, {} ends, {} corners), {} edges in {ms:.0} ms", g.nodes.len(), g.count(NodeKind::Junction), g.count(NodeKind::End), g.count(NodeKind::Corner), g.edges.len());
        // Every corridor crossing outside the square has a junction node within 1 m.
        for x in [10.0, 60.0, 110.0] {
            for y in [10.0, 40.0, 70.0] {
                if (x, y) == (60.0, 40.0) {
                    continue;
                }
                let near = g.nodes.iter().filter(|n| n.kind == NodeKind::Junction).map(|n| dist2(n.position_world, [x, y])).fold(f64::INFINITY, f64::min);
                assert!(near < 1.0, "no junction at ({x}, {y}): nearest {near}");
            }
        }
        // Every node's position is traversable and the graph is connected.
        for n in &g.nodes {
            assert!(cm.cost_at_world(n.position_world) < crate::costmap::LETHAL, "{n:?}");
        }
        let mut seen = vec![false; g.nodes.len()];
        let mut stack = vec![0];
        while let Some(i) = stack.pop() {
            if !std::mem::replace(&mut seen[i], true) {
                stack.extend(g.neighbours(i).iter().map(|&(n, _)| n));
            }
        }
        assert!(seen.iter().all(|&s| s), "connected");
        let img = draw(&grid, &g);
        assert_eq!((img.width(), img.height()), (1200, 800));
        // The junction at (10, 10) m is drawn red: image row = 799 - 100.
        let red = (95..106).any(|x| (690..705).any(|y| img.get_pixel(x, y) == &Rgb([220, 30, 30])));
        assert!(red);
        // A path drawn over it: its end pixels take the colour.
        let mut img = img;
        draw_path(&mut img, &grid, &[[15.0, 10.0], [15.0, 10.0 + 0.05], [55.0, 10.05]], Rgb([200, 0, 200]));
        draw_marker(&mut img, &grid, [55.0, 10.05], 0.5, Rgb([0, 200, 200]));
        assert_eq!(img.get_pixel(150, 799 - 100), &Rgb([200, 0, 200]));
        assert_eq!(img.get_pixel(300, 799 - 100), &Rgb([200, 0, 200]));
        assert_eq!(img.get_pixel(550, 799 - 100), &Rgb([0, 200, 200]));
        if let Ok(dir) = std::env::var("SHEEPDOG_TEST_PNG_DIR") {
            let _ = img.save(std::path::Path::new(&dir).join("campus_patrol_graph.png"));
        }
    }
}
