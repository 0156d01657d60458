//! The tracker on ETH/UCY ground truth fed as noisy detections (the scenario
//! test's protocol), with an optional JSON `TrackerConfig`; `--write` records
//! the figures in benches/results/nav-track-eth-ucy.json.
//! `cargo run -p sheepdog-nav --example track_eth_ucy -- ['<TrackerConfig JSON>'] [--write]`
#![allow(dead_code)]

use std::collections::HashMap;

use rand::{rngs::StdRng, Rng, SeedableRng};
use sheepdog_nav::eth_ucy;
use sheepdog_nav::shared::shared_path;
use sheepdog_nav::tracking::{Detection, Tracker, TrackerConfig};
use sheepdog_nav::Vec2;

fn gaussian(rng: &mut StdRng, sigma: f64) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Ground truth ID -> track ID bookkeeping in the MOT sense: an ID switch is a
/// ground-truth person whose confirmed track differs from the one it had last.
#[derive(Default)]
struct Score {
    last: HashMap<i64, u64>,
    switches: usize,
    track_frames: usize,
    gt_frames: usize,
}

impl Score {
    fn add(&mut self, tracker: &Tracker, gt: i64, track: Option<u64>) {
        self.gt_frames += 1;
        let Some(id) = track else { return };
        let confirmed = tracker.tracks().iter().any(|t| t.id == id && t.is_confirmed());
        if !confirmed {
            return;
        }
        self.track_frames += 1;
        if let Some(prev) = self.last.insert(gt, id) {
            if prev != id {
                self.switches += 1;
            }
        }
    }
    fn switches_per_100(&self) -> f64 {
        100.0 * self.switches as f64 / self.track_frames.max(1) as f64
    }
    fn coverage(&self) -> f64 {
        self.track_frames as f64 / self.gt_frames.max(1) as f64
    }
}

/// Real trajectories (ETH/UCY ground truth, 2.5 fps) as world detections with
/// 5 cm noise and 5 % of detections missed. Target of issue 5: < 1 ID switch
/// per 100 track-frames.
fn run_eth_ucy(file: &str, seed: u64, cfg: &TrackerConfig) -> Score {
    let path = shared_path(&format!("data/eth-ucy/{file}"));
    assert!(path.is_file(), "missing shared data file {}", path.display());
    let rec = eth_ucy::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = StdRng::seed_from_u64(seed);
    let mut tracker = Tracker::new(cfg.clone());
    let mut score = Score::default();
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
        for (gt, id) in gts.into_iter().zip(r.assignment) {
            score.add(&tracker, gt, id);
        }
    }
    score
}


fn main() {
    let cfg: TrackerConfig =
        match std::env::args().nth(1).filter(|a| a != "--write").map(|j| serde_json::from_str(&j)).transpose() {
            Ok(c) => c.unwrap_or_default(),
            Err(e) => {
                eprintln!("bad tracker config JSON: {e}");
                std::process::exit(2);
            }
        };
    let mut rows = serde_json::Map::new();
    for (file, seed) in [("crowds_zara01.txt", 1), ("biwi_hotel.txt", 2), ("students003.txt", 3)] {
        let s = run_eth_ucy(file, seed, &cfg);
        println!(
            "{file}: {} track-frames, {} switches ({:.3} per 100), coverage {:.3}",
            s.track_frames,
            s.switches,
            s.switches_per_100(),
            s.coverage()
        );
        rows.insert(
            file.to_string(),
            serde_json::json!({
                "track_frames": s.track_frames,
                "id_switches": s.switches,
                "id_switches_per_100": s.switches_per_100(),
                "coverage": s.coverage(),
            }),
        );
    }
    if std::env::args().any(|a| a == "--write") {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../benches/results/nav-track-eth-ucy.json");
        let json = serde_json::json!({
            "protocol": "ETH/UCY ground truth as world detections, 5 cm noise, 5 % missed, 2.5 fps; default TrackerConfig",
            "files": rows,
        });
        match std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap_or_default() + "\n") {
            Ok(()) => println!("wrote {}", path.display()),
            Err(e) => eprintln!("cannot write {}: {e}", path.display()),
        }
    }
}
