//! Social graph and crowd graph (the seed paper's section on crowd detection).
//!
//! The social graph has the confirmed people as nodes and an edge for every pair
//! within sensing range, labelled by distance: danger (< `danger_m`), warning
//! (< `warning_m`), else safe. The crowd graph is the set of connected components
//! over warning and danger edges with at least `crowd_min_members` people; a
//! crowd keeps its ID from one cycle to the next when its members mostly stay
//! (maximum-overlap assignment between old and new crowds).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::hungarian::{max_weight_assignment, WeightMatrix};
use crate::{NavError, Vec2};

/// Thresholds of the social and crowd graphs. Every field has a default, so an
/// empty configuration file is valid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SocialGraphConfig {
    /// Closer than this is a danger (too close) edge, metres.
    pub danger_m: f64,
    /// Closer than this (and not danger) is a warning edge, metres.
    pub warning_m: f64,
    /// Pairs further apart than this get no edge at all, metres.
    pub sensing_range_m: f64,
    /// A connected group smaller than this is not a crowd.
    pub crowd_min_members: usize,
    /// An old crowd's ID passes to a new one only if their member sets overlap
    /// by at least this Jaccard index (|A and B| / |A or B|).
    pub crowd_min_jaccard: f64,
}

impl Default for SocialGraphConfig {
    fn default() -> Self {
        Self { danger_m: 1.0, warning_m: 2.0, sensing_range_m: 10.0, crowd_min_members: 2, crowd_min_jaccard: 0.3 }
    }
}

impl SocialGraphConfig {
    /// Rejects thresholds that make no sense (so a bad file is an error, not odd graphs).
    pub fn validate(&self) -> Result<(), NavError> {
        let finite = [self.danger_m, self.warning_m, self.sensing_range_m, self.crowd_min_jaccard]
            .iter()
            .all(|x| x.is_finite());
        if !finite {
            return Err(NavError::Config("social graph thresholds must be finite".into()));
        }
        if !(0.0 < self.danger_m && self.danger_m <= self.warning_m && self.warning_m <= self.sensing_range_m) {
            return Err(NavError::Config(format!(
                "need 0 < danger_m ({}) <= warning_m ({}) <= sensing_range_m ({})",
                self.danger_m, self.warning_m, self.sensing_range_m
            )));
        }
        if !(0.0..=1.0).contains(&self.crowd_min_jaccard) {
            return Err(NavError::Config(format!("crowd_min_jaccard {} not in [0, 1]", self.crowd_min_jaccard)));
        }
        Ok(())
    }
}

/// Distance class of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeLabel {
    Safe,
    Warning,
    Danger,
}

/// A node: one confirmed person, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Person {
    pub id: u64,
    pub position_world: Vec2,
}

/// An edge between two people (`a < b`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub a: u64,
    pub b: u64,
    pub distance_m: f64,
    pub label: EdgeLabel,
}

/// The social graph of one cycle.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SocialGraph {
    pub people: Vec<Person>,
    pub edges: Vec<Edge>,
}

impl SocialGraph {
    /// Builds the graph; people at non-finite positions are left out (logged).
    pub fn build(people: &[Person], cfg: &SocialGraphConfig) -> Self {
        let people: Vec<Person> = people
            .iter()
            .copied()
            .filter(|p| {
                let ok = p.position_world.iter().all(|x| x.is_finite());
                if !ok {
                    tracing::warn!(id = p.id, "person at a non-finite position left out of the social graph");
                }
                ok
            })
            .collect();
        let mut edges = Vec::new();
        for (i, p) in people.iter().enumerate() {
            for q in &people[i + 1..] {
                let d = (p.position_world - q.position_world).norm();
                if d > cfg.sensing_range_m {
                    continue;
                }
                let label = if d < cfg.danger_m {
                    EdgeLabel::Danger
                } else if d < cfg.warning_m {
                    EdgeLabel::Warning
                } else {
                    EdgeLabel::Safe
                };
                edges.push(Edge { a: p.id.min(q.id), b: p.id.max(q.id), distance_m: d, label });
            }
        }
        Self { people, edges }
    }

    /// The too-close pairs (danger edges), `(a, b)` with `a < b`.
    pub fn too_close_pairs(&self) -> Vec<(u64, u64)> {
        self.edges.iter().filter(|e| e.label == EdgeLabel::Danger).map(|e| (e.a, e.b)).collect()
    }

    /// Connected components over warning and danger edges (singletons included),
    /// each as sorted member IDs, ordered by smallest member.
    pub fn components(&self) -> Vec<Vec<u64>> {
        let index: BTreeMap<u64, usize> = self.people.iter().enumerate().map(|(i, p)| (p.id, i)).collect();
        let mut parent: Vec<usize> = (0..self.people.len()).collect();
        fn find(parent: &mut [usize], mut x: usize) -> usize {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        }
        for e in self.edges.iter().filter(|e| e.label != EdgeLabel::Safe) {
            if let (Some(&i), Some(&j)) = (index.get(&e.a), index.get(&e.b)) {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
        let mut groups: BTreeMap<usize, Vec<u64>> = BTreeMap::new();
        for i in 0..self.people.len() {
            let r = find(&mut parent, i);
            groups.entry(r).or_default().push(self.people[i].id);
        }
        let mut out: Vec<Vec<u64>> = groups
            .into_values()
            .map(|mut g| {
                g.sort_unstable();
                g
            })
            .collect();
        out.sort();
        out
    }
}

/// One crowd: a connected group over warning and danger edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Crowd {
    pub id: u64,
    /// Sorted person IDs.
    pub members: Vec<u64>,
    pub centroid_world: Vec2,
    /// Axis-aligned bounds of the members' positions, world frame.
    pub extent_min_world: Vec2,
    pub extent_max_world: Vec2,
    /// Largest member distance from the centroid, metres.
    pub radius_m: f64,
    /// Number of members.
    pub weight: usize,
    /// Cycles this crowd has existed (1 on the cycle it appears).
    pub age_cycles: u64,
    /// Time since it first appeared, seconds.
    pub age_s: f64,
    pub first_seen_s: f64,
}

/// Keeps crowd IDs stable across cycles.
#[derive(Debug, Clone, Default)]
pub struct CrowdTracker {
    cfg: SocialGraphConfig,
    next_id: u64,
    crowds: Vec<Crowd>,
}

impl CrowdTracker {
    pub fn new(cfg: SocialGraphConfig) -> Self {
        Self { cfg, next_id: 1, crowds: Vec::new() }
    }

    /// The crowds of the last update.
    pub fn crowds(&self) -> &[Crowd] {
        &self.crowds
    }

    /// Computes this cycle's crowds from `graph` at `time_s` and carries IDs over.
    pub fn update(&mut self, graph: &SocialGraph, time_s: f64) -> &[Crowd] {
        let positions: BTreeMap<u64, Vec2> = graph.people.iter().map(|p| (p.id, p.position_world)).collect();
        let groups: Vec<Vec<u64>> = graph
            .components()
            .into_iter()
            .filter(|g| g.len() >= self.cfg.crowd_min_members.max(1))
            .collect();

        // Old crowd x new group weights: shared members; carry over by maximum overlap.
        let mut w = WeightMatrix::filled(self.crowds.len(), groups.len(), 0.0);
        for (i, old) in self.crowds.iter().enumerate() {
            for (j, g) in groups.iter().enumerate() {
                w.set(i, j, intersection(&old.members, g) as f64);
            }
        }
        let mut inherited: Vec<Option<usize>> = vec![None; groups.len()];
        for (i, j) in max_weight_assignment(&w).into_iter().enumerate() {
            let Some(j) = j else { continue };
            let shared = w.get(i, j);
            let union = (self.crowds[i].members.len() + groups[j].len()) as f64 - shared;
            if shared > 0.0 && shared / union >= self.cfg.crowd_min_jaccard {
                inherited[j] = Some(i);
            }
        }

        let mut next = Vec::with_capacity(groups.len());
        for (j, members) in groups.into_iter().enumerate() {
            let pts: Vec<Vec2> = members.iter().filter_map(|id| positions.get(id).copied()).collect();
            let n = pts.len().max(1) as f64;
            let centroid = pts.iter().sum::<Vec2>() / n;
            let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
            let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
            for p in &pts {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            let radius = pts.iter().map(|p| (p - centroid).norm()).fold(0.0, f64::max);
            let (id, first_seen, age_cycles) = match inherited[j] {
                Some(i) => {
                    let old = &self.crowds[i];
                    (old.id, old.first_seen_s, old.age_cycles + 1)
                }
                None => {
                    let id = self.next_id;
                    self.next_id += 1;
                    (id, time_s, 1)
                }
            };
            next.push(Crowd {
                id,
                weight: members.len(),
                members,
                centroid_world: centroid,
                extent_min_world: lo,
                extent_max_world: hi,
                radius_m: radius,
                age_cycles,
                age_s: time_s - first_seen,
                first_seen_s: first_seen,
            });
        }
        next.sort_by_key(|c| c.id);
        self.crowds = next;
        &self.crowds
    }
}

/// Size of the intersection of two sorted ID lists.
fn intersection(a: &[u64], b: &[u64]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(id: u64, x: f64, y: f64) -> Person {
        Person { id, position_world: Vec2::new(x, y) }
    }

    #[test]
    fn edges_labelled_by_distance() {
        let cfg = SocialGraphConfig::default();
        let people = [person(1, 0.0, 0.0), person(2, 0.9, 0.0), person(3, 0.0, 1.5), person(4, 30.0, 0.0)];
        let g = SocialGraph::build(&people, &cfg);
        let label = |a, b| g.edges.iter().find(|e| e.a == a && e.b == b).map(|e| e.label);
        assert_eq!(label(1, 2), Some(EdgeLabel::Danger));
        assert_eq!(label(1, 3), Some(EdgeLabel::Warning));
        // |(0.9,0)-(0,1.5)| = 1.749 -> warning
        assert_eq!(label(2, 3), Some(EdgeLabel::Warning));
        // 30 m is beyond sensing range: no edge.
        assert_eq!(label(1, 4), None);
        assert_eq!(g.edges.len(), 3);
        assert_eq!(g.too_close_pairs(), vec![(1, 2)]);
        // Boundary: exactly 1.0 m is warning, exactly 2.0 m is safe (strict <).
        let g = SocialGraph::build(&[person(1, 0.0, 0.0), person(2, 1.0, 0.0), person(3, -2.0, 0.0)], &cfg);
        assert_eq!(g.edges.iter().map(|e| e.label).collect::<Vec<_>>(), [EdgeLabel::Warning, EdgeLabel::Safe, EdgeLabel::Safe]);
    }

    #[test]
    fn config_defaults_and_validation() {
        let c: SocialGraphConfig = serde_json::from_str(r#"{"danger_m": 1.5}"#).unwrap();
        assert_eq!(c.danger_m, 1.5);
        assert_eq!(c.warning_m, 2.0);
        assert!(c.validate().is_ok());
        let bad = SocialGraphConfig { danger_m: 3.0, ..SocialGraphConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("danger_m"));
        let custom = SocialGraphConfig { danger_m: 0.5, warning_m: 0.8, ..SocialGraphConfig::default() };
        let g = SocialGraph::build(&[person(1, 0.0, 0.0), person(2, 0.9, 0.0)], &custom);
        assert_eq!(g.edges[0].label, EdgeLabel::Safe);
    }

    #[test]
    fn non_finite_people_are_dropped() {
        let g = SocialGraph::build(&[person(1, f64::NAN, 0.0), person(2, 0.0, 0.0)], &SocialGraphConfig::default());
        assert_eq!(g.people.len(), 1);
        assert!(g.edges.is_empty());
    }

    #[test]
    fn crowds_are_components_over_close_edges() {
        let cfg = SocialGraphConfig::default();
        // A chain 1-2-3 (1.5 m apart each, so 1-3 is 3 m: safe, still one crowd via 2),
        // a pair 4-5, and a loner 6.
        let people = [
            person(1, 0.0, 0.0),
            person(2, 1.5, 0.0),
            person(3, 3.0, 0.0),
            person(4, 10.0, 0.0),
            person(5, 10.5, 0.0),
            person(6, 20.0, 5.0),
        ];
        let g = SocialGraph::build(&people, &cfg);
        assert_eq!(g.components(), vec![vec![1, 2, 3], vec![4, 5], vec![6]]);
        let mut t = CrowdTracker::new(cfg);
        let crowds = t.update(&g, 0.0).to_vec();
        assert_eq!(crowds.len(), 2);
        let c = &crowds[0];
        assert_eq!((c.id, c.members.clone(), c.weight), (1, vec![1, 2, 3], 3));
        assert!((c.centroid_world - Vec2::new(1.5, 0.0)).norm() < 1e-12);
        assert_eq!((c.extent_min_world, c.extent_max_world), (Vec2::new(0.0, 0.0), Vec2::new(3.0, 0.0)));
        assert!((c.radius_m - 1.5).abs() < 1e-12);
        assert_eq!(crowds[1].members, vec![4, 5]);
    }

    #[test]
    fn crowd_ids_stable_across_cycles() {
        let cfg = SocialGraphConfig::default();
        let mut t = CrowdTracker::new(cfg.clone());
        let c0 = t.update(&SocialGraph::build(&[person(1, 0.0, 0.0), person(2, 1.0, 0.0), person(7, 9.0, 9.0), person(8, 9.5, 9.0)], &cfg), 0.0).to_vec();
        let id_a = c0.iter().find(|c| c.members == vec![1, 2]).unwrap().id;
        let id_b = c0.iter().find(|c| c.members == vec![7, 8]).unwrap().id;
        // Next cycle: person 3 joins crowd A, the crowds moved; IDs carry over.
        let c1 = t
            .update(&SocialGraph::build(&[person(1, 0.3, 0.0), person(2, 1.3, 0.0), person(3, 2.0, 0.5), person(7, 8.0, 9.0), person(8, 8.5, 9.0)], &cfg), 0.1)
            .to_vec();
        let a = c1.iter().find(|c| c.members == vec![1, 2, 3]).unwrap();
        assert_eq!(a.id, id_a);
        assert_eq!(a.age_cycles, 2);
        assert!((a.age_s - 0.1).abs() < 1e-12);
        assert_eq!(c1.iter().find(|c| c.members == vec![7, 8]).unwrap().id, id_b);
        // Crowd B disperses, a new pair forms elsewhere: it gets a fresh ID.
        let c2 = t
            .update(&SocialGraph::build(&[person(1, 0.3, 0.0), person(2, 1.3, 0.0), person(3, 2.0, 0.5), person(7, 0.0, 20.0), person(8, 8.5, 29.0), person(11, 5.0, -9.0), person(12, 5.5, -9.0)], &cfg), 0.2)
            .to_vec();
        assert_eq!(c2.len(), 2);
        assert_eq!(c2.iter().find(|c| c.members == vec![1, 2, 3]).unwrap().id, id_a);
        let fresh = c2.iter().find(|c| c.members == vec![11, 12]).unwrap();
        assert!(fresh.id != id_a && fresh.id != id_b);
        assert_eq!(fresh.age_cycles, 1);
    }

    proptest::proptest! {
        /// Components equal a breadth-first search over pairs closer than warning_m.
        #[test]
        fn components_match_bfs(pts in proptest::collection::vec((-6.0f64..6.0, -6.0f64..6.0), 0..25)) {
            let cfg = SocialGraphConfig::default();
            let people: Vec<Person> = pts.iter().enumerate().map(|(i, &(x, y))| person(i as u64 + 1, x, y)).collect();
            let g = SocialGraph::build(&people, &cfg);
            let n = people.len();
            let mut seen = vec![false; n];
            let mut expected = Vec::new();
            for s in 0..n {
                if seen[s] { continue; }
                seen[s] = true;
                let (mut queue, mut comp) = (vec![s], vec![]);
                while let Some(i) = queue.pop() {
                    comp.push(people[i].id);
                    for j in 0..n {
                        if !seen[j] && (people[i].position_world - people[j].position_world).norm() < cfg.warning_m {
                            seen[j] = true;
                            queue.push(j);
                        }
                    }
                }
                comp.sort_unstable();
                expected.push(comp);
            }
            expected.sort();
            proptest::prop_assert_eq!(g.components(), expected);
            // Every pair within sensing range has exactly one edge.
            let pairs = (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .filter(|&(i, j)| (people[i].position_world - people[j].position_world).norm() <= cfg.sensing_range_m)
                .count();
            proptest::prop_assert_eq!(g.edges.len(), pairs);
        }
    }

    #[test]
    fn split_keeps_id_with_larger_part() {
        let cfg = SocialGraphConfig::default();
        let mut t = CrowdTracker::new(cfg.clone());
        let ppl: Vec<Person> = (1..=5).map(|i| person(i, i as f64, 0.0)).collect();
        let id = t.update(&SocialGraph::build(&ppl, &cfg), 0.0)[0].id;
        // 1, 2, 3 stay together, 4 and 5 walk away together.
        let mut moved = ppl.clone();
        moved[3].position_world.y = 10.0;
        moved[4].position_world.y = 10.0;
        let c = t.update(&SocialGraph::build(&moved, &cfg), 0.1).to_vec();
        assert_eq!(c.iter().find(|c| c.members == vec![1, 2, 3]).unwrap().id, id);
        assert_ne!(c.iter().find(|c| c.members == vec![4, 5]).unwrap().id, id);
    }
}
