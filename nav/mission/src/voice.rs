//! The voice-cue policy: within 5 m of a crowd (the robot to the crowd's
//! nearest member), ask it once, with the neutral recorded voice, to keep
//! its distance; again after a hold-off while it persists; never while no
//! crowd is in range. Every cue is logged with the crowd, its size and the
//! robot's distance.
//!
//! A crowd is only spoken to once it stands: its members' measured speeds
//! (median) below `standing_speed_mps` for `min_standing_s` on end. A
//! walking group that the social graph sees together for a few cycles
//! (people side by side on a path, a group on its way to meet) is no crowd
//! to ask to disperse, and the cue would be heard by no standing group.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use sheepdog_perception::social_graph::{Crowd, Person};
use sheepdog_robot_io::robot::VoiceCue;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VoiceConfig {
    /// Cue when the nearest member is this close to the robot, metres.
    pub cue_range_m: f64,
    /// A crowd that persists is cued again after this long, seconds.
    pub hold_off_s: f64,
    /// Only crowds that have stood together this long are cued (two people
    /// passing each other are not a crowd to speak to), seconds.
    pub min_crowd_age_s: f64,
    /// A crowd stands while the median of its members' measured speeds is
    /// below this, m/s (walking is 1.0-1.5 m/s) ...
    pub standing_speed_mps: f64,
    /// ... and only a crowd that has stood this long on end is cued, seconds.
    pub min_standing_s: f64,
    pub text: String,
    /// Where the real robot makes and keeps the cue's WAV.
    pub cue_dir: std::path::PathBuf,
}

impl Default for VoiceConfig {
    fn default() -> Self {
        Self { cue_range_m: 5.0, hold_off_s: 15.0, min_crowd_age_s: 2.0, standing_speed_mps: STANDING_SPEED_MPS, min_standing_s: 3.0, text: sheepdog_robot_io::audio::CUE_TEXT.to_string(), cue_dir: "sheepdog-voice".into() }
    }
}

/// Below this median member speed a crowd stands, m/s.
pub const STANDING_SPEED_MPS: f64 = 0.45;
/// A crowd's standing clock survives moving (or unseen) spells this short:
/// one noisy velocity estimate does not restart it, seconds.
pub const STANDING_GRACE_S: f64 = 1.0;

/// The median measured speed of a crowd's members (`None`: no member has a
/// measured velocity).
pub fn median_member_speed(members: &[u64], velocities_world: &[(u64, [f64; 2])]) -> Option<f64> {
    let mut speeds: Vec<f64> = members.iter().filter_map(|m| velocities_world.iter().find(|(id, _)| id == m)).map(|(_, v)| v[0].hypot(v[1])).filter(|s| s.is_finite()).collect();
    if speeds.is_empty() {
        return None;
    }
    speeds.sort_by(f64::total_cmp);
    let n = speeds.len();
    Some(if n % 2 == 1 { speeds[n / 2] } else { 0.5 * (speeds[n / 2 - 1] + speeds[n / 2]) })
}

/// Since when each crowd has stood (its median member speed below the
/// threshold without a break longer than `STANDING_GRACE_S`), updated once
/// per perception cycle.
#[derive(Debug, Clone, Default)]
pub struct StandingClock {
    /// Per crowd: since when it stands, and when it last stood.
    since_s: BTreeMap<u64, (f64, f64)>,
}

impl StandingClock {
    /// Takes in one cycle's crowds and their members' velocities; crowds
    /// no longer seen are dropped.
    pub fn update(&mut self, now_s: f64, crowds: &[Crowd], velocities_world: &[(u64, [f64; 2])], standing_speed_mps: f64) {
        for c in crowds {
            if median_member_speed(&c.members, velocities_world).is_some_and(|s| s < standing_speed_mps) {
                let since = self.since_s.get(&c.id).map_or(now_s, |e| e.0);
                self.since_s.insert(c.id, (since, now_s));
            }
        }
        self.since_s.retain(|_, e| now_s - e.1 <= STANDING_GRACE_S);
    }

    /// How long the crowd has stood, seconds (`None`: it is not standing).
    pub fn standing_for_s(&self, crowd_id: u64, now_s: f64) -> Option<f64> {
        self.since_s.get(&crowd_id).filter(|e| e.1 >= now_s - 1e-9).map(|e| (now_s - e.0).max(0.0))
    }
}

/// One cue given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CueRecord {
    pub t_s: f64,
    pub crowd_id: u64,
    pub size: usize,
    pub distance_m: f64,
}

pub struct VoicePolicy {
    pub config: VoiceConfig,
    last_cue_s: BTreeMap<u64, f64>,
    standing: StandingClock,
    pub log: Vec<CueRecord>,
}

impl VoicePolicy {
    pub fn new(config: VoiceConfig) -> Self {
        Self { config, last_cue_s: BTreeMap::new(), standing: StandingClock::default(), log: Vec::new() }
    }

    /// The cue to play now, if any: the nearest standing crowd in range that
    /// was not cued within the hold-off. Call once per perception cycle
    /// (the standing clock advances with it); `velocities_world` are the
    /// tracks' measured velocities by person ID.
    pub fn decide(&mut self, now_s: f64, robot_world: [f64; 2], crowds: &[Crowd], people: &[Person], velocities_world: &[(u64, [f64; 2])]) -> Option<VoiceCue> {
        self.standing.update(now_s, crowds, velocities_world, self.config.standing_speed_mps);
        let nearest = |c: &Crowd| {
            c.members
                .iter()
                .filter_map(|m| people.iter().find(|p| p.id == *m))
                .map(|p| (p.position_world.x - robot_world[0]).hypot(p.position_world.y - robot_world[1]))
                .fold(f64::INFINITY, f64::min)
        };
        let hold_off = self.config.hold_off_s;
        let due = |id: u64| self.last_cue_s.get(&id).is_none_or(|t| now_s - t >= hold_off);
        let standing = |id: u64| self.standing.standing_for_s(id, now_s).is_some_and(|s| s >= self.config.min_standing_s);
        let (crowd, distance_m) = crowds
            .iter()
            .map(|c| (c, nearest(c)))
            .filter(|(c, d)| *d <= self.config.cue_range_m && c.age_s >= self.config.min_crowd_age_s && due(c.id) && standing(c.id))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        self.last_cue_s.insert(crowd.id, now_s);
        let record = CueRecord { t_s: now_s, crowd_id: crowd.id, size: crowd.members.len(), distance_m };
        tracing::info!(crowd = record.crowd_id, size = record.size, distance_m = record.distance_m, "voice cue");
        self.log.push(record);
        Some(VoiceCue { crowd_id: crowd.id, text: self.config.text.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_perception::Vec2;

    fn crowd(id: u64, members: &[u64]) -> Crowd {
        Crowd {
            id,
            members: members.to_vec(),
            centroid_world: Vec2::zeros(),
            extent_min_world: Vec2::zeros(),
            extent_max_world: Vec2::zeros(),
            radius_m: 0.0,
            weight: members.len(),
            age_cycles: 30,
            age_s: 3.0,
            first_seen_s: 0.0,
        }
    }

    fn person(id: u64, x: f64) -> Person {
        Person { id, position_world: Vec2::new(x, 0.0) }
    }

    /// Everyone standing still.
    fn still(ids: &[u64]) -> Vec<(u64, [f64; 2])> {
        ids.iter().map(|&i| (i, [0.05, -0.02])).collect()
    }

    #[test]
    fn cues_once_per_crowd_in_range_and_again_after_the_hold_off() {
        let mut v = VoicePolicy::new(VoiceConfig::default());
        let hold = v.config.hold_off_s;
        let people = [person(1, 6.0), person(2, 6.5), person(3, 4.9), person(4, 5.4)];
        let crowds = [crowd(10, &[1, 2]), crowd(11, &[3, 4])];
        let vel = still(&[1, 2, 3, 4]);
        // Standing, but not yet for `min_standing_s`: nothing.
        assert!(v.decide(0.0, [0.0, 0.0], &crowds, &people, &vel).is_none());
        assert!(v.decide(2.9, [0.0, 0.0], &crowds, &people, &vel).is_none());
        // Crowd 10's nearest member is 6 m away: only crowd 11 (4.9 m) is cued.
        let cue = v.decide(3.0, [0.0, 0.0], &crowds, &people, &vel).unwrap();
        assert_eq!(cue.crowd_id, 11);
        assert!((v.log[0].distance_m - 4.9).abs() < 1e-12 && v.log[0].size == 2);
        assert!(v.decide(4.0, [0.0, 0.0], &crowds, &people, &vel).is_none());
        assert!(v.decide(3.0 + hold - 0.1, [0.0, 0.0], &crowds, &people, &vel).is_none());
        assert_eq!(v.decide(3.0 + hold, [0.0, 0.0], &crowds, &people, &vel).unwrap().crowd_id, 11);
        // The robot walks up to crowd 10: now it is cued too.
        assert_eq!(v.decide(3.0 + hold + 1.0, [1.5, 0.0], &crowds, &people, &vel).unwrap().crowd_id, 10);
        // No crowd in range: nothing.
        assert!(v.decide(100.0, [40.0, 0.0], &crowds, &people, &vel).is_none());
        assert_eq!(v.log.len(), 3);
        // A pair that just met is not cued yet.
        let mut fresh = crowd(12, &[3, 4]);
        fresh.age_s = 0.5;
        let mut w = VoicePolicy::new(VoiceConfig::default());
        assert!(w.decide(0.0, [0.0, 0.0], &[fresh.clone()], &people, &vel).is_none());
        assert!(w.decide(5.0, [0.0, 0.0], &[fresh], &people, &vel).is_none());
    }

    #[test]
    fn a_walking_group_is_never_cued_and_a_stop_restarts_the_standing_clock() {
        let mut v = VoicePolicy::new(VoiceConfig::default());
        let people = [person(3, 2.0), person(4, 2.6), person(5, 3.0)];
        let crowds = [crowd(20, &[3, 4, 5])];
        // Side by side on a path at 1.2 m/s, for a minute: never a cue.
        let walking: Vec<(u64, [f64; 2])> = [3, 4, 5].iter().map(|&i| (i, [1.2, 0.1])).collect();
        for k in 0..600 {
            assert!(v.decide(0.1 * k as f64, [0.0, 0.0], &crowds, &people, &walking).is_none());
        }
        // One member slow, two walking: the median walks, still no cue.
        let one_slow = vec![(3, [0.1, 0.0]), (4, [1.1, 0.0]), (5, [1.3, 0.0])];
        assert!(v.decide(60.0, [0.0, 0.0], &crowds, &people, &one_slow).is_none());
        // No velocities known: no cue.
        assert!(v.decide(70.0, [0.0, 0.0], &crowds, &people, &[]).is_none());
        // They stop: a cue once they have stood 3 s on end, not before; a step in between restarts the clock.
        let stopped = still(&[3, 4, 5]);
        assert!(v.decide(80.0, [0.0, 0.0], &crowds, &people, &stopped).is_none());
        assert!(v.decide(82.0, [0.0, 0.0], &crowds, &people, &stopped).is_none());
        // One noisy cycle does not restart it, but it does not stand while it moves either.
        assert!(v.decide(82.5, [0.0, 0.0], &crowds, &people, &walking).is_none());
        assert!(v.decide(83.0, [0.0, 0.0], &crowds, &people, &walking).is_none());
        assert!(v.decide(83.6, [0.0, 0.0], &crowds, &people, &walking).is_none());
        assert!(v.decide(84.0, [0.0, 0.0], &crowds, &people, &stopped).is_none());
        assert!(v.decide(86.9, [0.0, 0.0], &crowds, &people, &stopped).is_none());
        let cue = v.decide(87.0, [0.0, 0.0], &crowds, &people, &stopped).unwrap();
        assert_eq!(cue.crowd_id, 20);
        let mut w = VoicePolicy::new(VoiceConfig::default());
        assert!(w.decide(0.0, [0.0, 0.0], &crowds, &people, &stopped).is_none());
        assert!(w.decide(0.5, [0.0, 0.0], &crowds, &people, &walking).is_none());
        let cue = w.decide(3.0, [0.0, 0.0], &crowds, &people, &stopped).unwrap();
        assert_eq!(cue.crowd_id, 20);
        assert_eq!(median_member_speed(&[3, 4, 5], &one_slow), Some(1.1));
        assert_eq!(median_member_speed(&[3, 4], &[(3, [0.0, 3.0]), (4, [4.0, 0.0])]), Some(3.5));
    }
}
