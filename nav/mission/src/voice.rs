//! The voice-cue policy: within 5 m of a crowd (the robot to the crowd's
//! nearest member), ask it once, with the neutral recorded voice, to keep
//! its distance; again after a hold-off while it persists; never while no
//! crowd is in range. Every cue is logged with the crowd, its size and the
//! robot's distance.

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
    pub text: String,
    /// Where the real robot makes and keeps the cue's WAV.
    pub cue_dir: std::path::PathBuf,
}

impl Default for VoiceConfig {
    fn default() -> Self {
        Self { cue_range_m: 5.0, hold_off_s: 30.0, min_crowd_age_s: 2.0, text: sheepdog_robot_io::audio::CUE_TEXT.to_string(), cue_dir: "sheepdog-voice".into() }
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
    pub log: Vec<CueRecord>,
}

impl VoicePolicy {
    pub fn new(config: VoiceConfig) -> Self {
        Self { config, last_cue_s: BTreeMap::new(), log: Vec::new() }
    }

    /// The cue to play now, if any: the nearest crowd in range that was not
    /// cued within the hold-off.
    pub fn decide(&mut self, now_s: f64, robot_world: [f64; 2], crowds: &[Crowd], people: &[Person]) -> Option<VoiceCue> {
        let nearest = |c: &Crowd| {
            c.members
                .iter()
                .filter_map(|m| people.iter().find(|p| p.id == *m))
                .map(|p| (p.position_world.x - robot_world[0]).hypot(p.position_world.y - robot_world[1]))
                .fold(f64::INFINITY, f64::min)
        };
        let hold_off = self.config.hold_off_s;
        let due = |id: u64| self.last_cue_s.get(&id).is_none_or(|t| now_s - t >= hold_off);
        let (crowd, distance_m) = crowds
            .iter()
            .map(|c| (c, nearest(c)))
            .filter(|(c, d)| *d <= self.config.cue_range_m && c.age_s >= self.config.min_crowd_age_s && due(c.id))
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

    #[test]
    fn cues_once_per_crowd_in_range_and_again_after_the_hold_off() {
        let mut v = VoicePolicy::new(VoiceConfig::default());
        let people = [person(1, 6.0), person(2, 6.5), person(3, 4.9), person(4, 5.4)];
        let crowds = [crowd(10, &[1, 2]), crowd(11, &[3, 4])];
        // Crowd 10's nearest member is 6 m away: only crowd 11 (4.9 m) is cued.
        let cue = v.decide(0.0, [0.0, 0.0], &crowds, &people).unwrap();
        assert_eq!(cue.crowd_id, 11);
        assert!((v.log[0].distance_m - 4.9).abs() < 1e-12 && v.log[0].size == 2);
        assert!(v.decide(1.0, [0.0, 0.0], &crowds, &people).is_none());
        assert!(v.decide(29.9, [0.0, 0.0], &crowds, &people).is_none());
        assert_eq!(v.decide(30.0, [0.0, 0.0], &crowds, &people).unwrap().crowd_id, 11);
        // The robot walks up to crowd 10: now it is cued too.
        assert_eq!(v.decide(31.0, [1.5, 0.0], &crowds, &people).unwrap().crowd_id, 10);
        // No crowd in range: nothing.
        assert!(v.decide(100.0, [40.0, 0.0], &crowds, &people).is_none());
        assert_eq!(v.log.len(), 3);
        // A pair that just met is not cued yet.
        let mut fresh = crowd(12, &[3, 4]);
        fresh.age_s = 0.5;
        assert!(VoicePolicy::new(VoiceConfig::default()).decide(0.0, [0.0, 0.0], &[fresh], &people).is_none());
    }
}
