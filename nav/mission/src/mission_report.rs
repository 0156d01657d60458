//! The mission scored against the simulator's truth: which of the crowds
//! that formed the robot detected, reached (its true position within the
//! cue range of the crowd's true centre while the crowd stood) and cued,
//! how long reaching took, how many dispersed after a cue, the violation
//! person-seconds, the patrol's junction coverage and the time per state.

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
}

impl Default for ReportConfig {
    fn default() -> Self {
        Self { reach_m: 5.0, detect_match_m: 4.0, long_standing_s: 60.0, coverage_window_s: 900.0 }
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
}

/// The report from the truth episodes, the robot's true positions
/// (time, x, y, sampled along the run), the mission's record and the
/// simulator's violation person-seconds.
pub fn mission_report(truth: &[TruthCrowd], robot_track: &[(f64, [f64; 2])], record: &MissionRecord, violation_person_seconds: Option<f64>, config: &ReportConfig) -> MissionReport {
    let near = |a: [f64; 2], b: [f64; 2], r: f64| (a[0] - b[0]).hypot(a[1] - b[1]) <= r;
    let reached_at: Vec<Option<f64>> = truth
        .iter()
        .map(|c| robot_track.iter().find(|(t, p)| *t >= c.start_s && *t <= c.end_s && near(*p, c.centre_world, config.reach_m)).map(|(t, _)| *t - c.start_s))
        .collect();
    let detected = truth
        .iter()
        .filter(|c| record.crowds.iter().any(|d| d.first_seen_s <= c.end_s && d.last_seen_s >= c.start_s && near(d.position_world, c.centre_world, config.detect_match_m)))
        .count();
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{DetectedCrowd, MissionCue};

    fn episode(start_s: f64, end_s: f64, x: f64, dispersed_after_cue: bool) -> TruthCrowd {
        TruthCrowd { start_s, end_s, stood_until_s: end_s, centre_world: [x, 0.0], size: 3, dispersed_after_cue }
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
        record.crowds.push(DetectedCrowd { id: 7, first_seen_s: 8.0, last_seen_s: 60.0, position_world: [1.0, 0.5], size: 3, reached_s: Some(15.0), cued_s: Some(16.0), dispersed_s: None });
        record.crowds.push(DetectedCrowd { id: 9, first_seen_s: 400.0, last_seen_s: 420.0, position_world: [100.0, 0.0], size: 2, reached_s: None, cued_s: None, dispersed_s: None });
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
}
