//! The mission scored against the simulator's truth: which of the crowds
//! that formed the robot detected, reached (its true position within the
//! cue range of the crowd's true centre while the crowd stood) and cued,
//! how long reaching took, how many dispersed after a cue, the violation
//! person-seconds, the patrol's junction coverage and the time per state;
//! and the inputs of each target's verdict: the crowds that stood at least
//! 60 s within the patrol area (within the perception range of the patrol
//! graph), how many of them were reached and cued from within 5 m (true
//! distances), the farthest cue, the violation ratio against the same
//! seed's crowd without the robot, and the longest gap between two visits
//! of a junction.

use serde::{Deserialize, Serialize};

use crate::mission::{junction_coverage, MissionRecord, StateSeconds};

/// One crowd episode of the simulator's truth: a group that stood together.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthCrowd {
    pub start_s: f64,
    pub end_s: f64,
    /// Until when it would have stood left alone (its end, or later for a crowd the cue broke up).
    pub stood_until_s: f64,
    pub centre_world: [f64; 2],
    pub size: usize,
    /// It broke up after the robot's cue (the simulator's compliance model).
    pub dispersed_after_cue: bool,
    /// When it first heard a cue (the simulator's compliance model: nearest member within 6 m).
    #[serde(default)]
    pub cued_at_s: Option<f64>,
    /// The simulator's group that stood.
    #[serde(default)]
    pub group: u32,
}

/// A cue as the simulator's truth saw it: the robot's true position and
/// the true distance to the nearest member of every standing group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CueTruth {
    pub t_s: f64,
    /// The crowd the robot addressed (its own ID) and the distance it measured.
    pub crowd_id: u64,
    pub measured_m: f64,
    pub robot_world: [f64; 2],
    /// The nearest standing group's nearest member, true distance (None: no group stood).
    pub true_nearest_m: Option<f64>,
    /// That group and when its standing episode began.
    pub group: Option<u32>,
    pub episode_start_s: Option<f64>,
}

impl TruthCrowd {
    pub fn standing_s(&self) -> f64 {
        (self.stood_until_s.max(self.end_s) - self.start_s).max(0.0)
    }
}

/// How the report matches truth to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReportConfig {
    /// A crowd is reached when the robot's true position comes this close to its centre, metres.
    pub reach_m: f64,
    /// A detection this close to a truth crowd's centre (while it stands) is of it, metres.
    pub detect_match_m: f64,
    /// Crowds standing at least this long are the ones the robot must reach, seconds.
    pub long_standing_s: f64,
    pub coverage_window_s: f64,
    /// The patrol area: within this of the patrol graph (its edges and
    /// nodes), the perception's working range, metres.
    pub patrol_area_m: f64,
    /// The cue target: every long-standing crowd cued from within this ...
    pub cue_within_m: f64,
    /// ... and never a cue from farther than this, metres.
    pub cue_never_beyond_m: f64,
    /// A crowd is in view of the robot within this of its centre (the crowd graph's sensing range), metres.
    pub view_m: f64,
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self { reach_m: 5.0, detect_match_m: 4.0, long_standing_s: 60.0, coverage_window_s: 900.0, patrol_area_m: 10.0, cue_within_m: 5.0, cue_never_beyond_m: 6.0, view_m: 10.0 }
    }
}

/// The crowds that matter for the targets and what became of them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetInputs {
    /// Crowds that stood (or but for the cue would have stood) at least 60 s with their centre in the patrol area.
    pub crowds_standing_60s_in_area: usize,
    pub reached: usize,
    /// reached / crowds_standing_60s_in_area (target >= 0.9).
    pub reached_fraction: Option<f64>,
    /// Of those, heard a cue (within the simulator's 6 m audible range).
    pub cued: usize,
    /// Of those, cued at least once from within 5 m of a member (true distance).
    pub cued_within_5m: usize,
    /// Cues from farther than 6 m to the nearest standing crowd, or with no crowd standing (true distance; target 0).
    pub cues_beyond_6m: usize,
    /// The farthest cue, true distance to the nearest standing crowd's nearest member, and as the robot measured it.
    pub max_cue_distance_true_m: Option<f64>,
    pub max_cue_distance_measured_m: Option<f64>,
    /// Violation person-seconds with the robot over those without (target <= 0.6).
    pub violation_ratio: Option<f64>,
    pub violation_person_seconds_no_robot: Option<f64>,
    /// The longest any junction went unvisited (from the start, between visits, to the end), seconds (target <= 900).
    pub longest_junction_gap_s: Option<f64>,
    /// Each long-standing crowd in the area: (start, end, centre, reached after s, cued within 5 m).
    pub crowds: Vec<TargetCrowd>,
    /// Those crowds by where they were won or lost.
    #[serde(default)]
    pub causes: MissCauses,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetCrowd {
    pub start_s: f64,
    pub end_s: f64,
    pub centre_world: [f64; 2],
    pub size: usize,
    pub reached_after_s: Option<f64>,
    pub closest_cue_true_m: Option<f64>,
    pub dispersed_after_cue: bool,
    /// The robot's closest true approach to its centre while it stood, metres.
    #[serde(default)]
    pub closest_robot_m: Option<f64>,
    /// A detection of the robot matched it (as `crowds_detected` counts).
    #[serde(default)]
    pub detected: bool,
    /// The mission set out for a detection of it while it stood.
    #[serde(default)]
    pub routed: bool,
    /// Where it was won or lost, the first that applies: `reached`;
    /// `never_in_view` (the robot never came within the perception range
    /// of it while it stood: the patrol's choice of route); `not_detected`
    /// (in range, no detection matched it); `not_routed` (detected, never
    /// set out for); `not_reached` (set out for, never within 5 m).
    #[serde(default)]
    pub cause: String,
}

/// The causes of `TargetCrowd::cause`, counted over the long-standing crowds in the area.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissCauses {
    pub reached: usize,
    pub never_in_view: usize,
    pub not_detected: usize,
    pub not_routed: usize,
    pub not_reached: usize,
}

impl MissCauses {
    fn count(crowds: &[TargetCrowd]) -> Self {
        let mut c = Self::default();
        for t in crowds {
            match t.cause.as_str() {
                "reached" => c.reached += 1,
                "never_in_view" => c.never_in_view += 1,
                "not_detected" => c.not_detected += 1,
                "not_routed" => c.not_routed += 1,
                _ => c.not_reached += 1,
            }
        }
        c
    }
}

/// The first cause that applies (see `TargetCrowd::cause`).
fn cause_of(reached: bool, closest_robot_m: Option<f64>, detected: bool, routed: bool, view_m: f64) -> &'static str {
    if reached {
        "reached"
    } else if closest_robot_m.is_none_or(|d| d > view_m) {
        "never_in_view"
    } else if !detected {
        "not_detected"
    } else if !routed {
        "not_routed"
    } else {
        "not_reached"
    }
}

/// The report's `mission` object.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionReport {
    pub crowds_formed: usize,
    /// Truth crowds a detection of the robot's matched.
    pub crowds_detected: usize,
    pub crowds_reached: usize,
    /// Of the crowds that stood at least `long_standing_s`: how many, how many reached.
    pub crowds_standing_60s: usize,
    pub crowds_standing_60s_reached: usize,
    pub cues_played: usize,
    pub crowds_dispersed_after_cue: usize,
    /// From the crowd's start to the robot in reach, over the crowds reached.
    pub mean_time_to_reach_s: Option<f64>,
    pub violation_person_seconds: Option<f64>,
    pub coverage_fraction: Option<f64>,
    /// The cue distances as the robot measured them (nearest member).
    pub max_cue_distance_m: Option<f64>,
    pub state_seconds: StateSeconds,
    /// Crowds the robot's perception detected (its own IDs).
    pub detections: usize,
    pub routes_planned: u64,
    pub targets: TargetInputs,
}

/// Distance from a point to the patrol graph (its edges' polylines and its nodes), metres.
pub fn distance_to_graph_m(graph: &sheepdog_planning::PatrolGraph, p: [f64; 2]) -> f64 {
    let seg = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let u = if l2 > 1e-12 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p[0] - a[0] - u * dx).hypot(p[1] - a[1] - u * dy)
    };
    let nodes = graph.nodes.iter().map(|n| (n.position_world[0] - p[0]).hypot(n.position_world[1] - p[1]));
    let edges = graph.edges.iter().flat_map(|e| e.polyline_world.windows(2).map(move |w| (w[0], w[1]))).map(|(a, b)| seg(a, b));
    nodes.chain(edges).fold(f64::INFINITY, f64::min)
}

/// The longest stretch any junction went unvisited over the run: from the
/// start to its first visit, between visits, from its last visit to the end.
pub fn longest_junction_gap_s(record: &MissionRecord) -> Option<f64> {
    record
        .junctions
        .iter()
        .map(|&j| {
            let v = record.node_visits_s.get(j).map_or(&[][..], |v| v.as_slice());
            let mut last = 0.0f64;
            let mut gap = 0.0f64;
            for &t in v {
                gap = gap.max(t - last);
                last = t;
            }
            gap.max(record.duration_s - last)
        })
        .reduce(f64::max)
}

/// The report from the truth episodes, the robot's true positions
/// (time, x, y, sampled along the run), the mission's record and the
/// simulator's violation person-seconds.
pub fn mission_report(truth: &[TruthCrowd], robot_track: &[(f64, [f64; 2])], record: &MissionRecord, violation_person_seconds: Option<f64>, config: &ReportConfig) -> MissionReport {
    mission_report_with(truth, robot_track, record, violation_person_seconds, None, &[], config)
}

/// The report with the verdict inputs: the violation person-seconds of the
/// same seed's crowd without the robot, and the cues as the truth saw them.
pub fn mission_report_with(truth: &[TruthCrowd], robot_track: &[(f64, [f64; 2])], record: &MissionRecord, violation_person_seconds: Option<f64>, no_robot_violation_person_seconds: Option<f64>, cues: &[CueTruth], config: &ReportConfig) -> MissionReport {
    let near = |a: [f64; 2], b: [f64; 2], r: f64| (a[0] - b[0]).hypot(a[1] - b[1]) <= r;
    let reached_at: Vec<Option<f64>> = truth
        .iter()
        .map(|c| robot_track.iter().find(|(t, p)| *t >= c.start_s && *t <= c.end_s && near(*p, c.centre_world, config.reach_m)).map(|(t, _)| *t - c.start_s))
        .collect();
    let detected = truth.iter().filter(|c| matching_detections(c, record, config).next().is_some()).count();
    let times: Vec<f64> = reached_at.iter().flatten().copied().collect();
    let long: Vec<usize> = (0..truth.len()).filter(|&i| truth[i].standing_s() >= config.long_standing_s).collect();
    MissionReport {
        crowds_formed: truth.len(),
        crowds_detected: detected,
        crowds_reached: times.len(),
        crowds_standing_60s: long.len(),
        crowds_standing_60s_reached: long.iter().filter(|&&i| reached_at[i].is_some()).count(),
        cues_played: record.cues.len(),
        crowds_dispersed_after_cue: truth.iter().filter(|c| c.dispersed_after_cue).count(),
        mean_time_to_reach_s: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
        violation_person_seconds,
        coverage_fraction: junction_coverage(record, config.coverage_window_s),
        max_cue_distance_m: record.cues.iter().map(|c| c.distance_m).reduce(f64::max),
        state_seconds: record.state_seconds,
        detections: record.crowds.len(),
        routes_planned: record.routes_planned,
        targets: target_inputs(truth, &reached_at, robot_track, record, violation_person_seconds, no_robot_violation_person_seconds, cues, config),
    }
}

/// The robot's detections that match a truth crowd: seen while it stood, within `detect_match_m` of its centre.
fn matching_detections<'a>(c: &'a TruthCrowd, record: &'a MissionRecord, config: &'a ReportConfig) -> impl Iterator<Item = &'a crate::mission::DetectedCrowd> + 'a {
    record.crowds.iter().filter(move |d| d.first_seen_s <= c.end_s && d.last_seen_s >= c.start_s && (d.position_world[0] - c.centre_world[0]).hypot(d.position_world[1] - c.centre_world[1]) <= config.detect_match_m)
}

fn target_inputs(truth: &[TruthCrowd], reached_at: &[Option<f64>], robot_track: &[(f64, [f64; 2])], record: &MissionRecord, violation: Option<f64>, no_robot: Option<f64>, cues: &[CueTruth], config: &ReportConfig) -> TargetInputs {
    let in_area = |p: [f64; 2]| record.graph.as_ref().is_some_and(|g| distance_to_graph_m(g, p) <= config.patrol_area_m);
    // A cue is of a crowd when the truth's nearest standing group at that moment is this episode.
    let of = |c: &TruthCrowd, q: &CueTruth| q.group == Some(c.group) && q.episode_start_s == Some(c.start_s);
    let crowds: Vec<TargetCrowd> = truth
        .iter()
        .zip(reached_at)
        .filter(|(c, _)| c.standing_s() >= config.long_standing_s && in_area(c.centre_world))
        .map(|(c, r)| {
            let closest_robot_m = robot_track.iter().filter(|(t, _)| *t >= c.start_s && *t <= c.end_s).map(|(_, p)| (p[0] - c.centre_world[0]).hypot(p[1] - c.centre_world[1])).reduce(f64::min);
            let detected = matching_detections(c, record, config).next().is_some();
            let routed = matching_detections(c, record, config).any(|d| d.routed_s.is_some_and(|t| t >= c.start_s && t <= c.end_s));
            TargetCrowd {
                start_s: c.start_s,
                end_s: c.end_s,
                centre_world: c.centre_world,
                size: c.size,
                reached_after_s: *r,
                closest_cue_true_m: cues.iter().filter(|q| of(c, q)).filter_map(|q| q.true_nearest_m).reduce(f64::min),
                dispersed_after_cue: c.dispersed_after_cue,
                closest_robot_m,
                detected,
                routed,
                cause: cause_of(r.is_some(), closest_robot_m, detected, routed, config.view_m).to_string(),
            }
        })
        .collect();
    let n = crowds.len();
    let reached = crowds.iter().filter(|c| c.reached_after_s.is_some()).count();
    let cued = truth.iter().filter(|c| c.standing_s() >= config.long_standing_s && in_area(c.centre_world) && c.cued_at_s.is_some()).count();
    TargetInputs {
        crowds_standing_60s_in_area: n,
        reached,
        reached_fraction: (n > 0).then(|| reached as f64 / n as f64),
        cued,
        cued_within_5m: crowds.iter().filter(|c| c.closest_cue_true_m.is_some_and(|d| d <= config.cue_within_m)).count(),
        cues_beyond_6m: cues.iter().filter(|q| q.true_nearest_m.is_none_or(|d| d > config.cue_never_beyond_m)).count(),
        max_cue_distance_true_m: cues.iter().filter_map(|q| q.true_nearest_m).reduce(f64::max),
        max_cue_distance_measured_m: cues.iter().map(|q| q.measured_m).reduce(f64::max),
        violation_ratio: violation.zip(no_robot).filter(|(_, b)| *b > 0.0).map(|(a, b)| a / b),
        violation_person_seconds_no_robot: no_robot,
        longest_junction_gap_s: longest_junction_gap_s(record),
        causes: MissCauses::count(&crowds),
        crowds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{DetectedCrowd, MissionCue};

    fn episode(start_s: f64, end_s: f64, x: f64, dispersed_after_cue: bool) -> TruthCrowd {
        TruthCrowd { start_s, end_s, stood_until_s: end_s, centre_world: [x, 0.0], size: 3, dispersed_after_cue, cued_at_s: None, group: 0 }
    }

    #[test]
    fn a_missed_crowd_is_put_down_to_the_first_stage_that_lost_it() {
        assert_eq!(cause_of(true, Some(20.0), false, false, 10.0), "reached");
        assert_eq!(cause_of(false, None, true, true, 10.0), "never_in_view");
        assert_eq!(cause_of(false, Some(10.5), true, true, 10.0), "never_in_view");
        assert_eq!(cause_of(false, Some(9.0), false, true, 10.0), "not_detected");
        assert_eq!(cause_of(false, Some(9.0), true, false, 10.0), "not_routed");
        assert_eq!(cause_of(false, Some(9.0), true, true, 10.0), "not_reached");
    }

    #[test]
    fn the_report_counts_reached_crowds_times_and_coverage_by_hand() {
        // Three crowds: at x = 0 (0..100 s), x = 50 (50..200 s), x = 100 (300..330 s, short).
        let truth = [episode(0.0, 100.0, 0.0, true), episode(50.0, 200.0, 50.0, false), episode(300.0, 330.0, 100.0, false)];
        // The robot walks from x = -20 at 1 m/s, sampled every second, for 1000 s:
        // x = 0 is within 5 m from t = 15 s (x = -5), x = 50 from t = 65 s; x = 100 only
        // at t = 115..125 s, before that crowd forms: not reached.
        let track: Vec<(f64, [f64; 2])> = (0..=1000).map(|t| (t as f64, [-20.0 + t as f64, 0.0])).collect();
        let mut record = MissionRecord { duration_s: 1000.0, junctions: vec![0, 1], node_visits_s: vec![vec![10.0, 950.0], vec![10.0]], ..Default::default() };
        record.crowds.push(DetectedCrowd { id: 7, first_seen_s: 8.0, last_seen_s: 60.0, position_world: [1.0, 0.5], size: 3, reached_s: Some(15.0), cued_s: Some(16.0), dispersed_s: None, routed_s: None });
        record.crowds.push(DetectedCrowd { id: 9, first_seen_s: 400.0, last_seen_s: 420.0, position_world: [100.0, 0.0], size: 2, reached_s: None, cued_s: None, dispersed_s: None, routed_s: None });
        for (t, d) in [(16.0, 4.2), (66.0, 4.8)] {
            record.cues.push(MissionCue { t_s: t, crowd_id: 7, size: 3, distance_m: d, robot_world: [0.0; 2], crowd_world: None });
        }
        record.state_seconds.patrol = 900.0;
        let r = mission_report(&truth, &track, &record, Some(321.5), &ReportConfig::default());
        assert_eq!((r.crowds_formed, r.crowds_reached, r.crowds_standing_60s, r.crowds_standing_60s_reached), (3, 2, 2, 2));
        // Crowd 9 was first seen at 400 s, after the third crowd ended: it matches nothing.
        assert_eq!(r.crowds_detected, 1);
        assert_eq!(r.mean_time_to_reach_s, Some((15.0 + 15.0) / 2.0));
        assert_eq!((r.cues_played, r.crowds_dispersed_after_cue), (2, 1));
        assert_eq!(r.max_cue_distance_m, Some(4.8));
        assert_eq!(r.violation_person_seconds, Some(321.5));
        // A 1000 s run has one full 900 s window: both junctions were visited in it.
        assert_eq!(r.coverage_fraction, Some(1.0));
        assert_eq!(r.state_seconds.patrol, 900.0);
        // Over 1800 s, junction 1 is not visited in the second window.
        record.duration_s = 1800.0;
        assert_eq!(mission_report(&truth, &track, &record, None, &ReportConfig::default()).coverage_fraction, Some(0.5));
    }

    #[test]
    fn the_target_inputs_count_long_standing_crowds_in_the_area_their_cues_and_the_junction_gaps() {
        use sheepdog_planning::{NodeKind, PatrolEdge, PatrolGraph, PatrolNode};
        // A patrol graph along the x axis from 0 to 100 m: the area is within 10 m of it.
        let nodes = vec![PatrolNode { position_world: [0.0, 0.0], kind: NodeKind::Junction }, PatrolNode { position_world: [100.0, 0.0], kind: NodeKind::Junction }];
        let edges = vec![PatrolEdge { a: 0, b: 1, length_m: 100.0, polyline_world: vec![[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]] }];
        let graph = PatrolGraph::from_parts(nodes, edges).unwrap();
        let at = |x: f64, y: f64, start: f64, end: f64, group: u32| TruthCrowd { start_s: start, end_s: end, stood_until_s: end, centre_world: [x, y], size: 3, dispersed_after_cue: false, cued_at_s: None, group };
        // In the area and standing >= 60 s: crowds 1 and 2; crowd 3 is 30 m off the graph, crowd 4 stands 40 s.
        let mut c1 = at(20.0, 2.0, 0.0, 100.0, 1);
        c1.cued_at_s = Some(30.0);
        let truth = [c1, at(80.0, -9.0, 50.0, 200.0, 2), at(50.0, 30.0, 0.0, 300.0, 3), at(60.0, 0.0, 0.0, 40.0, 4)];
        // The robot stands at x = 17 from t = 30 s (3.6 m from crowd 1), then never near crowd 2.
        let track: Vec<(f64, [f64; 2])> = (0..=300).map(|t| (t as f64, if t < 30 { [0.0, 0.0] } else { [17.0, 0.0] })).collect();
        let cue = |t: f64, d: Option<f64>, group: Option<u32>, start: Option<f64>| CueTruth { t_s: t, crowd_id: 9, measured_m: d.unwrap_or(3.0), robot_world: [17.0, 0.0], true_nearest_m: d, group, episode_start_s: start };
        let cues = [cue(30.0, Some(4.6), Some(1), Some(0.0)), cue(60.0, Some(3.2), Some(1), Some(0.0)), cue(90.0, Some(6.4), Some(2), Some(50.0)), cue(120.0, None, None, None)];
        let mut record = MissionRecord { duration_s: 300.0, junctions: vec![0, 1], node_visits_s: vec![vec![10.0, 250.0], vec![]], graph: Some(graph), ..Default::default() };
        let r = mission_report_with(&truth, &track, &record, Some(60.0), Some(200.0), &cues, &ReportConfig::default());
        let t = &r.targets;
        assert_eq!((t.crowds_standing_60s_in_area, t.reached, t.reached_fraction), (2, 1, Some(0.5)));
        assert_eq!(t.crowds.iter().map(|c| c.closest_cue_true_m).collect::<Vec<_>>(), vec![Some(3.2), Some(6.4)]);
        assert_eq!((t.cued, t.cued_within_5m), (1, 1));
        // Crowd 1 reached; the robot never came within 10 m of crowd 2 (closest 63.6 m, at x = 17).
        assert_eq!(t.causes, MissCauses { reached: 1, never_in_view: 1, ..Default::default() });
        assert_eq!(t.crowds.iter().map(|c| c.cause.as_str()).collect::<Vec<_>>(), vec!["reached", "never_in_view"]);
        assert!((t.crowds[1].closest_robot_m.unwrap() - 63.0f64.hypot(9.0)).abs() < 1e-9 && (t.crowds[0].closest_robot_m.unwrap() - 3.0f64.hypot(2.0)).abs() < 1e-9);
        // The 6.4 m cue and the one with no crowd standing are beyond 6 m.
        assert_eq!(t.cues_beyond_6m, 2);
        assert_eq!((t.max_cue_distance_true_m, t.max_cue_distance_measured_m), (Some(6.4), Some(6.4)));
        assert!((t.violation_ratio.unwrap() - 0.3).abs() < 1e-12 && t.violation_person_seconds_no_robot == Some(200.0));
        // Junction 1 was never visited: its gap is the whole run; junction 0's longest is 240 s.
        assert_eq!(t.longest_junction_gap_s, Some(300.0));
        record.node_visits_s[1] = vec![100.0];
        assert_eq!(longest_junction_gap_s(&record), Some(240.0));
        assert!((distance_to_graph_m(record.graph.as_ref().unwrap(), [50.0, 30.0]) - 30.0).abs() < 1e-12);
    }
}
