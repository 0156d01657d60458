//! The mission's state machine: patrol -> route -> approach -> cue ->
//! wait for dispersal (bounded) -> patrol, guarded by the localisation's
//! health (an unhealthy pose: hold, wait for it to come back, resume) and
//! the safety layer (its stops are counted, the watchdogs wait).
//!
//! - patrol: along the patrol graph of the robot's own map; at each node
//!   `choose_next` picks the direction by the heat map (crowds expected)
//!   and how long ago each node was visited; the heat is learned online (person-minutes of standing crowds)
//!   from the crowds the perception detects;
//! - route: over the detected crowds (position predicted forward by the
//!   members' measured velocities, a time window, a weight by size), the
//!   depth-first branch and bound with grid path lengths; re-planned when a
//!   crowd appears, moves or disperses;
//! - approach: to a stand-off point short of the crowd, slower;
//! - cue: standing within the cue range until the voice policy cues it;
//! - wait: for the crowd to disperse, at most `dispersal_wait_s`.
//!
//! Every state change and decision is logged (tracing) and kept in the
//! [`MissionRecord`] for the report.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use sheepdog_planning::{choose_next, plan_route, CostMap, HeatMap, LengthMatrix, PatrolGraph, PatrolGraphConfig, PatrolWeights, RouteStart, RoutingConfig};

use crate::stages::{CrowdView, Directive, Mission, PoseEstimate};
use crate::voice::CueRecord;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CrowdMissionConfig {
    pub patrol_speed_mps: f64,
    pub approach_speed_mps: f64,
    /// A patrol node is reached within this, metres.
    pub node_reach_m: f64,
    /// Passing this close to a node counts as a visit, metres.
    pub visit_radius_m: f64,
    /// Crowds that have stood together this long are routed to, seconds.
    pub min_crowd_age_s: f64,
    /// ... and only once they stand: the median of the members' measured
    /// speeds below `standing_speed_mps` for `min_standing_s` on end (a
    /// group walking side by side is no crowd to go to).
    pub standing_speed_mps: f64,
    pub min_standing_s: f64,
    /// A crowd on the route stays on it through moving spells this long
    /// (the measured speeds of members 8-10 m away, half occluded, are
    /// noisy: a route dropped on one such spell sends the patrol away from
    /// a crowd that stood on), seconds. Off (0) by default: on the tuning
    /// seeds 11-13 (600 s, campus-localised) a 6 s grace reached 17 of 52
    /// long-standing crowds, none 21 of 50 (the robot held on to groups
    /// that had left).
    pub route_grace_s: f64,
    /// Route becomes approach within this of the crowd's nearest member, metres.
    pub approach_range_m: f64,
    /// The approach ends (and the robot waits for the cue) this close to
    /// the nearest member, metres: well inside the 5 m cue range, so that
    /// the robot stands within reach of the crowd's centre, not at its rim.
    pub cue_stand_m: f64,
    /// The stand-off point lies this far out from the crowd's edge, metres.
    pub standoff_m: f64,
    /// Waiting in range for the voice policy's cue at most this long, seconds.
    pub cue_wait_s: f64,
    /// Waiting for a cued crowd to disperse at most this long, seconds.
    pub dispersal_wait_s: f64,
    /// A crowd not seen for this long while the robot is near its place is gone, seconds.
    pub gone_after_s: f64,
    /// ... near: within this of it, metres.
    pub gone_check_range_m: f64,
    /// A crowd not seen for this long is forgotten wherever the robot is, seconds.
    pub forget_after_s: f64,
    /// A crowd is expected to stand this long after it was last seen (its time window), seconds.
    pub window_s: f64,
    /// A crowd whose centroid moved further than this is routed anew, metres.
    pub moved_m: f64,
    /// A new crowd this close to one dealt with (cued, given up) within
    /// `same_crowd_s` is the same crowd again (seen under a new ID), metres.
    pub same_crowd_m: f64,
    pub same_crowd_s: f64,
    /// A new crowd ID within `same_crowd_m` of a known crowd last seen at
    /// most this long ago is that crowd under a new ID, seconds.
    pub reid_within_s: f64,
    /// No progress of half a metre towards the target for this long: give it up, seconds.
    pub stuck_s: f64,
    /// Members' motion is extrapolated at most this far ahead, seconds.
    pub max_predict_s: f64,
    pub routing: RoutingConfig,
    pub patrol: PatrolWeights,
    /// The heat map's half-life and its prior per node.
    pub heat_half_life_s: f64,
    pub heat_prior: f64,
    /// Junction coverage is counted per window of this length, seconds.
    pub coverage_window_s: f64,
}

impl Default for CrowdMissionConfig {
    fn default() -> Self {
        Self {
            // The safety layer's and the follower's cap: crowds stand 1-4 minutes, the hot spots are 40-60 m apart
            // (`sim` sets the scenario's patrol speed instead, 0.6 m/s on the campus).
            patrol_speed_mps: 0.8,
            approach_speed_mps: 0.6,
            node_reach_m: 1.5,
            visit_radius_m: 3.0,
            min_crowd_age_s: 3.0,
            standing_speed_mps: crate::voice::STANDING_SPEED_MPS,
            min_standing_s: 3.0,
            route_grace_s: 0.0,
            approach_range_m: 9.0,
            cue_stand_m: 2.5,
            standoff_m: 1.5,
            cue_wait_s: 8.0,
            // Time for the voice policy's hold-off to repeat the cue twice (a group that declined may give in to a later one).
            dispersal_wait_s: 32.0,
            gone_after_s: 3.0,
            gone_check_range_m: 6.0,
            forget_after_s: 180.0,
            window_s: 240.0,
            moved_m: 2.0,
            same_crowd_m: 3.0,
            // Only a re-identification: a new group at the same hot spot a minute later is a crowd to go to.
            same_crowd_s: 15.0,
            reid_within_s: 5.0,
            stuck_s: 45.0,
            max_predict_s: 10.0,
            routing: RoutingConfig { speed_m_s: 0.7, dwell_s: 20.0, time_budget_s: 0.01, ..RoutingConfig::default() },
            patrol: PatrolWeights::default(),
            heat_half_life_s: 3600.0,
            heat_prior: 0.5,
            coverage_window_s: 900.0,
        }
    }
}

/// The states; `Cue` and `Wait` count as `cue` in the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Patrol { to_node: usize, from_node: Option<usize> },
    Route { crowd: u64 },
    Approach { crowd: u64 },
    Cue { crowd: u64 },
    Wait { crowd: u64 },
    /// The pose is not healthy: hold until it is.
    Lost,
}

impl State {
    pub fn name(&self) -> &'static str {
        match self {
            State::Patrol { .. } => "patrol",
            State::Route { .. } => "route",
            State::Approach { .. } => "approach",
            State::Cue { .. } => "cue",
            State::Wait { .. } => "wait",
            State::Lost => "lost",
        }
    }

    fn crowd(&self) -> Option<u64> {
        match *self {
            State::Route { crowd } | State::Approach { crowd } | State::Cue { crowd } | State::Wait { crowd } => Some(crowd),
            _ => None,
        }
    }
}

/// Seconds spent per state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StateSeconds {
    pub patrol: f64,
    pub route: f64,
    pub approach: f64,
    /// In range waiting for the cue, and waiting for the crowd to disperse.
    pub cue: f64,
    pub lost: f64,
    /// Of all the above, how long the safety layer held the robot stopped.
    pub safety_stopped: f64,
}

/// One decision, as logged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    pub t_s: f64,
    /// The state after the decision.
    pub state: String,
    pub what: String,
    /// Where it concerns a crowd or a node: its position, world frame.
    pub at_world: Option<[f64; 2]>,
}

/// A cue as the mission saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionCue {
    pub t_s: f64,
    pub crowd_id: u64,
    pub size: usize,
    pub distance_m: f64,
    pub robot_world: [f64; 2],
    pub crowd_world: Option<[f64; 2]>,
}

/// A crowd the perception detected, as the mission kept it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectedCrowd {
    pub id: u64,
    pub first_seen_s: f64,
    pub last_seen_s: f64,
    pub position_world: [f64; 2],
    pub size: usize,
    /// When the robot stood in cue range of it (the approach ended or the cue came first).
    pub reached_s: Option<f64>,
    pub cued_s: Option<f64>,
    /// Seen gone (or below two people) after the cue.
    pub dispersed_s: Option<f64>,
    /// When the mission first set out for it (route or approach).
    #[serde(default)]
    pub routed_s: Option<f64>,
}

/// The mission's account of its run, for the report and the picture.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionRecord {
    pub state_seconds: StateSeconds,
    pub decisions: Vec<Decision>,
    pub cues: Vec<MissionCue>,
    pub crowds: Vec<DetectedCrowd>,
    /// Per patrol-graph node, the times of its visits.
    pub node_visits_s: Vec<Vec<f64>>,
    pub junctions: Vec<usize>,
    /// The route in force at the end (or the last one), world points.
    pub last_route_world: Vec<[f64; 2]>,
    pub routes_planned: u64,
    pub duration_s: f64,
    /// Localisation lost and regained.
    pub relocalisations: u64,
    /// The patrol graph and the heat map at the end.
    pub graph: Option<PatrolGraph>,
    pub heat: Option<HeatMap>,
}

/// What the mission remembers of a crowd.
#[derive(Debug, Clone)]
struct Known {
    id: u64,
    centroid: [f64; 2],
    velocity: [f64; 2],
    members: Vec<[f64; 2]>,
    radius_m: f64,
    size: usize,
    first_seen_s: f64,
    last_seen_s: f64,
    /// The centroid when the route was last planned.
    routed_at: Option<[f64; 2]>,
    /// Reached and cued, given up, or merged into a cued crowd: not routed to again.
    done: bool,
    /// Cued (maybe in passing, from afar): still routed to until reached.
    cued: bool,
    /// Since when its members' median speed is below the standing speed.
    standing_since_s: Option<f64>,
    last_standing_s: f64,
    record: usize,
}

impl Known {
    fn nearest_member_m(&self, p: [f64; 2]) -> f64 {
        self.members.iter().map(|m| (m[0] - p[0]).hypot(m[1] - p[1])).fold(f64::INFINITY, f64::min).min((self.centroid[0] - p[0]).hypot(self.centroid[1] - p[1]))
    }
}

/// The patrol graph and the map behind the patrol and the routing.
pub struct MissionMap {
    pub graph: PatrolGraph,
    /// A coarse cost map for routing's path lengths.
    pub routing_costmap: CostMap,
}

impl MissionMap {
    /// From the planning cost map of the robot's own grid; no two nodes
    /// closer than twice the reach radius, so that reaching one never
    /// reaches the next as well.
    pub fn new(costmap: &CostMap, config: &CrowdMissionConfig) -> Self {
        let defaults = PatrolGraphConfig::default();
        let graph = PatrolGraph::from_costmap(costmap, &PatrolGraphConfig { min_node_spacing_m: defaults.min_node_spacing_m.max(2.0 * config.node_reach_m), ..defaults });
        Self { graph, routing_costmap: costmap.coarsened(4) }
    }
}

pub struct CrowdMission {
    config: CrowdMissionConfig,
    map: MissionMap,
    heat: HeatMap,
    state: State,
    /// The state to resume after a loss of localisation.
    resume: Option<State>,
    known: BTreeMap<u64, Known>,
    /// Where and when crowds were dealt with.
    dealt_with: Vec<([f64; 2], f64)>,
    route: Vec<u64>,
    replan: bool,
    /// The crowds routable at the last decision.
    routable_ids: Vec<u64>,
    visit_times_s: Vec<f64>,
    inside_visit: Vec<bool>,
    state_since_s: f64,
    last_now_s: Option<f64>,
    robot: [f64; 2],
    safety_stopped: bool,
    /// Best distance to the current target and when it was achieved.
    progress: (f64, f64),
    /// The stand-off point chosen for a crowd: (crowd, its centroid then, the point).
    standoff_cache: Option<(u64, [f64; 2], [f64; 2])>,
    record: MissionRecord,
}

impl CrowdMission {
    pub fn new(map: MissionMap, heat: HeatMap, config: CrowdMissionConfig) -> Self {
        let n = map.graph.nodes.len();
        let junctions = (0..n).filter(|&i| map.graph.nodes[i].kind == sheepdog_planning::NodeKind::Junction).collect();
        Self {
            config,
            map,
            heat,
            state: State::Lost,
            resume: None,
            known: BTreeMap::new(),
            dealt_with: Vec::new(),
            route: Vec::new(),
            replan: false,
            routable_ids: Vec::new(),
            visit_times_s: vec![f64::NEG_INFINITY; n],
            inside_visit: vec![false; n],
            state_since_s: 0.0,
            last_now_s: None,
            robot: [0.0; 2],
            safety_stopped: false,
            progress: (f64::INFINITY, 0.0),
            standoff_cache: None,
            record: MissionRecord { node_visits_s: vec![Vec::new(); n], junctions, ..Default::default() },
        }
    }

    /// A fresh heat map for the graph (the prior everywhere).
    pub fn fresh_heat(graph: &PatrolGraph, config: &CrowdMissionConfig) -> Result<HeatMap, sheepdog_planning::PlanningError> {
        HeatMap::for_graph(graph, vec![config.heat_prior; graph.nodes.len()], config.heat_half_life_s, 0.0)
    }

    pub fn graph(&self) -> &PatrolGraph {
        &self.map.graph
    }

    pub fn heat(&self) -> &HeatMap {
        &self.heat
    }

    pub fn current(&self) -> State {
        self.state
    }

    fn log(&mut self, now: f64, what: String, at_world: Option<[f64; 2]>) {
        tracing::info!(t_s = now, state = self.state.name(), "mission: {what}");
        self.record.decisions.push(Decision { t_s: now, state: self.state.name().into(), what, at_world });
    }

    fn enter(&mut self, state: State, now: f64, why: String, at: Option<[f64; 2]>) {
        self.state = state;
        self.state_since_s = now;
        self.progress = (f64::INFINITY, now);
        self.log(now, why, at);
    }

    fn account(&mut self, now: f64) {
        let dt = self.last_now_s.map_or(0.0, |t| (now - t).max(0.0));
        self.last_now_s = Some(now);
        self.record.duration_s += dt;
        let s = &mut self.record.state_seconds;
        match self.state {
            State::Patrol { .. } => s.patrol += dt,
            State::Route { .. } => s.route += dt,
            State::Approach { .. } => s.approach += dt,
            State::Cue { .. } | State::Wait { .. } => s.cue += dt,
            State::Lost => s.lost += dt,
        }
        if self.safety_stopped {
            s.safety_stopped += dt;
        }
    }

    fn note_visits(&mut self, now: f64) {
        for (i, n) in self.map.graph.nodes.iter().enumerate() {
            let inside = (n.position_world[0] - self.robot[0]).hypot(n.position_world[1] - self.robot[1]) <= self.config.visit_radius_m;
            if inside {
                self.visit_times_s[i] = now;
                if !self.inside_visit[i] {
                    self.record.node_visits_s[i].push(now);
                }
            }
            self.inside_visit[i] = inside;
        }
    }

    /// Whether the target is being approached; false once the robot made no
    /// half-metre of progress for `stuck_s`.
    fn making_progress(&mut self, distance_m: f64, now: f64) -> bool {
        if distance_m < self.progress.0 - 0.5 || self.progress.0.is_infinite() {
            self.progress = (distance_m, now);
        }
        now - self.progress.1 < self.config.stuck_s
    }

    fn start_patrol(&mut self, now: f64, why: &str) {
        let at = self.map.graph.nearest_node(self.robot);
        let to = match at {
            Some(a) if (self.map.graph.nodes[a].position_world[0] - self.robot[0]).hypot(self.map.graph.nodes[a].position_world[1] - self.robot[1]) > self.config.node_reach_m => Some(a),
            Some(a) => choose_next(&self.map.graph, &self.heat, a, None, &self.visit_times_s, now, &self.config.patrol),
            None => None,
        };
        match to {
            Some(to) => {
                let p = self.map.graph.nodes[to].position_world;
                self.enter(State::Patrol { to_node: to, from_node: at.filter(|&a| a != to) }, now, format!("{why}: patrol to node {to}"), Some(p));
            }
            None => {
                self.enter(State::Lost, now, format!("{why}: no patrol graph to walk"), None);
            }
        }
    }

    fn patrol(&mut self, to: usize, from: Option<usize>, now: f64) -> Directive {
        let Some(node) = self.map.graph.nodes.get(to) else {
            self.start_patrol(now, "patrol node out of range");
            return Directive::Hold;
        };
        let p = node.position_world;
        let d = (p[0] - self.robot[0]).hypot(p[1] - self.robot[1]);
        if d <= self.config.node_reach_m || !self.making_progress(d, now) {
            let why = if d <= self.config.node_reach_m { "reached" } else { "no progress towards" };
            let next = choose_next(&self.map.graph, &self.heat, to, from, &self.visit_times_s, now, &self.config.patrol).unwrap_or(to);
            let q = self.map.graph.nodes[next].position_world;
            self.enter(State::Patrol { to_node: next, from_node: Some(to) }, now, format!("{why} node {to}: next node {next} (heat {:.2})", self.heat.expected(next, now)), Some(q));
            return Directive::GoTo { target_world: q, speed_mps: self.config.patrol_speed_mps };
        }
        Directive::GoTo { target_world: p, speed_mps: self.config.patrol_speed_mps }
    }

    /// Where to stand to cue a crowd: on the line from its centroid to the
    /// robot, `standoff_m` out from its edge. Kept while the crowd stays
    /// put (the line turns as the robot walks round obstacles, and every
    /// new target is a new global plan).
    fn standoff(&mut self, k: &Known) -> [f64; 2] {
        if let Some((id, centroid, at)) = self.standoff_cache {
            if id == k.id && (centroid[0] - k.centroid[0]).hypot(centroid[1] - k.centroid[1]) < self.config.moved_m / 2.0 {
                return at;
            }
        }
        let (dx, dy) = (self.robot[0] - k.centroid[0], self.robot[1] - k.centroid[1]);
        let d = dx.hypot(dy).max(1e-6);
        let r = (k.radius_m + self.config.standoff_m).min(d);
        let at = [k.centroid[0] + dx / d * r, k.centroid[1] + dy / d * r];
        self.standoff_cache = Some((k.id, k.centroid, at));
        at
    }

    /// The routable crowds: detected, together long enough, standing (or
    /// on the route and standing until moments ago), not done.
    fn routable(&self) -> Vec<&Known> {
        let now = self.last_now_s.unwrap_or(0.0);
        self.known.values().filter(|k| !k.done && k.last_seen_s - k.first_seen_s >= self.config.min_crowd_age_s && (self.stands(k, now) || self.keeps_route(k, now))).collect()
    }

    /// Whether a crowd on the route keeps its place through a moving spell.
    fn keeps_route(&self, k: &Known, now: f64) -> bool {
        (self.state.crowd() == Some(k.id) || self.route.contains(&k.id)) && now - k.last_standing_s <= self.config.route_grace_s
    }

    /// Whether the crowd has stood `min_standing_s` on end.
    fn stands(&self, k: &Known, now: f64) -> bool {
        k.standing_since_s.is_some_and(|t| now - t >= self.config.min_standing_s)
    }

    fn plan(&mut self, now: f64) {
        self.replan = false;
        let cands: Vec<Known> = self.routable().into_iter().cloned().collect();
        if cands.is_empty() {
            self.route.clear();
            return;
        }
        let speed = self.config.routing.speed_m_s;
        let crowds: Vec<sheepdog_planning::Crowd> = cands
            .iter()
            .map(|k| {
                let eta = ((k.centroid[0] - self.robot[0]).hypot(k.centroid[1] - self.robot[1]) / speed).min(self.config.max_predict_s);
                sheepdog_planning::Crowd { id: k.id, position_world: [k.centroid[0] + k.velocity[0] * eta, k.centroid[1] + k.velocity[1] * eta], weight: k.size as f64, window_end_s: k.last_seen_s + self.config.window_s }
            })
            .collect();
        let start = RouteStart { position_world: self.robot, time_s: now };
        let lengths = match LengthMatrix::on_grid(&self.map.routing_costmap, self.robot, &crowds, 2.0) {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!("routing: {e}; straight-line lengths instead");
                LengthMatrix::from_fn(crowds.len() + 1, |a, b| {
                    let p = |i: usize| if i == 0 { self.robot } else { crowds[i - 1].position_world };
                    (p(a)[0] - p(b)[0]).hypot(p(a)[1] - p(b)[1])
                })
            }
        };
        match plan_route(&start, &crowds, &lengths, &self.config.routing) {
            Ok(r) => {
                self.record.routes_planned += 1;
                self.route = r.crowd_ids.clone();
                self.record.last_route_world = std::iter::once(self.robot).chain(r.order.iter().map(|&i| crowds[i].position_world)).collect();
                for k in self.known.values_mut() {
                    k.routed_at = Some(k.centroid);
                }
                let what = format!("route over {} crowds: {:?} (cost {:.2}, {})", crowds.len(), r.crowd_ids, r.cost, if r.proven_optimal { "exact" } else { "anytime" });
                self.log(now, what, None);
            }
            Err(e) => tracing::warn!("routing: {e}"),
        }
    }

    /// The next crowd of the route, or the patrol.
    fn next_target(&mut self, now: f64, why: &str) {
        self.route.retain(|id| self.known.get(id).is_some_and(|k| !k.done));
        match self.route.first().copied() {
            Some(c) => {
                let at = self.known.get(&c).map(|k| k.centroid);
                if let Some(r) = self.known.get(&c).and_then(|k| self.record.crowds.get_mut(k.record)) {
                    r.routed_s.get_or_insert(now);
                }
                self.enter(State::Route { crowd: c }, now, format!("{why}: route to crowd {c}"), at);
            }
            None => self.start_patrol(now, why),
        }
    }

    fn finish_crowd(&mut self, crowd: u64, now: f64, why: &str) {
        if let Some(k) = self.known.get_mut(&crowd) {
            k.done = true;
            self.dealt_with.push((k.centroid, now));
        }
        self.next_target(now, why);
    }

    fn towards_crowd(&mut self, crowd: u64, approach: bool, now: f64) -> Directive {
        let Some(k) = self.known.get(&crowd).cloned() else {
            self.next_target(now, &format!("crowd {crowd} gone before it was reached"));
            return Directive::Hold;
        };
        if k.size == 0 {
            self.finish_crowd(crowd, now, &format!("crowd {crowd} gone before it was reached"));
            return Directive::Hold;
        }
        let d = k.nearest_member_m(self.robot);
        if d <= self.config.cue_stand_m {
            if let Some(r) = self.record.crowds.get_mut(k.record) {
                r.reached_s.get_or_insert(now);
            }
            if k.cued {
                self.enter(State::Wait { crowd }, now, format!("reached crowd {crowd} ({d:.1} m), cued already: waiting for it to disperse"), Some(k.centroid));
            } else {
                self.enter(State::Cue { crowd }, now, format!("in cue range of crowd {crowd} ({d:.1} m)"), Some(k.centroid));
            }
            return Directive::Hold;
        }
        if !self.making_progress(d, now) {
            self.finish_crowd(crowd, now, &format!("no progress towards crowd {crowd}: given up"));
            return Directive::Hold;
        }
        if !approach && d <= self.config.approach_range_m {
            self.enter(State::Approach { crowd }, now, format!("approach crowd {crowd} ({d:.1} m)"), Some(k.centroid));
        }
        let speed = if approach || d <= self.config.approach_range_m { self.config.approach_speed_mps } else { self.config.patrol_speed_mps };
        Directive::GoTo { target_world: self.standoff(&k), speed_mps: speed }
    }

    fn cue_or_wait(&mut self, crowd: u64, waiting: bool, now: f64) -> Directive {
        let present = self.known.get(&crowd).filter(|k| k.size >= 2).map(|k| k.centroid);
        if waiting {
            match present {
                None => {
                    if let Some(r) = self.known.get(&crowd).and_then(|k| self.record.crowds.get_mut(k.record)) {
                        r.dispersed_s.get_or_insert(now);
                    }
                    self.finish_crowd(crowd, now, &format!("crowd {crowd} dispersed after the cue"));
                }
                Some(_) if now - self.state_since_s > self.config.dispersal_wait_s => self.finish_crowd(crowd, now, &format!("crowd {crowd} still standing after {:.0} s", self.config.dispersal_wait_s)),
                Some(_) => {}
            }
        } else if present.is_none() {
            self.finish_crowd(crowd, now, &format!("crowd {crowd} gone before the cue"));
        } else if now - self.state_since_s > self.config.cue_wait_s {
            self.finish_crowd(crowd, now, &format!("no cue for crowd {crowd} within {:.0} s: given up", self.config.cue_wait_s));
        }
        Directive::Hold
    }

    /// Whether these members stand now (median measured speed below the standing speed).
    fn standing_now(&self, members: &[u64], velocities_world: &[(u64, [f64; 2])]) -> bool {
        crate::voice::median_member_speed(members, velocities_world).is_some_and(|s| s < self.config.standing_speed_mps)
    }

    /// A new crowd ID where a known crowd, out of view this cycle, was seen
    /// moments ago is that crowd re-identified (the social graph's IDs
    /// flicker as members are occluded): it takes the known one's history
    /// (first sighting, standing clock, cue, record) and its place in the
    /// state and the route.
    fn take_over(&mut self, id: u64, centroid: [f64; 2], view: &CrowdView<'_>, now: f64) {
        if self.known.contains_key(&id) {
            return;
        }
        let in_view = |k: &Known| view.crowds.iter().any(|c| c.id == k.id);
        let Some(old) = self
            .known
            .values()
            .filter(|k| !in_view(k) && now - k.last_seen_s <= self.config.reid_within_s && (k.centroid[0] - centroid[0]).hypot(k.centroid[1] - centroid[1]) < self.config.same_crowd_m)
            .min_by(|a, b| (a.centroid[0] - centroid[0]).hypot(a.centroid[1] - centroid[1]).total_cmp(&(b.centroid[0] - centroid[0]).hypot(b.centroid[1] - centroid[1])))
            .map(|k| k.id)
        else {
            return;
        };
        let Some(mut k) = self.known.remove(&old) else { return };
        k.id = id;
        self.known.insert(id, k);
        for r in self.route.iter_mut().filter(|r| **r == old) {
            *r = id;
        }
        self.state = match self.state {
            State::Route { crowd } if crowd == old => State::Route { crowd: id },
            State::Approach { crowd } if crowd == old => State::Approach { crowd: id },
            State::Cue { crowd } if crowd == old => State::Cue { crowd: id },
            State::Wait { crowd } if crowd == old => State::Wait { crowd: id },
            s => s,
        };
        if let Some((c, ..)) = self.standoff_cache.as_mut().filter(|(c, ..)| *c == old) {
            *c = id;
        }
        tracing::debug!(old, new = id, "mission: crowd re-identified");
    }

    /// Takes in one cycle's crowds.
    fn absorb(&mut self, view: &CrowdView<'_>) {
        let now = view.now_s;
        let vel: BTreeMap<u64, [f64; 2]> = view.velocities_world.iter().copied().collect();
        let pos: BTreeMap<u64, [f64; 2]> = view.people.iter().map(|p| (p.id, [p.position_world.x, p.position_world.y])).collect();
        for c in view.crowds {
            let members: Vec<[f64; 2]> = c.members.iter().filter_map(|m| pos.get(m).copied()).collect();
            let v = c.members.iter().filter_map(|m| vel.get(m)).fold([0.0, 0.0], |a, v| [a[0] + v[0], a[1] + v[1]]);
            let n = c.members.len().max(1) as f64;
            let centroid = [c.centroid_world.x, c.centroid_world.y];
            let standing = self.standing_now(&c.members, view.velocities_world);
            self.take_over(c.id, centroid, view, now);
            if let Some(k) = self.known.get_mut(&c.id) {
                // The heat learns standing crowding only (person-minutes of
                // crowds that stood `min_standing_s`): groups walking a path
                // side by side are not where crowds gather.
                let was_standing = k.standing_since_s.is_some_and(|t| k.last_seen_s - t >= self.config.min_standing_s);
                let dt = (now - k.last_seen_s).clamp(0.0, 1.0);
                if standing {
                    k.standing_since_s = k.standing_since_s.or(Some(now));
                    k.last_standing_s = now;
                } else if now - k.last_standing_s > crate::voice::STANDING_GRACE_S {
                    k.standing_since_s = None;
                }
                if was_standing && standing && dt > 0.0 {
                    self.heat.observe(&self.map.graph, centroid, c.members.len() as f64 * dt / 60.0, now);
                }
                (k.centroid, k.velocity, k.members, k.radius_m, k.size, k.last_seen_s) = (centroid, [v[0] / n, v[1] / n], members, c.radius_m, c.members.len(), now);
                if let Some(r) = self.record.crowds.get_mut(k.record) {
                    (r.position_world, r.size, r.last_seen_s) = (centroid, r.size.max(c.members.len()), now);
                }
                if !k.done && k.routed_at.is_some_and(|a| (a[0] - centroid[0]).hypot(a[1] - centroid[1]) > self.config.moved_m) {
                    self.replan = true;
                }
                continue;
            }
            if c.age_s < self.config.min_crowd_age_s {
                continue;
            }
            // A crowd already dealt with, seen again under a new ID, stays dealt with.
            let (near, recent) = (self.config.same_crowd_m, self.config.same_crowd_s);
            self.dealt_with.retain(|(_, t)| now - t <= recent);
            // (Seen lately: a crowd cued there minutes ago, still remembered, is not this one.)
            let again = self.known.values().any(|k| k.done && now - k.last_seen_s <= recent && (k.centroid[0] - centroid[0]).hypot(k.centroid[1] - centroid[1]) < near)
                || self.dealt_with.iter().any(|(p, _)| (p[0] - centroid[0]).hypot(p[1] - centroid[1]) < near);
            let record = self.record.crowds.len();
            self.record.crowds.push(DetectedCrowd { id: c.id, first_seen_s: now - c.age_s, last_seen_s: now, position_world: centroid, size: c.members.len(), reached_s: None, cued_s: None, dispersed_s: None, routed_s: None });
            let standing_since_s = self.standing_now(&c.members, view.velocities_world).then_some(now);
            self.known.insert(c.id, Known { id: c.id, centroid, velocity: [v[0] / n, v[1] / n], members, radius_m: c.radius_m, size: c.members.len(), first_seen_s: now - c.age_s, last_seen_s: now, routed_at: None, done: again, cued: false, standing_since_s, last_standing_s: if standing_since_s.is_some() { now } else { f64::NEG_INFINITY }, record });
            self.replan |= !again;
            let what = format!("crowd {} detected: {} people at ({:.1}, {:.1}) m{}", c.id, c.members.len(), centroid[0], centroid[1], if again { ", the one already cued" } else { "" });
            self.log(now, what, Some(centroid));
        }
        self.forget(view, now);
    }

    /// Crowds not in view where the robot can see their place, or not seen for long, are gone.
    fn forget(&mut self, view: &CrowdView<'_>, now: f64) {
        let in_view: Vec<u64> = view.crowds.iter().map(|c| c.id).collect();
        let (robot, cfg) = (self.robot, self.config);
        let gone: Vec<u64> = self
            .known
            .values()
            .filter(|k| !in_view.contains(&k.id))
            .filter(|k| (now - k.last_seen_s > cfg.gone_after_s && (k.centroid[0] - robot[0]).hypot(k.centroid[1] - robot[1]) < cfg.gone_check_range_m) || now - k.last_seen_s > cfg.forget_after_s)
            .map(|k| k.id)
            .collect();
        for id in gone {
            if let Some(k) = self.known.get_mut(&id) {
                // Keep what is being waited on until its state handles it (as gone: size 0).
                if self.state.crowd() == Some(id) {
                    k.size = 0;
                    continue;
                }
            }
            if let Some(k) = self.known.remove(&id) {
                if !k.done {
                    self.replan = true;
                }
                tracing::debug!(crowd = id, "mission: crowd gone");
            }
        }
    }
}

impl Mission for CrowdMission {
    fn decide(&mut self, pose: &PoseEstimate, now: f64) -> Directive {
        self.account(now);
        let p = pose.pose_world_from_robot;
        self.robot = [p.x, p.y];
        if !pose.healthy {
            if self.state != State::Lost {
                self.resume = Some(self.state);
                self.enter(State::Lost, now, "localisation unhealthy: holding until it recovers".into(), Some(self.robot));
            }
            return Directive::Hold;
        }
        if self.state == State::Lost {
            self.record.relocalisations += u64::from(self.resume.is_some());
            match self.resume.take() {
                Some(s) => self.enter(s, now, "localisation healthy: resuming".into(), Some(self.robot)),
                None => self.start_patrol(now, "start"),
            }
        }
        self.note_visits(now);
        // A crowd that has just stood long enough (or walked off) changes the route.
        let routable: Vec<u64> = self.routable().iter().map(|k| k.id).collect();
        if routable != self.routable_ids {
            self.replan |= routable.iter().any(|id| !self.routable_ids.contains(id)) || self.route.iter().any(|id| !routable.contains(id));
            self.routable_ids = routable;
        }
        if self.replan && matches!(self.state, State::Patrol { .. } | State::Route { .. } | State::Approach { .. }) {
            self.plan(now);
            match (self.state, self.route.first().copied()) {
                (State::Patrol { .. }, Some(_)) => self.next_target(now, "crowds to visit"),
                (State::Route { crowd } | State::Approach { crowd }, first) if first != Some(crowd) => self.next_target(now, "route changed"),
                _ => {}
            }
        }
        match self.state {
            State::Patrol { to_node, from_node } => self.patrol(to_node, from_node, now),
            State::Route { crowd } => self.towards_crowd(crowd, false, now),
            State::Approach { crowd } => self.towards_crowd(crowd, true, now),
            State::Cue { crowd } => self.cue_or_wait(crowd, false, now),
            State::Wait { crowd } => self.cue_or_wait(crowd, true, now),
            State::Lost => Directive::Hold,
        }
    }

    fn state(&self) -> String {
        match self.state {
            State::Patrol { to_node, .. } => format!("patrol: to node {to_node} of {}", self.map.graph.nodes.len()),
            s => match s.crowd() {
                Some(c) => format!("{}: crowd {c}", s.name()),
                None => s.name().into(),
            },
        }
    }

    fn perceive(&mut self, view: &CrowdView<'_>) {
        self.absorb(view);
    }

    fn on_cue(&mut self, cue: &CueRecord, robot_world: [f64; 2]) {
        let crowd_world = self.known.get(&cue.crowd_id).map(|k| k.centroid);
        self.record.cues.push(MissionCue { t_s: cue.t_s, crowd_id: cue.crowd_id, size: cue.size, distance_m: cue.distance_m, robot_world, crowd_world });
        if let Some(k) = self.known.get_mut(&cue.crowd_id) {
            // Cued, but reached only where the robot stands close: a cue in
            // passing from the cue range's rim leaves the crowd on the route.
            k.cued = true;
            let close = k.nearest_member_m(robot_world) <= self.config.cue_stand_m;
            if close {
                k.done = true;
                self.dealt_with.push((k.centroid, cue.t_s));
            }
            if let Some(r) = self.record.crowds.get_mut(k.record) {
                r.cued_s.get_or_insert(cue.t_s);
                if close {
                    r.reached_s.get_or_insert(cue.t_s);
                }
            }
        }
        if self.state == (State::Cue { crowd: cue.crowd_id }) {
            self.enter(State::Wait { crowd: cue.crowd_id }, cue.t_s, format!("cued crowd {} ({} people, {:.1} m): waiting for it to disperse", cue.crowd_id, cue.size, cue.distance_m), crowd_world);
        } else {
            self.log(cue.t_s, format!("cued crowd {} in passing ({:.1} m)", cue.crowd_id, cue.distance_m), crowd_world);
        }
    }

    fn on_safety(&mut self, stopped: bool, _now_s: f64) {
        self.safety_stopped = stopped;
    }

    fn decisions(&self) -> &[Decision] {
        &self.record.decisions
    }

    fn record(&self) -> Option<MissionRecord> {
        let mut heat = self.heat.clone();
        heat.decay_to(self.last_now_s.unwrap_or(0.0));
        Some(MissionRecord { graph: Some(self.map.graph.clone()), heat: Some(heat), ..self.record.clone() })
    }
}

/// The fraction of junctions visited at least once in every full coverage
/// window of the run (in the run itself when it is shorter than a window).
pub fn junction_coverage(record: &MissionRecord, window_s: f64) -> Option<f64> {
    if record.junctions.is_empty() || !(window_s > 0.0) {
        return None;
    }
    let windows = ((record.duration_s / window_s).floor() as usize).max(1);
    let span = if record.duration_s < window_s { record.duration_s } else { window_s };
    let covered = record
        .junctions
        .iter()
        .filter(|&&j| {
            let visits = record.node_visits_s.get(j).map_or(&[][..], |v| v.as_slice());
            (0..windows).all(|w| visits.iter().any(|&t| t >= w as f64 * span && t < (w as f64 + 1.0) * span + 1e-9))
        })
        .count();
    Some(covered as f64 / record.junctions.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_localization::Cell;
    use sheepdog_perception::social_graph::{Crowd, Person};
    use sheepdog_perception::Vec2;
    use sheepdog_planning::test_maps::plus_grid;
    use sheepdog_planning::CostMapConfig;
    use sheepdog_robot_io::types::Pose2;

    fn mission() -> CrowdMission {
        mission_with(CrowdMissionConfig::default())
    }

    fn mission_with(config: CrowdMissionConfig) -> CrowdMission {
        let cm = CostMap::from_grid(&plus_grid(), &CostMapConfig::default());
        let map = MissionMap::new(&cm, &config);
        let heat = CrowdMission::fresh_heat(&map.graph, &config).unwrap();
        CrowdMission::new(map, heat, config)
    }

    fn at(x: f64, y: f64, healthy: bool) -> PoseEstimate {
        PoseEstimate { pose_world_from_robot: Pose2 { x, y, yaw: 0.0 }, stamp: 0.0, healthy }
    }

    /// A crowd of three people around (x, y), together for `age_s`, standing still.
    fn sight(m: &mut CrowdMission, now: f64, id: u64, x: f64, y: f64, age_s: f64) {
        sight_moving(m, now, id, x, y, age_s, [0.05, 0.0]);
    }

    /// The same, its members moving at this velocity.
    fn sight_moving(m: &mut CrowdMission, now: f64, id: u64, x: f64, y: f64, age_s: f64, v: [f64; 2]) {
        let people: Vec<Person> = (0..3).map(|i| Person { id: 100 + i, position_world: Vec2::new(x + 0.5 * i as f64, y) }).collect();
        let crowd = Crowd {
            id,
            members: vec![100, 101, 102],
            centroid_world: Vec2::new(x + 0.5, y),
            extent_min_world: Vec2::new(x, y),
            extent_max_world: Vec2::new(x + 1.0, y),
            radius_m: 0.5,
            weight: 3,
            age_cycles: 30,
            age_s,
            first_seen_s: now - age_s,
        };
        let velocities: Vec<(u64, [f64; 2])> = (100..103).map(|i| (i, v)).collect();
        m.perceive(&CrowdView { now_s: now, crowds: &[crowd], people: &people, velocities_world: &velocities });
    }

    fn nothing(m: &mut CrowdMission, now: f64) {
        m.perceive(&CrowdView { now_s: now, crowds: &[], people: &[], velocities_world: &[] });
    }

    #[test]
    fn patrol_route_approach_cue_wait_and_back_to_patrol_on_scripted_crowds() {
        let mut m = mission();
        assert!(plus_grid().at_world([10.0, 10.0]) == Cell::Free && m.graph().nodes.len() == 5);
        // Start at the junction: patrol towards an arm's end.
        assert!(matches!(m.decide(&at(10.0, 10.0, true), 0.0), Directive::GoTo { .. }));
        assert!(matches!(m.current(), State::Patrol { .. }), "{:?}", m.current());
        // A crowd seen at the far end of the east arm, 7.5 m away: not yet
        // standing for 3 s, the patrol goes on; then route, and (within 9 m) approach.
        sight(&mut m, 1.0, 5, 17.0, 10.0, 5.0);
        m.decide(&at(10.0, 10.0, true), 1.0);
        assert!(matches!(m.current(), State::Patrol { .. }), "{:?}", m.current());
        sight(&mut m, 4.0, 5, 17.0, 10.0, 8.0);
        let d = m.decide(&at(10.0, 10.0, true), 4.0);
        assert!(matches!(m.current(), State::Route { crowd: 5 } | State::Approach { crowd: 5 }), "{:?}", m.current());
        let Directive::GoTo { target_world, .. } = d else { panic!("{d:?}") };
        assert!(target_world[0] > 14.0 && target_world[0] < 16.0 && (target_world[1] - 10.0).abs() < 0.5, "stand-off point short of the crowd: {target_world:?}");
        m.decide(&at(10.5, 10.0, true), 4.1);
        assert_eq!(m.current(), State::Approach { crowd: 5 });
        // 3.5 m from its nearest member: still approaching; within 2.5 m: wait for the cue, holding.
        sight(&mut m, 5.0, 5, 17.0, 10.0, 9.0);
        assert!(matches!(m.decide(&at(13.5, 10.0, true), 5.0), Directive::GoTo { .. }));
        assert_eq!(m.current(), State::Approach { crowd: 5 });
        assert_eq!(m.decide(&at(14.8, 10.0, true), 5.2), Directive::Hold);
        assert_eq!(m.current(), State::Cue { crowd: 5 });
        // The voice policy cues it: wait for it to disperse.
        m.on_cue(&CueRecord { t_s: 5.5, crowd_id: 5, size: 3, distance_m: 2.2 }, [14.8, 10.0]);
        assert_eq!(m.current(), State::Wait { crowd: 5 });
        assert_eq!(m.decide(&at(14.8, 10.0, true), 6.0), Directive::Hold);
        // It breaks up (not seen for more than 3 s, the robot next to its place): back to patrol.
        for k in 0..5 {
            nothing(&mut m, 7.0 + k as f64);
            m.decide(&at(14.8, 10.0, true), 7.0 + k as f64);
        }
        assert!(matches!(m.current(), State::Patrol { .. }), "{:?}", m.current());
        let r = m.record().unwrap();
        assert_eq!(r.cues.len(), 1);
        assert_eq!((r.crowds.len(), r.crowds[0].reached_s, r.crowds[0].cued_s), (1, Some(5.2), Some(5.5)));
        assert!(r.crowds[0].dispersed_s.is_some());
        assert!(r.decisions.iter().any(|d| d.what.contains("dispersed after the cue")), "{:?}", r.decisions);
        assert!(r.state_seconds.cue > 0.0 && r.state_seconds.approach > 0.0);
        // The same crowd seen again under a new ID is not routed to again.
        sight(&mut m, 13.0, 6, 17.0, 10.0, 5.0);
        sight(&mut m, 16.5, 6, 17.0, 10.0, 8.5);
        m.decide(&at(14.8, 10.0, true), 16.5);
        assert!(matches!(m.current(), State::Patrol { .. }), "{:?}", m.current());
    }

    #[test]
    fn a_walking_group_is_not_routed_to_and_a_cue_in_passing_leaves_the_crowd_on_the_route() {
        let mut m = mission();
        m.decide(&at(10.0, 10.0, true), 0.0);
        // Three people side by side walking the east arm at 1.2 m/s, seen together for 20 s: the patrol goes on.
        for k in 0..20 {
            let t = 1.0 + k as f64;
            sight_moving(&mut m, t, 7, 17.0, 10.0, t, [-1.2, 0.0]);
            m.decide(&at(10.0, 10.0, true), t);
            assert!(matches!(m.current(), State::Patrol { .. }), "{t}: {:?}", m.current());
        }
        // They stop: after 3 s standing, a route.
        for k in 0..4 {
            let t = 21.0 + k as f64;
            sight(&mut m, t, 7, 17.0, 10.0, t);
            m.decide(&at(10.0, 10.0, true), t);
        }
        assert!(matches!(m.current(), State::Route { crowd: 7 } | State::Approach { crowd: 7 }), "{:?}", m.current());
        // A cue heard from 4.5 m on the way: the approach goes on to within 2.5 m, then the wait (no second cue needed).
        m.on_cue(&CueRecord { t_s: 24.5, crowd_id: 7, size: 3, distance_m: 4.5 }, [12.5, 10.0]);
        assert_eq!(m.current(), State::Approach { crowd: 7 });
        assert!(m.record().unwrap().crowds[0].reached_s.is_none());
        sight(&mut m, 25.0, 7, 17.0, 10.0, 25.0);
        assert!(matches!(m.decide(&at(12.5, 10.0, true), 25.0), Directive::GoTo { .. }));
        sight(&mut m, 26.0, 7, 17.0, 10.0, 26.0);
        assert_eq!(m.decide(&at(14.8, 10.0, true), 26.0), Directive::Hold);
        assert_eq!(m.current(), State::Wait { crowd: 7 });
        assert_eq!(m.record().unwrap().crowds[0].reached_s, Some(26.0));
    }

    /// Crowd 5 seen at the east arm's end once a second for `n` seconds from
    /// `t0`, its members moving at `v`, the robot deciding at the junction;
    /// the state after each second.
    fn seconds_of(m: &mut CrowdMission, t0: f64, n: usize, v: [f64; 2]) -> Vec<State> {
        (0..n)
            .map(|k| {
                let t = t0 + k as f64;
                sight_moving(m, t, 5, 17.0, 10.0, 5.0 + t, v);
                m.decide(&at(10.0, 10.0, true), t);
                m.current()
            })
            .collect()
    }

    #[test]
    fn a_routed_crowd_stays_the_target_through_a_short_moving_spell() {
        let mut m = mission_with(CrowdMissionConfig { route_grace_s: 6.0, ..Default::default() });
        m.decide(&at(10.0, 10.0, true), 0.0);
        let targeted = |s: &State| matches!(s, State::Route { crowd: 5 } | State::Approach { crowd: 5 });
        // Standing for 3 s: the route; then its members' measured speeds jump
        // to 0.8 m/s for 4 s (noise at range): still the target.
        assert!(targeted(seconds_of(&mut m, 1.0, 4, [0.05, 0.0]).last().unwrap()));
        let spell = seconds_of(&mut m, 5.0, 4, [0.8, 0.0]);
        assert!(spell.iter().all(targeted), "{spell:?}");
        // It walks on for longer than the 6 s grace: the patrol resumes.
        let on = seconds_of(&mut m, 9.0, 4, [0.8, 0.0]);
        assert!(matches!(on.last().unwrap(), State::Patrol { .. }), "{on:?}");
    }

    #[test]
    fn lost_localisation_holds_and_resumes_the_state_it_left() {
        let mut m = mission();
        m.decide(&at(10.0, 10.0, true), 0.0);
        let before = m.current();
        assert_eq!(m.decide(&at(10.0, 10.0, false), 1.0), Directive::Hold);
        assert_eq!(m.current(), State::Lost);
        assert_eq!(m.decide(&at(10.0, 10.0, false), 5.0), Directive::Hold);
        assert!(matches!(m.decide(&at(10.0, 10.0, true), 6.0), Directive::GoTo { .. }));
        assert_eq!(m.current(), before);
        let r = m.record().unwrap();
        assert_eq!(r.relocalisations, 1);
        assert!((r.state_seconds.lost - 5.0).abs() < 1e-9, "{:?}", r.state_seconds);
    }

    #[test]
    fn a_crowd_that_stays_past_the_wait_is_left_and_the_patrol_resumes() {
        let mut m = mission();
        m.decide(&at(10.0, 10.0, true), 0.0);
        sight(&mut m, 1.0, 5, 12.0, 10.0, 5.0);
        sight(&mut m, 4.0, 5, 12.0, 10.0, 8.0);
        m.decide(&at(10.0, 10.0, true), 4.0);
        assert_eq!(m.current(), State::Cue { crowd: 5 });
        m.on_cue(&CueRecord { t_s: 4.5, crowd_id: 5, size: 3, distance_m: 2.0 }, [10.0, 10.0]);
        let mut t = 5.0;
        while t < 45.0 {
            sight(&mut m, t, 5, 13.0, 10.0, t);
            m.decide(&at(10.0, 10.0, true), t);
            t += 1.0;
        }
        assert!(matches!(m.current(), State::Patrol { .. }), "{:?}", m.current());
        assert!(m.record().unwrap().decisions.iter().any(|d| d.what.contains("still standing")));
    }
}
