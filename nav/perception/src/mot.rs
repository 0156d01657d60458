//! MOT-style ID-switch bookkeeping, shared by the tracker's tests, the
//! ETH/UCY example and `sheepdog eval perception`: a ground-truth person
//! whose confirmed track differs from the one they had last switched ID.

use std::collections::HashMap;
use std::hash::Hash;

/// Counts ID switches and track-frames per ground-truth identity `K`.
#[derive(Debug, Clone)]
pub struct IdSwitchCounter<K> {
    last: HashMap<K, u64>,
    switches: usize,
    track_frames: usize,
    gt_frames: usize,
}

impl<K> Default for IdSwitchCounter<K> {
    fn default() -> Self {
        Self { last: HashMap::new(), switches: 0, track_frames: 0, gt_frames: 0 }
    }
}

impl<K: Eq + Hash> IdSwitchCounter<K> {
    /// One frame of ground-truth person `gt`, with the confirmed track it was
    /// assigned to (`None`: missed, or only on a tentative track). Returns
    /// whether this frame is an ID switch.
    pub fn record(&mut self, gt: K, confirmed_track: Option<u64>) -> bool {
        self.gt_frames += 1;
        let Some(id) = confirmed_track else { return false };
        self.track_frames += 1;
        let switched = self.last.insert(gt, id).is_some_and(|prev| prev != id);
        self.switches += usize::from(switched);
        switched
    }

    pub fn switches(&self) -> usize {
        self.switches
    }

    /// Frames in which a person was on a confirmed track.
    pub fn track_frames(&self) -> usize {
        self.track_frames
    }

    /// Ground-truth people ever on a confirmed track.
    pub fn people_tracked(&self) -> usize {
        self.last.len()
    }

    pub fn switches_per_100(&self) -> f64 {
        100.0 * self.switches as f64 / self.track_frames.max(1) as f64
    }

    /// Share of ground-truth frames on a confirmed track.
    pub fn coverage(&self) -> f64 {
        self.track_frames as f64 / self.gt_frames.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_switches_not_misses() {
        let mut c = IdSwitchCounter::default();
        assert!(!c.record(7u32, Some(1)));
        assert!(!c.record(7, None)); // a miss is not a switch
        assert!(!c.record(7, Some(1)));
        assert!(c.record(7, Some(2)));
        assert!(!c.record(8, Some(1))); // another person may take an old ID: their first frame
        assert_eq!((c.switches(), c.track_frames(), c.people_tracked()), (1, 4, 2));
        assert!((c.switches_per_100() - 25.0).abs() < 1e-12);
        assert!((c.coverage() - 0.8).abs() < 1e-12);
    }
}
