//! What the tracker's scenario tests and the `track_eth_ucy` example share:
//! Gaussian noise and the ETH/UCY "ground truth as detections" protocol.
#![allow(dead_code)]

use rand::{rngs::StdRng, Rng, SeedableRng};
use sheepdog_perception::eth_ucy;
use sheepdog_perception::mot::IdSwitchCounter;
use sheepdog_perception::shared::shared_path;
use sheepdog_perception::tracking::{Detection, Tracker, TrackerConfig};
use sheepdog_perception::Vec2;

pub fn gaussian(rng: &mut StdRng, sigma: f64) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Records one update's assignments: the ground-truth IDs of the detections
/// in order, and whether the track each went to is confirmed.
pub fn score_update<K: Eq + std::hash::Hash>(score: &mut IdSwitchCounter<K>, tracker: &Tracker, gts: impl IntoIterator<Item = K>, assignment: &[Option<u64>]) {
    for (gt, id) in gts.into_iter().zip(assignment) {
        let confirmed = id.filter(|id| tracker.tracks().iter().any(|t| t.id == *id && t.is_confirmed()));
        score.record(gt, confirmed);
    }
}

/// Real trajectories (ETH/UCY ground truth, 2.5 fps) as world detections with
/// 5 cm noise and 5 % of detections missed. Target of issue 5: < 1 ID switch
/// per 100 track-frames.
pub fn run_eth_ucy(file: &str, seed: u64, cfg: &TrackerConfig) -> IdSwitchCounter<i64> {
    let path = shared_path(&format!("data/eth-ucy/{file}"));
    assert!(path.is_file(), "missing shared data file {}", path.display());
    let rec = eth_ucy::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = StdRng::seed_from_u64(seed);
    let mut tracker = Tracker::new(cfg.clone());
    let mut score = IdSwitchCounter::default();
    for (&frame, people) in &rec.frames {
        let t = frame as f64 / eth_ucy::FRAME_STEP as f64 * eth_ucy::FRAME_DT_S;
        let mut gts = Vec::new();
        let mut dets = Vec::new();
        for (&ped, &p) in people {
            if rng.gen_bool(0.05) {
                continue;
            }
            gts.push(ped);
            dets.push(Detection {
                position_world: Some(p + Vec2::new(gaussian(&mut rng, 0.05), gaussian(&mut rng, 0.05))),
                ..Default::default()
            });
        }
        let r = tracker.update(&dets, t);
        score_update(&mut score, &tracker, gts, &r.assignment);
    }
    score
}
