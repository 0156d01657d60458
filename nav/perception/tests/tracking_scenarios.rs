//! The tracker on synthetic crossing pedestrians and on real ETH/UCY
//! trajectories fed as noisy detections; scored against ground truth IDs.

mod common;

use common::{gaussian, run_eth_ucy, score_update};
use rand::{rngs::StdRng, SeedableRng};
use sheepdog_perception::geometry::BoxXyxy;
use sheepdog_perception::mot::IdSwitchCounter;
use sheepdog_perception::tracking::{Detection, Tracker, TrackerConfig};
use sheepdog_perception::Vec2;

/// Four walkers at 1.3 m/s: two pass head-on 0.6 m apart, the other two cross
/// their path at right angles at the same moment, so that all four are within a
/// metre of each other near the origin (closest pair 0.6 m: as close as people
/// pass, bodies never overlap).
fn crossing_positions(t: f64) -> Vec<(i64, Vec2)> {
    let a = 1.3 * t;
    vec![
        (1, Vec2::new(-5.0 + a, 0.3)),
        (2, Vec2::new(5.0 - a, -0.3)),
        (3, Vec2::new(0.3, -6.0 + a)),
        (4, Vec2::new(-0.3, 6.0 - a)),
    ]
}

#[test]
fn crossing_scenario_is_tight_but_physical() {
    let mut closest = f64::INFINITY;
    for k in 0..80 {
        let p = crossing_positions(0.1 * k as f64);
        for i in 0..4 {
            for j in i + 1..4 {
                closest = closest.min((p[i].1 - p[j].1).norm());
            }
        }
    }
    assert!(closest > 0.55 && closest < 0.75, "closest approach {closest}");
}

#[test]
fn synthetic_crossing_world_positions_no_id_switch() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut tracker = Tracker::new(TrackerConfig::default());
    let mut score = IdSwitchCounter::default();
    for k in 0..80 {
        let t = 0.1 * k as f64;
        let truth = crossing_positions(t);
        let dets: Vec<Detection> = truth
            .iter()
            .map(|(_, p)| Detection {
                position_world: Some(p + Vec2::new(gaussian(&mut rng, 0.03), gaussian(&mut rng, 0.03))),
                ..Default::default()
            })
            .collect();
        let r = tracker.update(&dets, t);
        score_update(&mut score, &tracker, truth.iter().map(|(gt, _)| *gt), &r.assignment);
    }
    assert_eq!(score.switches(), 0, "ID switches at the crossing");
    assert_eq!(score.people_tracked(), 4);
    // Confirmed after 3 hits each: 4 * (80 - 2) track-frames.
    assert_eq!(score.track_frames(), 4 * 78);
    // Exactly four IDs were ever created.
    assert_eq!(tracker.tracks().iter().map(|t| t.id).max(), Some(4));
}

/// A pinhole camera looking along +x from 6 m back, 1.5 m up: person boxes in
/// pixels. Boxes cross each other in the image; embeddings tell people apart.
fn project_box(p: Vec2) -> BoxXyxy {
    let (f, cx, cy) = (500.0, 320.0, 240.0);
    let depth = p.x + 8.0; // camera at x = -8
    let u = cx - f * p.y / depth;
    let foot_v = cy + f * 1.5 / depth;
    let head_v = cy - f * (1.75 - 1.5) / depth;
    let half_w = 0.5 * f * 0.5 / depth;
    BoxXyxy::new(u - half_w, head_v, u + half_w, foot_v)
}

#[test]
fn synthetic_crossing_boxes_and_embeddings_no_id_switch() {
    let mut rng = StdRng::seed_from_u64(11);
    let dim = 64;
    let identity: Vec<Vec<f32>> = (0..5).map(|_| (0..dim).map(|_| gaussian(&mut rng, 1.0) as f32).collect()).collect();
    let mut tracker = Tracker::new(TrackerConfig::default());
    let mut score = IdSwitchCounter::default();
    for k in 0..80 {
        let t = 0.1 * k as f64;
        let truth = crossing_positions(t);
        let dets: Vec<Detection> = truth
            .iter()
            .map(|(gt, p)| {
                let b = project_box(*p);
                let n = || gaussian(&mut StdRng::seed_from_u64(k as u64 * 31 + *gt as u64), 1.5);
                let noisy = BoxXyxy::new(b.x0 + n(), b.y0 + n(), b.x1 + n(), b.y1 + n());
                // Embedding = identity + noise (cosine to own identity about 0.9).
                let e: Vec<f32> =
                    identity[*gt as usize].iter().map(|x| x + 0.4 * gaussian(&mut rng, 1.0) as f32).collect();
                Detection { box_px: Some(noisy), embedding: Some(e), ..Default::default() }
            })
            .collect();
        let r = tracker.update(&dets, t);
        score_update(&mut score, &tracker, truth.iter().map(|(gt, _)| *gt), &r.assignment);
    }
    assert_eq!(score.switches(), 0);
    assert_eq!(score.track_frames(), 4 * 78);
    assert_eq!(tracker.tracks().iter().map(|t| t.id).max(), Some(4));
}

#[test]
fn eth_ucy_ground_truth_as_detections() {
    for (file, seed) in [("crowds_zara01.txt", 1), ("biwi_hotel.txt", 2), ("students003.txt", 3)] {
        let s = run_eth_ucy(file, seed, &TrackerConfig::default());
        eprintln!(
            "{file}: {} track-frames, {} ID switches ({:.3} per 100), coverage {:.3}",
            s.track_frames(),
            s.switches(),
            s.switches_per_100(),
            s.coverage()
        );
        assert!(s.track_frames() > 1000, "{file}");
        assert!(s.switches_per_100() < 1.0, "{file}: {:.3} ID switches per 100 track-frames", s.switches_per_100());
        // Each person is confirmed after 3 hits; short tracks and misses cost a little.
        assert!(s.coverage() > 0.85, "{file}: coverage {:.3}", s.coverage());
    }
}
