//! Tracker update time with 50 people (issue 5 target: < 1 ms per update).
//!
//! Fifty people walk across a 20 m x 20 m square at 10 Hz; each cycle gives
//! every one a world position (5 cm noise), an image box and a 512-d re-id
//! embedding (OSNet's size), and 5 % of detections are missed. We time
//! `Tracker::update` and, beside it, its two heaviest parts on their own (the
//! F-RVO step of 50 people, a 50 x 50 Hungarian), and report the ratio to the
//! 1 ms budget. Writes `benches/results/nav-tracker.json` at the repo root.
//! `cargo bench -p sheepdog-perception --bench tracker`

use std::time::Instant;

use rand::{rngs::StdRng, Rng, SeedableRng};
use sheepdog_perception::frvo::{self, FrvoConfig, Pedestrian};
use sheepdog_perception::geometry::BoxXyxy;
use sheepdog_perception::hungarian::{max_weight_assignment, WeightMatrix};
use sheepdog_perception::tracking::{Detection, Tracker, TrackerConfig};
use sheepdog_perception::Vec2;

const PEOPLE: usize = 50;
const DIM: usize = 512;
const WARMUP: usize = 30;
const CYCLES: usize = 600;
const BUDGET_MS: f64 = 1.0;

fn gaussian(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    (percentile(&v, 0.5), percentile(&v, 0.9), v.iter().sum::<f64>() / v.len() as f64)
}

fn main() {
    let mut rng = StdRng::seed_from_u64(42);
    let mut pos: Vec<Vec2> = (0..PEOPLE).map(|_| Vec2::new(rng.gen_range(-10.0..10.0), rng.gen_range(-10.0..10.0))).collect();
    let vel: Vec<Vec2> = (0..PEOPLE)
        .map(|_| {
            let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            Vec2::new(a.cos(), a.sin()) * rng.gen_range(0.5..1.5)
        })
        .collect();
    let ids: Vec<Vec<f32>> = (0..PEOPLE).map(|_| (0..DIM).map(|_| gaussian(&mut rng) as f32).collect()).collect();

    let mut tracker = Tracker::new(TrackerConfig::default());
    let mut times_ms = Vec::with_capacity(CYCLES);
    let dt = 0.1;
    for k in 0..WARMUP + CYCLES {
        // Walk, bouncing off the square's sides.
        for (p, v) in pos.iter_mut().zip(&vel) {
            *p += v * dt;
            for c in 0..2 {
                if p[c].abs() > 10.0 {
                    p[c] = p[c].signum() * 20.0 - p[c];
                }
            }
        }
        let seen: Vec<usize> = (0..PEOPLE).filter(|_| rng.gen_bool(0.95)).collect();
        let dets: Vec<Detection> = seen
            .into_iter()
            .map(|i| {
                let p = pos[i] + Vec2::new(0.05 * gaussian(&mut rng), 0.05 * gaussian(&mut rng));
                let u = 400.0 + 30.0 * p.y;
                let v = 300.0 + 10.0 * p.x;
                let e: Vec<f32> = ids[i].iter().map(|x| x + 0.3 * gaussian(&mut rng) as f32).collect();
                Detection {
                    camera: 0,
                    box_px: Some(BoxXyxy::new(u - 15.0, v - 80.0, u + 15.0, v)),
                    position_world: Some(p),
                    position_covariance: None,
                    embedding: Some(e),
                }
            })
            .collect();
        let t0 = Instant::now();
        let r = tracker.update(&dets, k as f64 * dt);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        std::hint::black_box(&r);
        if k >= WARMUP {
            times_ms.push(ms);
        }
    }
    let confirmed = tracker.confirmed().count();
    let mut sorted = times_ms.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let (p99, max) = (percentile(&sorted, 0.99), sorted[sorted.len() - 1]);
    let (med, p90, mean) = stats(times_ms);

    // The F-RVO step of 50 people alone.
    let peds: Vec<Pedestrian> = pos.iter().zip(&vel).map(|(p, v)| Pedestrian::new(*p, *v, *v)).collect();
    let cfg = FrvoConfig::default();
    let mut frvo_ms = Vec::new();
    for _ in 0..CYCLES {
        let t0 = Instant::now();
        std::hint::black_box(frvo::step(&peds, &cfg, dt));
        frvo_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let (frvo_med, _, _) = stats(frvo_ms);

    // A dense 50 x 50 Hungarian alone.
    let mut hung_ms = Vec::new();
    for _ in 0..CYCLES {
        let w = WeightMatrix::from_row_major(PEOPLE, PEOPLE, (0..PEOPLE * PEOPLE).map(|_| rng.gen_range(0.0..1.0)).collect())
            .expect("square matrix");
        let t0 = Instant::now();
        std::hint::black_box(max_weight_assignment(&w));
        hung_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let (hung_med, _, _) = stats(hung_ms);

    println!("nav tracker benchmark: {PEOPLE} people, {DIM}-d embeddings, {CYCLES} cycles at 10 Hz");
    println!("{:<34} {:>10} {:>10} {:>10} {:>10} {:>10}", "", "median ms", "p90 ms", "p99 ms", "max ms", "mean ms");
    println!("{:<34} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4}", "Tracker::update (ours)", med, p90, p99, max, mean);
    println!("{:<34} {:>10.4}", "  of which: F-RVO step, 50 people", frvo_med);
    println!("{:<34} {:>10.4}", "  of which: Hungarian 50 x 50", hung_med);
    println!("{:<34} {:>10.4}", "budget (issue 5)", BUDGET_MS);
    println!("median / budget = {:.3}   ({} confirmed tracks at the end)", med / BUDGET_MS, confirmed);

    let json = serde_json::json!({
        "people": PEOPLE,
        "embedding_dim": DIM,
        "cycles": CYCLES,
        "update_ms": {"median": med, "p90": p90, "p99": p99, "max": max, "mean": mean},
        "frvo_step_ms_median": frvo_med,
        "hungarian_50x50_ms_median": hung_med,
        "budget_ms": BUDGET_MS,
        "median_over_budget": med / BUDGET_MS,
        "confirmed_tracks_at_end": confirmed,
    });
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benches/results");
    let path = dir.join("nav-tracker.json");
    let written = std::fs::create_dir_all(&dir)
        .and_then(|_| std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap_or_default() + "\n"));
    match written {
        Ok(()) => println!("wrote {}", path.display()),
        Err(e) => eprintln!("cannot write {}: {e}", path.display()),
    }
}
