//! The ETH/UCY prediction protocol on the real files, checked against an
//! independent, deliberately naive re-implementation of the window selection
//! and of the constant-velocity baseline (straight from the text columns).

use std::collections::{BTreeMap, BTreeSet};

use sheepdog_perception::eval_predict::{evaluate, load_scenes, score, PredictConfig, SCENES};
use sheepdog_perception::predict_tuning::{leave_one_scene_out, TuneBudget};
use sheepdog_perception::shared::shared_path;

/// Naive CV ADE/FDE and sample count of one file: for every run of 20
/// consecutive frame ids (step 10) keep the people in all 20 frames, windows
/// with at least two of them; extrapolate the last observed step.
fn naive_cv(text: &str) -> (f64, f64, usize) {
    let mut pos: BTreeMap<(i64, i64), (f64, f64)> = BTreeMap::new();
    let mut frames = BTreeSet::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        let (f, p) = (v[0] as i64, v[1] as i64);
        frames.insert(f);
        pos.insert((f, p), (v[2], v[3]));
    }
    let peds: BTreeSet<i64> = pos.keys().map(|k| k.1).collect();
    let (mut ade, mut fde, mut n) = (0.0, 0.0, 0usize);
    for &start in &frames {
        if !(0..20).all(|k| frames.contains(&(start + 10 * k))) {
            continue;
        }
        let full: Vec<i64> =
            peds.iter().copied().filter(|&p| (0..20).all(|k| pos.contains_key(&(start + 10 * k, p)))).collect();
        if full.len() < 2 {
            continue;
        }
        for p in full {
            let at = |k: i64| pos[&(start + 10 * k, p)];
            let (x7, y7) = at(7);
            let (x6, y6) = at(6);
            let mut sum = 0.0;
            let mut last = 0.0;
            for k in 1..=12 {
                let (gx, gy) = at(7 + k);
                let (px, py) = (x7 + (x7 - x6) * k as f64, y7 + (y7 - y6) * k as f64);
                last = ((gx - px).powi(2) + (gy - py).powi(2)).sqrt();
                sum += last;
            }
            ade += sum / 12.0;
            fde += last;
            n += 1;
        }
    }
    (ade, fde, n)
}

#[test]
fn constant_velocity_and_samples_match_naive_reference() {
    let dir = shared_path("data/eth-ucy");
    assert!(dir.is_dir(), "missing shared data directory {}", dir.display());
    let scenes = load_scenes(&dir).unwrap_or_else(|e| panic!("{e}"));
    for ((name, files), (loaded_name, windows)) in SCENES.iter().zip(&scenes) {
        assert_eq!(name, loaded_name);
        let (mut ade, mut fde, mut n) = (0.0, 0.0, 0);
        for f in *files {
            let path = dir.join(f);
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let (a, b, c) = naive_cv(&text);
            ade += a;
            fde += b;
            n += c;
        }
        let r = score(windows, &PredictConfig::default());
        assert_eq!(r.samples, n, "{name}: sample count");
        assert!((r.cv.ade - ade / n as f64).abs() < 1e-9, "{name}: CV ADE {} vs {}", r.cv.ade, ade / n as f64);
        assert!((r.cv.fde - fde / n as f64).abs() < 1e-9, "{name}: CV FDE");
        assert!(n > 100, "{name}: only {n} samples");
    }
}

#[test]
fn frvo_beats_constant_velocity_on_average() {
    let dir = shared_path("data/eth-ucy");
    assert!(dir.is_dir(), "missing shared data directory {}", dir.display());
    let r = evaluate(&dir, &PredictConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.scenes.keys().cloned().collect::<Vec<_>>(), ["eth", "hotel", "univ", "zara1", "zara2"]);
    let ratio = r.average.frvo.ade / r.average.cv.ade;
    eprintln!("F-RVO / CV average ADE = {ratio:.3}");
    // The shipped defaults were tuned on these five scenes: an in-sample fit,
    // checked here so that a change to the model that loses it is noticed.
    assert!(ratio <= 0.9, "F-RVO ADE {} vs CV {}", r.average.frvo.ade, r.average.cv.ade);
    assert!(r.average.frvo.fde < r.average.cv.fde);
    // Smooth tracks keep their latest velocity, so no scene is worse than CV.
    for (name, s) in &r.scenes {
        assert!(s.frvo.ade <= s.cv.ade, "{name}: F-RVO ADE {} vs CV {}", s.frvo.ade, s.cv.ade);
    }
    // The JSON has the shape the issue asks for.
    let v = serde_json::to_value(&r).unwrap();
    for scene in ["eth", "hotel", "univ", "zara1", "zara2"] {
        for model in ["frvo", "cv"] {
            assert!(v["scenes"][scene][model]["ade"].is_f64() && v["scenes"][scene][model]["fde"].is_f64());
        }
        assert!(v["scenes"][scene]["samples"].is_u64());
    }
    assert!(v["average"]["frvo"]["ade"].is_f64() && v["average"]["cv"]["fde"].is_f64());
}

#[test]
fn leave_one_scene_out_scores_only_unseen_scenes() {
    let dir = shared_path("data/eth-ucy");
    let scenes = load_scenes(&dir).unwrap_or_else(|e| panic!("{e}"));
    // A small tuning budget keeps the test short; the reported figures use the default one.
    let budget = TuneBudget { rounds: 1, windows_per_scene: 25 };
    let r = leave_one_scene_out(&scenes, &PredictConfig::untuned(), &budget, false);
    for (name, held) in &r.scenes {
        assert_eq!(held.tuned_on.len(), 4, "{name}");
        assert!(!held.tuned_on.contains(name), "{name} was tuned on itself");
        let full = &scenes.iter().find(|s| &s.0 == name).unwrap().1;
        assert_eq!(held.cv, score(full, &held.config).cv, "{name}: CV on every window");
        assert_eq!(held.samples, score(full, &held.config).samples);
    }
    eprintln!("held-out F-RVO / CV average ADE (small budget) = {:.3}, worse than CV: {:?}", r.ade_ratio, r.scenes_worse_than_cv);
    assert!(r.ade_ratio < 1.0, "held out, F-RVO does not beat CV: {}", r.ade_ratio);
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["protocol"], "leave-one-scene-out");
    for scene in ["eth", "hotel", "univ", "zara1", "zara2"] {
        for model in ["frvo", "cv"] {
            assert!(v["scenes"][scene][model]["ade"].is_f64() && v["scenes"][scene][model]["fde"].is_f64());
        }
        for ab in ["no_neighbour_avoidance", "no_group", "no_speed_prior"] {
            assert!(v["scenes"][scene]["ablations"][ab]["ade"].is_f64(), "{scene} {ab}");
        }
        assert!(v["scenes"][scene]["samples"].is_u64());
    }
    assert!(v["average"]["frvo"]["ade"].is_f64() && v["average"]["cv"]["ade"].is_f64());
}
