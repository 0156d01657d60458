//! Crowd-aware routing as the paper states it: the crowds are nodes with a
//! weight by their size and a time window (by when the crowd is expected to
//! still be there); a route from the robot through some of them costs the
//! sum of its edge energies minus the weights of the crowds it reaches minus
//! their number, and a crowd reached after its window counts for nothing
//! (so a route never goes there). A depth-first branch and bound finds the
//! route of least cost: exact while it finishes within its time budget
//! (every instance of up to 10 crowds does in milliseconds), the best found
//! so far otherwise.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::costmap::{path_lengths_from, CostMap};
use crate::PlanningError;
use crate::search_budget::SearchClock;

/// One crowd as routing sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crowd {
    pub id: u64,
    /// Where the robot should go to reach it (predicted forward), metres.
    pub position_world: [f64; 2],
    /// Gain for reaching it (grows with its size).
    pub weight: f64,
    /// Mission time by which it is expected to still be there, seconds.
    pub window_end_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RoutingConfig {
    /// Edge energy per metre of grid path (the paper's e_j = this x length).
    pub energy_per_m: f64,
    /// Robot speed along the path, m/s (arrival times for the windows).
    pub speed_m_s: f64,
    /// Time spent at each crowd before leaving for the next (the cue), seconds.
    pub dwell_s: f64,
    /// Wall-clock budget of the search (with `clock` Wall); past it the best route so far is returned.
    pub time_budget_s: f64,
    /// What the budget counts: `time_budget_s` of wall-clock time, or `work_budget_nodes` search nodes.
    pub clock: SearchClock,
    /// Search nodes budget (with `clock` Work).
    pub work_budget_nodes: u64,
}

impl Default for RoutingConfig {
    fn default() -> Self {
        Self { energy_per_m: 0.05, speed_m_s: 0.6, dwell_s: 10.0, time_budget_s: 0.05, clock: SearchClock::Wall, work_budget_nodes: 200_000 }
    }
}

/// Path lengths between the robot's start (index 0) and the crowds
/// (index i + 1 for crowd i), metres; `f64::INFINITY` where there is no path.
#[derive(Debug, Clone, PartialEq)]
pub struct LengthMatrix {
    n: usize,
    lengths_m: Vec<f64>,
}

impl LengthMatrix {
    /// From a function of (from, to) node indices (0 = start); called once per pair.
    pub fn from_fn(n_nodes: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let lengths_m = (0..n_nodes * n_nodes).map(|k| if k / n_nodes == k % n_nodes { 0.0 } else { f(k / n_nodes, k % n_nodes) }).collect();
        Self { n: n_nodes, lengths_m }
    }

    /// Grid path lengths on the cost map: the grid is undirected, so one
    /// early-stopping Dijkstra per node to the nodes after it. Points in the
    /// inflation snap to free cells within `snap_m`; a crowd that cannot be
    /// placed on the map is unreachable, a robot that cannot is an error.
    pub fn on_grid(costmap: &CostMap, start_world: [f64; 2], crowds: &[Crowd], snap_m: f64) -> Result<Self, PlanningError> {
        let points: Vec<[f64; 2]> = std::iter::once(start_world).chain(crowds.iter().map(|c| c.position_world)).collect();
        let n = points.len();
        let mut lengths_m = vec![0.0; n * n];
        for i in 0..n {
            let row = match path_lengths_from(costmap, points[i], &points[i + 1..], snap_m) {
                Ok(row) => row,
                Err(e) if i == 0 => return Err(e),
                Err(_) => vec![f64::INFINITY; n - i - 1],
            };
            for (k, len) in row.into_iter().enumerate() {
                let j = i + 1 + k;
                (lengths_m[i * n + j], lengths_m[j * n + i]) = (len, len);
            }
        }
        Ok(Self { n, lengths_m })
    }

    pub fn n_nodes(&self) -> usize {
        self.n
    }

    /// Path length from node `from` to node `to` (0 = start); infinite for an index out of range.
    pub fn get(&self, from: usize, to: usize) -> f64 {
        if from < self.n && to < self.n {
            self.lengths_m[from * self.n + to]
        } else {
            f64::INFINITY
        }
    }
}

/// Where the robot starts from and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RouteStart {
    /// For the record and the drawing; the search reads lengths from the matrix.
    pub position_world: [f64; 2],
    pub time_s: f64,
}

/// The route chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// Indices into the crowds, in visiting order (empty: no crowd is worth it).
    pub order: Vec<usize>,
    pub crowd_ids: Vec<u64>,
    /// Arrival time at each crowd of `order`, mission seconds.
    pub arrival_s: Vec<f64>,
    /// Sum of edge energies minus weights minus the number of crowds reached.
    pub cost: f64,
    /// The search finished: no route costs less.
    pub proven_optimal: bool,
    /// Search nodes visited.
    pub nodes_expanded: u64,
}

/// The cost of visiting `order` from the start and the arrival times, or
/// `None` if a crowd would be reached after its window or cannot be reached.
pub fn evaluate_route(start: &RouteStart, crowds: &[Crowd], lengths: &LengthMatrix, config: &RoutingConfig, order: &[usize]) -> Option<(f64, Vec<f64>)> {
    let (mut at, mut t, mut cost) = (0usize, start.time_s, 0.0);
    let mut arrivals = Vec::with_capacity(order.len());
    for &i in order {
        let len = lengths.get(at, i + 1);
        let arrive = t + len / config.speed_m_s;
        if !len.is_finite() || arrive > crowds.get(i)?.window_end_s {
            return None;
        }
        cost += config.energy_per_m * len - crowds[i].weight - 1.0;
        arrivals.push(arrive);
        t = arrive + config.dwell_s;
        at = i + 1;
    }
    Some((cost, arrivals))
}

/// The route of least cost over the crowds (depth-first branch and bound).
pub fn plan_route(start: &RouteStart, crowds: &[Crowd], lengths: &LengthMatrix, config: &RoutingConfig) -> Result<Route, PlanningError> {
    check_inputs(crowds, lengths, config)?;
    let mut search = Search::new(start, crowds, lengths, config);
    search.seed_greedy();
    let mut path = Vec::with_capacity(crowds.len());
    let complete = search.dfs(0, start.time_s, 0.0, 0, &mut path);
    let (cost, order) = (search.best_cost, search.best.clone());
    let arrival_s = evaluate_route(start, crowds, lengths, config, &order).map(|(_, a)| a).unwrap_or_default();
    tracing::debug!(crowds = crowds.len(), nodes = search.nodes, complete, cost, "route planned");
    Ok(Route { crowd_ids: order.iter().map(|&i| crowds[i].id).collect(), order, arrival_s, cost, proven_optimal: complete, nodes_expanded: search.nodes })
}

/// The reference the search is checked against: every ordered subset of
/// the crowds (feasible prefixes only), for benchmarks and tests; refuses
/// more than 10 crowds (about ten million routes).
pub fn exhaustive_route(start: &RouteStart, crowds: &[Crowd], lengths: &LengthMatrix, config: &RoutingConfig) -> Result<Route, PlanningError> {
    check_inputs(crowds, lengths, config)?;
    if crowds.len() > 10 {
        return Err(PlanningError::Invalid(format!("exhaustive routing: {} crowds, at most 10", crowds.len())));
    }
    struct Walk<'a> {
        eval: &'a dyn Fn(&[usize]) -> Option<f64>,
        best: (f64, Vec<usize>),
        count: u64,
    }
    fn go(w: &mut Walk, order: &mut Vec<usize>, n: usize) {
        w.count += 1;
        let Some(c) = (w.eval)(order) else { return }; // an infeasible prefix: so is every extension
        if c < w.best.0 - 1e-12 {
            w.best = (c, order.clone());
        }
        for i in 0..n {
            if !order.contains(&i) {
                order.push(i);
                go(w, order, n);
                order.pop();
            }
        }
    }
    let eval = |o: &[usize]| evaluate_route(start, crowds, lengths, config, o).map(|(c, _)| c);
    let mut walk = Walk { eval: &eval, best: (0.0, Vec::new()), count: 0 };
    go(&mut walk, &mut Vec::new(), crowds.len());
    let (cost, order) = walk.best;
    let arrival_s = evaluate_route(start, crowds, lengths, config, &order).map(|(_, a)| a).unwrap_or_default();
    Ok(Route { crowd_ids: order.iter().map(|&i| crowds[i].id).collect(), order, arrival_s, cost, proven_optimal: true, nodes_expanded: walk.count })
}

fn check_inputs(crowds: &[Crowd], lengths: &LengthMatrix, config: &RoutingConfig) -> Result<(), PlanningError> {
    if lengths.n_nodes() != crowds.len() + 1 {
        return Err(PlanningError::Invalid(format!("routing: {} crowds need a {}x{} length matrix, got {}x{}", crowds.len(), crowds.len() + 1, crowds.len() + 1, lengths.n_nodes(), lengths.n_nodes())));
    }
    if crowds.len() > 63 {
        return Err(PlanningError::Invalid(format!("routing: {} crowds, at most 63", crowds.len())));
    }
    let positive = |v: f64, zero_ok: bool| v > 0.0 || (zero_ok && v == 0.0);
    if !positive(config.speed_m_s, false) || !positive(config.energy_per_m, true) || !positive(config.dwell_s, true) {
        return Err(PlanningError::Invalid(format!("routing: speed {} m/s must be > 0, energy per metre {} and dwell {} s >= 0", config.speed_m_s, config.energy_per_m, config.dwell_s)));
    }
    if let Some(c) = crowds.iter().find(|c| !c.weight.is_finite() || c.weight < 0.0 || c.window_end_s.is_nan()) {
        return Err(PlanningError::Invalid(format!("routing: crowd {} has weight {} (must be finite, >= 0) and window end {} s", c.id, c.weight, c.window_end_s)));
    }
    if lengths.lengths_m.iter().any(|&l| l < 0.0 || l.is_nan()) {
        return Err(PlanningError::Invalid("routing: path lengths must be >= 0".into()));
    }
    Ok(())
}

/// Up to this many crowds the dominance table is a dense 2^n x n array;
/// past it, a hash map of the (set, last) pairs actually reached.
const DENSE_MEMO_CROWDS: usize = 11;
/// The hash map stops taking new pairs past this size (it only prunes).
const MAX_SPARSE_MEMO: usize = 1 << 18;

struct Search<'a> {
    crowds: &'a [Crowd],
    lengths: &'a LengthMatrix,
    config: &'a RoutingConfig,
    start: &'a RouteStart,
    /// Upper bound on what crowd i can still add: min(0, energy of its cheapest incoming edge - w_i - 1).
    best_gain: Vec<f64>,
    best_cost: f64,
    best: Vec<usize>,
    /// Per (visited set, last crowd): the (cost, time) of a partial route seen there.
    memo: Vec<(f64, f64)>,
    sparse_memo: std::collections::HashMap<(u64, u8), (f64, f64)>,
    nodes: u64,
    deadline: Instant,
    out_of_time: bool,
}

impl<'a> Search<'a> {
    fn new(start: &'a RouteStart, crowds: &'a [Crowd], lengths: &'a LengthMatrix, config: &'a RoutingConfig) -> Self {
        let n = crowds.len();
        let best_gain = (0..n)
            .map(|i| {
                let min_in = (0..=n).filter(|&a| a != i + 1).map(|a| lengths.get(a, i + 1)).fold(f64::INFINITY, f64::min);
                (config.energy_per_m * min_in - crowds[i].weight - 1.0).min(0.0)
            })
            .collect();
        let memo = if n <= DENSE_MEMO_CROWDS { vec![(f64::INFINITY, f64::INFINITY); (1usize << n) * n] } else { Vec::new() };
        let budget = Duration::from_secs_f64(config.time_budget_s.clamp(0.0, 3600.0));
        Self { crowds, lengths, config, start, best_gain, best_cost: 0.0, best: Vec::new(), memo, sparse_memo: Default::default(), nodes: 0, deadline: Instant::now() + budget, out_of_time: false }
    }

    /// A first incumbent: repeatedly go to the crowd that lowers the cost most.
    fn seed_greedy(&mut self) {
        let (mut order, mut at, mut t, mut cost, mut used) = (Vec::new(), 0usize, self.start.time_s, 0.0, 0u64);
        while let Some((i, delta, arrive)) = (0..self.crowds.len()).filter(|&i| used & (1 << i) == 0).filter_map(|i| self.step(at, t, i).map(|(d, a)| (i, d, a))).min_by(|a, b| a.1.total_cmp(&b.1)) {
            if delta >= 0.0 {
                break;
            }
            order.push(i);
            used |= 1 << i;
            cost += delta;
            (at, t) = (i + 1, arrive + self.config.dwell_s);
            if cost < self.best_cost {
                (self.best_cost, self.best) = (cost, order.clone());
            }
        }
    }

    /// The cost change and arrival time of going from node `at` (left at time `t`) to crowd `i`.
    fn step(&self, at: usize, t: f64, i: usize) -> Option<(f64, f64)> {
        let len = self.lengths.get(at, i + 1);
        let arrive = t + len / self.config.speed_m_s;
        (len.is_finite() && arrive <= self.crowds[i].window_end_s).then(|| (self.config.energy_per_m * len - self.crowds[i].weight - 1.0, arrive))
    }

    /// Depth-first from node `at` (left at time `t`, route cost `cost` so
    /// far, crowds `used`); false if the time budget ran out.
    fn dfs(&mut self, at: usize, t: f64, cost: f64, used: u64, path: &mut Vec<usize>) -> bool {
        self.nodes += 1;
        let spent = match self.config.clock {
            SearchClock::Wall => self.nodes.is_multiple_of(256) && Instant::now() > self.deadline,
            SearchClock::Work => self.nodes > self.config.work_budget_nodes,
        };
        if spent {
            self.out_of_time = true;
        }
        if self.out_of_time {
            return false;
        }
        if cost < self.best_cost - 1e-12 {
            (self.best_cost, self.best) = (cost, path.clone());
        }
        let n = self.crowds.len();
        // Energies are >= 0: nothing ahead can gain more than the open crowds still in their windows.
        let bound: f64 = (0..n).filter(|&i| used & (1 << i) == 0 && self.crowds[i].window_end_s >= t).map(|i| self.best_gain[i]).sum();
        if cost + bound >= self.best_cost - 1e-12 {
            return true;
        }
        let mut children: Vec<(usize, f64, f64)> = (0..n).filter(|&i| used & (1 << i) == 0).filter_map(|i| self.step(at, t, i).map(|(d, a)| (i, d, a))).collect();
        children.sort_by(|a, b| a.1.total_cmp(&b.1));
        for (i, delta, arrive) in children {
            let (c, leave, u) = (cost + delta, arrive + self.config.dwell_s, used | (1 << i));
            if self.dominated(u, i, c, leave) {
                continue;
            }
            path.push(i);
            let finished = self.dfs(i + 1, leave, c, u, path);
            path.pop();
            if !finished {
                return false;
            }
        }
        true
    }

    /// A partial route over the same crowds ending at the same one, no
    /// dearer and no later, was already searched: this one cannot do better.
    fn dominated(&mut self, used: u64, last: usize, cost: f64, t: f64) -> bool {
        let slot = if self.memo.is_empty() {
            let full = self.sparse_memo.len() >= MAX_SPARSE_MEMO;
            match self.sparse_memo.get_mut(&(used, last as u8)) {
                Some(slot) => slot,
                None if full => return false,
                None => self.sparse_memo.entry((used, last as u8)).or_insert((f64::INFINITY, f64::INFINITY)),
            }
        } else {
            &mut self.memo[used as usize * self.crowds.len() + last]
        };
        if slot.0 <= cost && slot.1 <= t {
            return true;
        }
        if cost <= slot.0 {
            *slot = (cost, t);
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_instance(seed: u64, n: usize) -> (RouteStart, Vec<Crowd>, LengthMatrix, RoutingConfig) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let crowds: Vec<Crowd> = (0..n).map(|i| Crowd { id: 100 + i as u64, position_world: [0.0, 0.0], weight: rng.gen_range(1.0..6.0), window_end_s: rng.gen_range(20.0..200.0) }).collect();
        // Random, asymmetric, not metric: the search must not rely on the triangle inequality.
        let raw: Vec<f64> = (0..(n + 1) * (n + 1)).map(|_| if rng.gen_bool(0.05) { f64::INFINITY } else { rng.gen_range(2.0..60.0) }).collect();
        let lengths = LengthMatrix::from_fn(n + 1, |a, b| raw[a * (n + 1) + b]);
        let config = RoutingConfig { energy_per_m: rng.gen_range(0.02..0.3), speed_m_s: 0.7, dwell_s: rng.gen_range(0.0..15.0), time_budget_s: 10.0, ..RoutingConfig::default() };
        (RouteStart { position_world: [0.0, 0.0], time_s: 5.0 }, crowds, lengths, config)
    }

    #[test]
    fn branch_and_bound_matches_exhaustive_search() {
        for n in 1..=8 {
            for seed in 0..40 {
                let (start, crowds, lengths, config) = random_instance(seed * 31 + n as u64, n);
                let route = plan_route(&start, &crowds, &lengths, &config).unwrap();
                let reference = exhaustive_route(&start, &crowds, &lengths, &config).unwrap();
                let want = reference.cost;
                assert!((evaluate_route(&start, &crowds, &lengths, &config, &reference.order).unwrap().0 - want).abs() < 1e-9);
                assert!(route.proven_optimal);
                assert!((route.cost - want).abs() < 1e-9, "n {n} seed {seed}: {} vs exhaustive {want}", route.cost);
                // The reported route is feasible, costs what it says and its windows hold.
                let (cost, arrivals) = evaluate_route(&start, &crowds, &lengths, &config, &route.order).unwrap();
                assert!((cost - route.cost).abs() < 1e-9);
                assert_eq!(arrivals, route.arrival_s);
                for (&i, &a) in route.order.iter().zip(&route.arrival_s) {
                    assert!(a <= crowds[i].window_end_s);
                }
                assert_eq!(route.crowd_ids, route.order.iter().map(|&i| crowds[i].id).collect::<Vec<_>>());
            }
        }
    }

    #[test]
    fn a_crowd_past_its_window_is_skipped_and_an_open_one_is_taken() {
        // Two crowds on a line: A at 10 m, B at 20 m; speed 1 m/s, start at t = 0.
        let pos = [0.0f64, 10.0, 20.0];
        let lengths = LengthMatrix::from_fn(3, |a, b| (pos[a] - pos[b]).abs());
        let config = RoutingConfig { energy_per_m: 0.1, speed_m_s: 1.0, dwell_s: 0.0, time_budget_s: 1.0, ..RoutingConfig::default() };
        let start = RouteStart { position_world: [0.0, 0.0], time_s: 0.0 };
        let mk = |id, w, end| Crowd { id, position_world: [0.0, 0.0], weight: w, window_end_s: end };
        // Both open: A then B, cost 0.1*10 - 2 + 0.1*10 - 2 = -2.
        let r = plan_route(&start, &[mk(1, 1.0, 100.0), mk(2, 1.0, 100.0)], &lengths, &config).unwrap();
        assert_eq!(r.order, vec![0, 1]);
        assert!((r.cost + 2.0).abs() < 1e-12);
        assert_eq!(r.arrival_s, vec![10.0, 20.0]);
        // B closes at 15 s: it cannot be reached in time, only A counts.
        let r = plan_route(&start, &[mk(1, 1.0, 100.0), mk(2, 5.0, 15.0)], &lengths, &config).unwrap();
        assert_eq!(r.crowd_ids, vec![1]);
        // A closes at 9 s, B heavy: straight to B (the energy through A's place is the same, A gives nothing).
        let r = plan_route(&start, &[mk(1, 1.0, 9.0), mk(2, 5.0, 100.0)], &lengths, &config).unwrap();
        assert_eq!(r.crowd_ids, vec![2]);
        assert!((r.cost - (2.0 - 6.0)).abs() < 1e-12);
        // Nothing worth the walk: the empty route, cost 0.
        let far = LengthMatrix::from_fn(2, |_, _| 500.0);
        let r = plan_route(&start, &[mk(1, 1.0, 1e9)], &far, &config).unwrap();
        assert!(r.order.is_empty() && r.cost == 0.0 && r.proven_optimal);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (start, crowds, lengths, config) = random_instance(1, 3);
        assert!(plan_route(&start, &crowds[..2], &lengths, &config).is_err());
        assert!(plan_route(&start, &crowds, &lengths, &RoutingConfig { speed_m_s: 0.0, ..config }).is_err());
        let neg = LengthMatrix::from_fn(4, |_, _| -1.0);
        assert!(plan_route(&start, &crowds, &neg, &config).is_err());
        let mut nan = crowds.clone();
        nan[1].weight = f64::NAN;
        assert!(plan_route(&start, &nan, &lengths, &config).unwrap_err().to_string().contains("crowd 101"));
    }

    #[test]
    fn ten_crowds_exact_within_ten_milliseconds_and_anytime_beyond() {
        let mut worst = Duration::ZERO;
        for seed in 0..20 {
            let (start, crowds, lengths, config) = random_instance(1000 + seed, 10);
            let t0 = Instant::now();
            let r = plan_route(&start, &crowds, &lengths, &config).unwrap();
            worst = worst.max(t0.elapsed());
            assert!(r.proven_optimal);
        }
        // The hardest kind: every crowd worth visiting, windows wide open (no pruning by either).
        let (start, mut crowds, lengths, mut config) = random_instance(99, 10);
        crowds.iter_mut().for_each(|c| (c.weight, c.window_end_s) = (5.0, 1e9));
        config.energy_per_m = 0.01;
        let t0 = Instant::now();
        let r = plan_route(&start, &crowds, &lengths, &config).unwrap();
        let hard = t0.elapsed();
        assert!(r.proven_optimal && r.order.len() >= 9, "{r:?}");
        worst = worst.max(hard);
        eprintln!("routing, 10 crowds: worst of 20 random instances and one all-worth-visiting {:.2} ms (that one {:.2} ms, {} nodes)", worst.as_secs_f64() * 1e3, hard.as_secs_f64() * 1e3, r.nodes_expanded);
        assert!(worst < Duration::from_millis(10), "{worst:?}");
        // The exhaustive reference on the hard instance agrees (and takes far longer).
        let t0 = Instant::now();
        let reference = exhaustive_route(&start, &crowds, &lengths, &config).unwrap();
        eprintln!("exhaustive, 10 crowds all worth visiting: {:.0} ms, {} routes", t0.elapsed().as_secs_f64() * 1e3, reference.nodes_expanded);
        assert!((reference.cost - r.cost).abs() < 1e-9, "{} vs {}", reference.cost, r.cost);
        // 24 crowds with a 5 ms budget: a valid route, at least as good as the greedy one, flagged as not proven.
        let (start, crowds, lengths, mut config) = random_instance(7, 24);
        config.time_budget_s = 0.005;
        let t0 = Instant::now();
        let r = plan_route(&start, &crowds, &lengths, &config).unwrap();
        assert!(t0.elapsed() < Duration::from_millis(50));
        let (cost, _) = evaluate_route(&start, &crowds, &lengths, &config, &r.order).unwrap();
        assert!((cost - r.cost).abs() < 1e-9 && r.cost <= 0.0);
        eprintln!("routing, 24 crowds, 5 ms budget: cost {:.3}, proven {}, {} nodes", r.cost, r.proven_optimal, r.nodes_expanded);
    }

    /// A budget in search nodes stops the search at the same route on any
    /// machine: 24 crowds (too many to prove in 5,000 nodes), twice, with a
    /// pause between standing in for load; not proven, no worse than greedy.
    #[test]
    fn a_work_budget_gives_the_same_route_whatever_the_load() {
        let (start, crowds, lengths, config) = random_instance(7, 24);
        let config = RoutingConfig { clock: SearchClock::Work, work_budget_nodes: 5_000, time_budget_s: 0.0, ..config };
        let a = plan_route(&start, &crowds, &lengths, &config).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let b = plan_route(&start, &crowds, &lengths, &config).unwrap();
        assert_eq!((&a.order, a.nodes_expanded, a.cost.to_bits()), (&b.order, b.nodes_expanded, b.cost.to_bits()));
        assert!(!a.proven_optimal && a.nodes_expanded <= 5_001, "{} nodes, proven {}", a.nodes_expanded, a.proven_optimal);
        let (cost, _) = evaluate_route(&start, &crowds, &lengths, &config, &a.order).unwrap();
        assert!((cost - a.cost).abs() < 1e-9 && a.cost <= 0.0);
    }

    /// Figures for the record: per crowd count, the worst of 20 random
    /// instances (branch and bound with a 10 ms budget; exhaustive up to 9).
    /// `cargo test -p sheepdog-planning -- --ignored --nocapture routing_figures`
    #[test]
    #[ignore]
    fn routing_figures() {
        for n in 2..=14 {
            let (mut worst, mut proven, mut worst_ex) = (0.0f64, 0, 0.0f64);
            for seed in 0..20 {
                let (start, crowds, lengths, mut config) = random_instance(5000 + seed, n);
                config.time_budget_s = 0.01;
                let t0 = Instant::now();
                let r = plan_route(&start, &crowds, &lengths, &config).unwrap();
                worst = worst.max(t0.elapsed().as_secs_f64() * 1e3);
                proven += r.proven_optimal as usize;
                if n <= 9 {
                    let t0 = Instant::now();
                    let e = exhaustive_route(&start, &crowds, &lengths, &config).unwrap();
                    worst_ex = worst_ex.max(t0.elapsed().as_secs_f64() * 1e3);
                    assert!(!r.proven_optimal || (e.cost - r.cost).abs() < 1e-9);
                }
            }
            // Windows wide open and every crowd worth the walk: the search's worst case.
            let (mut worst_open, mut proven_open, mut worst_ex_open) = (0.0f64, 0, 0.0f64);
            let mut times_open = Vec::new();
            for seed in 0..20 {
                let (start, mut crowds, lengths, mut config) = random_instance(9000 + seed, n);
                crowds.iter_mut().for_each(|c| c.window_end_s = 1e9);
                (config.time_budget_s, config.energy_per_m) = (0.01, 0.05);
                let t0 = Instant::now();
                let r = plan_route(&start, &crowds, &lengths, &config).unwrap();
                worst_open = worst_open.max(t0.elapsed().as_secs_f64() * 1e3);
                times_open.push(t0.elapsed().as_secs_f64() * 1e3);
                proven_open += r.proven_optimal as usize;
                if n <= 9 || (n == 10 && seed < 2) {
                    let t0 = Instant::now();
                    let e = exhaustive_route(&start, &crowds, &lengths, &config).unwrap();
                    worst_ex_open = worst_ex_open.max(t0.elapsed().as_secs_f64() * 1e3);
                    assert!((e.cost - r.cost).abs() < 1e-9, "n {n} seed {seed}");
                }
            }
            eprintln!("{n} crowds: random windows: branch and bound worst {worst:.3} ms, {proven}/20 proven optimal, exhaustive worst {worst_ex:.1} ms; open windows: median {:.3} ms, worst {worst_open:.3} ms, {proven_open}/20 proven, exhaustive worst {worst_ex_open:.1} ms", { times_open.sort_by(f64::total_cmp); times_open[10] });
        }
    }

    #[test]
    fn lengths_on_the_grid_follow_the_walls() {
        use crate::costmap::{CostMap, CostMapConfig};
        use sheepdog_localization::{Cell, OccupancyGrid};
        // 20 m x 10 m, a wall across x = 10 m with a door near the top.
        let mut g = OccupancyGrid::new(0.1, [0.0, 0.0], 200, 100, Cell::Free);
        for r in 0..85 {
            g.set(100, r, Cell::Occupied);
        }
        let cm = CostMap::from_grid(&g, &CostMapConfig::default());
        let crowds = [Crowd { id: 1, position_world: [15.05, 2.05], weight: 3.0, window_end_s: 1e9 }, Crowd { id: 2, position_world: [5.05, 2.05], weight: 3.0, window_end_s: 1e9 }];
        let m = LengthMatrix::on_grid(&cm, [2.05, 2.05], &crowds, 0.5).unwrap();
        assert!((m.get(0, 2) - 3.0).abs() < 1e-9);
        // Through the door: its lowest traversable point is at y ~ 8.92 m (8.5 m + the lethal band).
        let via_door = 7.95f64.hypot(6.87) + 5.05f64.hypot(6.87);
        assert!(m.get(0, 1) > via_door && m.get(0, 1) < via_door * 1.1, "{} vs {via_door}", m.get(0, 1));
        assert!((m.get(1, 2) - m.get(2, 1)).abs() < 1e-9);
        let config = RoutingConfig::default();
        let r = plan_route(&RouteStart { position_world: [2.05, 2.05], time_s: 0.0 }, &crowds, &m, &config).unwrap();
        assert_eq!(r.crowd_ids.first(), Some(&2), "the near crowd first");
    }

    #[test]
    fn grid_lengths_for_ten_crowds_on_the_campus_timed() {
        use crate::costmap::{grid_path_length, CostMap, CostMapConfig};
        let cm = CostMap::from_grid(&crate::test_maps::campus_like_grid(), &CostMapConfig::default());
        let spots = [[20.0, 10.0], [35.0, 40.0], [50.0, 35.0], [60.0, 45.0], [70.0, 30.0], [60.0, 60.0], [85.0, 10.0], [110.0, 40.0], [90.0, 70.0], [30.0, 70.0]];
        let crowds: Vec<Crowd> = spots.iter().enumerate().map(|(i, &p)| Crowd { id: i as u64, position_world: p, weight: 3.0, window_end_s: 1e9 }).collect();
        let t0 = Instant::now();
        let m = LengthMatrix::on_grid(&cm, [15.0, 10.0], &crowds, 0.5).unwrap();
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        eprintln!("grid length matrix, robot + 10 crowds on the 120 m x 80 m campus at 0.1 m: {ms:.0} ms");
        for (a, b) in [(0, 1), (0, 8), (3, 7), (10, 2)] {
            let pa = if a == 0 { [15.0, 10.0] } else { spots[a - 1] };
            let want = grid_path_length(&cm, pa, spots[b - 1], 0.5).unwrap();
            assert!((m.get(a, b) - want).abs() < 1e-6, "({a}, {b}): {} vs A* {want}", m.get(a, b));
        }
        // On a map three times coarser: close to the exact lengths, much faster.
        let coarse = cm.coarsened(3);
        let t0 = Instant::now();
        let mc = LengthMatrix::on_grid(&coarse, [15.0, 10.0], &crowds, 0.5).unwrap();
        let coarse_ms = t0.elapsed().as_secs_f64() * 1e3;
        let worst = (0..11).flat_map(|a| (0..11).map(move |b| (a, b))).filter(|&(a, b)| a != b).map(|(a, b)| (mc.get(a, b) - m.get(a, b)).abs() / m.get(a, b)).fold(0.0, f64::max);
        eprintln!("the same at 0.3 m cells: {coarse_ms:.0} ms, worst relative difference {:.1} %", worst * 100.0);
        assert!(worst < 0.05, "{worst}");
    }
}
