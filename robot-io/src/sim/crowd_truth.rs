//! The crowding the robot is meant to reduce, accounted from the
//! simulator's truth (never visible to the robot's estimator): the
//! violation person-seconds and every crowd episode, a crowd being a group
//! standing at its meeting point.

use serde::{Deserialize, Serialize};

use super::peds::{Crowd, GroupPhase};
use super::world::World;

/// The danger distance: two pedestrians whose centres are closer than
/// this stand too close, metres.
pub const DANGER_DISTANCE_M: f64 = 1.0;
/// Below this speed a pedestrian counts as standing, m/s (walking speeds
/// are 1.0-1.5 m/s; people passing each other are not a crowd).
pub const STANDING_SPEED_MPS: f64 = 0.5;

/// One crowd: a group standing at its meeting point, from the moment it
/// met until it walked on (or the run ended).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrowdEpisode {
    /// Episode number, in order of formation.
    pub id: u32,
    /// The standing group's id (`Truth::groups`).
    pub group: u32,
    /// Pedestrian ids of the members.
    pub members: Vec<u32>,
    pub size: usize,
    /// Mean member position when the group met, world frame.
    pub centroid_world: [f64; 2],
    pub start_s: f64,
    /// When the group walked on; the run's end while it still stands.
    pub end_s: f64,
    /// True while the group still stands (at the run's end).
    pub ongoing: bool,
    /// When the standing time drawn at the meeting would have ended.
    pub planned_end_s: f64,
    /// When the group first heard the voice cue, if it did.
    pub cued_at_s: Option<f64>,
    /// How many cues it heard (at most one per `compliance.rehear_s`).
    #[serde(default)]
    pub cues_heard: u32,
    /// The group broke up because of the cue (not because its time was up).
    pub dispersed_after_cue: bool,
}

impl CrowdEpisode {
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }

    /// Whether the crowd stood (or, left alone, would have stood) at least
    /// `seconds`: a crowd the cue broke up early still counts.
    pub fn stands_at_least(&self, seconds: f64) -> bool {
        self.duration_s() >= seconds || (self.dispersed_after_cue && self.planned_end_s - self.start_s >= seconds)
    }
}

/// The crowd truth of a run (`crowds` in `sheepdog sim --json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CrowdTruthReport {
    pub episodes: Vec<CrowdEpisode>,
    /// Sum over pedestrians of the seconds each stands (speed below
    /// `STANDING_SPEED_MPS`) with its centre closer than 1 m to another
    /// pedestrian's centre.
    pub violation_person_seconds: f64,
    /// The same without the standing condition (passers-by included).
    pub close_person_seconds: f64,
    pub crowds_formed: usize,
    /// Episodes that stood at least 60 s (or would have, but for the cue).
    pub crowds_standing_60s: usize,
    pub crowds_dispersed_after_cue: usize,
}

impl CrowdTruthReport {
    /// The episodes whose centroid `inside` accepts (e.g. the robot's
    /// patrol area, see `World::within_patrol_area`).
    pub fn episodes_where(&self, inside: impl Fn([f64; 2]) -> bool) -> impl Iterator<Item = &CrowdEpisode> {
        self.episodes.iter().filter(move |e| inside(e.centroid_world))
    }
}

/// The running account, fed after every pedestrian step.
#[derive(Debug, Clone, Default)]
pub struct CrowdTruth {
    episodes: Vec<CrowdEpisode>,
    /// Per group: the index of its open episode.
    open: Vec<Option<usize>>,
    violation_person_seconds: f64,
    close_person_seconds: f64,
}

impl CrowdTruth {
    /// Accounts the step of `dt` seconds that ended at `t`.
    pub fn observe(&mut self, t: f64, dt: f64, crowd: &Crowd) {
        self.account_closeness(dt, crowd);
        self.track_episodes(t, crowd);
    }

    fn account_closeness(&mut self, dt: f64, crowd: &Crowd) {
        let peds = &crowd.peds;
        for (i, p) in peds.iter().enumerate() {
            if !p.active {
                continue;
            }
            let close = peds.iter().enumerate().any(|(j, q)| j != i && q.active && (p.pos[0] - q.pos[0]).hypot(p.pos[1] - q.pos[1]) < DANGER_DISTANCE_M);
            if close {
                self.close_person_seconds += dt;
                if p.vel[0].hypot(p.vel[1]) < STANDING_SPEED_MPS {
                    self.violation_person_seconds += dt;
                }
            }
        }
    }

    fn track_episodes(&mut self, t: f64, crowd: &Crowd) {
        self.open.resize(crowd.groups.len(), None);
        for (gi, g) in crowd.groups.iter().enumerate() {
            if let Some(k) = self.open[gi] {
                let e = &mut self.episodes[k];
                if let Some(c) = g.cue {
                    e.cued_at_s = Some(c.heard_at_s);
                    e.cues_heard = c.cues_heard;
                }
                let same = g.is_standing() && g.standing_since_s == Some(e.start_s);
                if !same {
                    e.end_s = t;
                    e.ongoing = false;
                    e.dispersed_after_cue = matches!(g.phase, GroupPhase::Dispersing { .. });
                    self.open[gi] = None;
                }
            }
            if let (None, GroupPhase::Standing { until, .. }, Some(since)) = (self.open[gi], g.phase, g.standing_since_s) {
                let members: Vec<_> = g.members.iter().filter_map(|m| crowd.peds.get(*m)).collect();
                let n = members.len().max(1) as f64;
                let centroid_world = [members.iter().map(|p| p.pos[0]).sum::<f64>() / n, members.iter().map(|p| p.pos[1]).sum::<f64>() / n];
                self.open[gi] = Some(self.episodes.len());
                self.episodes.push(CrowdEpisode {
                    id: self.episodes.len() as u32,
                    group: g.id,
                    members: members.iter().map(|p| p.id).collect(),
                    size: members.len(),
                    centroid_world,
                    start_s: since,
                    end_s: t,
                    ongoing: true,
                    planned_end_s: until,
                    cued_at_s: g.cue.map(|c| c.heard_at_s),
                    cues_heard: g.cue.map_or(0, |c| c.cues_heard),
                    dispersed_after_cue: false,
                });
            }
        }
    }

    /// The report at time `t` (episodes still standing end at `t`).
    pub fn report(&self, t: f64) -> CrowdTruthReport {
        let mut episodes = self.episodes.clone();
        for e in episodes.iter_mut().filter(|e| e.ongoing) {
            e.end_s = t;
        }
        CrowdTruthReport {
            crowds_formed: episodes.len(),
            crowds_standing_60s: episodes.iter().filter(|e| e.stands_at_least(60.0)).count(),
            crowds_dispersed_after_cue: episodes.iter().filter(|e| e.dispersed_after_cue).count(),
            violation_person_seconds: self.violation_person_seconds,
            close_person_seconds: self.close_person_seconds,
            episodes,
        }
    }
}

impl World {
    /// Whether `p` lies in the campus's free space: inside the boundary by
    /// `margin_m` and at least `margin_m` from every obstacle.
    pub fn is_free(&self, p: [f64; 2], margin_m: f64) -> bool {
        let h = self.spec.half_extent_m - margin_m;
        p[0].abs() <= h && p[1].abs() <= h && self.clearance(p) >= margin_m
    }

    /// Distance from `p` to the patrol route (the closed loop through the
    /// patrol waypoints), metres.
    pub fn distance_to_patrol_m(&self, p: [f64; 2]) -> f64 {
        let w = &self.spec.patrol;
        if w.len() == 1 {
            return (p[0] - w[0][0]).hypot(p[1] - w[0][1]);
        }
        (0..w.len()).map(|i| point_segment_distance(p, w[i], w[(i + 1) % w.len()])).fold(f64::INFINITY, f64::min)
    }

    /// Whether a crowd at `p` is within the robot's patrol area: in free
    /// space and within `reach_m` of the patrol route.
    pub fn within_patrol_area(&self, p: [f64; 2], reach_m: f64) -> bool {
        self.is_free(p, 0.3) && self.distance_to_patrol_m(p) <= reach_m
    }
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let u = if len2 > 1e-12 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - u * dx).hypot(p[1] - a[1] - u * dy)
}
