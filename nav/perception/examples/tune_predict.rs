//! Coordinate-descent search of the F-RVO prediction settings on ETH/UCY, to
//! choose the defaults of `PredictConfig` (objective: the five-scene average ADE
//! of F-RVO). With `--loo` it also reports leave-one-scene-out figures: each
//! scene scored with the settings tuned on the other four, the honest figure.
//! `cargo run --release -p sheepdog-perception --example tune_predict [-- --loo]`

use sheepdog_perception::eval_predict::{load_scenes, score, PredictConfig, Window};

type Setter = fn(&mut PredictConfig, f64);

fn knobs() -> Vec<(&'static str, Vec<f64>, Setter)> {
    vec![
        ("history.preferred_window", vec![1.0, 2.0, 3.0, 4.0, 5.0, 7.0], |c, v| c.history.preferred_window = v as usize),
        ("history.preferred_decay", vec![0.4, 0.475, 0.55, 0.625, 0.7, 0.85, 1.0], |c, v| c.history.preferred_decay = v),
        ("history.stand_speed_mps", vec![0.0, 0.05, 0.1, 0.2], |c, v| c.history.stand_speed_mps = v),
        ("history.speed_prior_weight", vec![0.0, 0.25, 0.4, 0.5, 0.6, 0.75], |c, v| c.history.speed_prior_weight = v),
        ("history.speed_prior_mps", vec![1.0, 1.15, 1.225, 1.3, 1.375, 1.45], |c, v| c.history.speed_prior_mps = v),
        ("history.speed_prior_min_mps", vec![0.5, 1.0, 1.3, 1.6], |c, v| c.history.speed_prior_min_mps = v),
        ("history.slow_follow_mps", vec![0.0, 0.3, 0.5, 0.7], |c, v| c.history.slow_follow_mps = v),
        ("history.slow_follow_min_cos", vec![-1.0, 0.5, 0.8, 0.9, 0.95], |c, v| c.history.slow_follow_min_cos = v),
        ("history.smooth_track_roughness", vec![0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5], |c, v| c.history.smooth_track_roughness = v),
        ("frvo.relaxation_time_s", vec![0.0, 0.4, 0.7, 1.0, 1.5, 2.0, 4.0, 8.0], |c, v| c.frvo.relaxation_time_s = v),
        ("frvo.neighbor_range_m", vec![1.0, 2.0, 3.0, 5.0, 8.0], |c, v| c.frvo.neighbor_range_m = v),
        ("frvo.time_horizon_s", vec![0.5, 1.0, 2.0, 3.0], |c, v| c.frvo.time_horizon_s = v),
        ("frvo.personal_space_m", vec![-0.2, -0.15, -0.1, -0.05, 0.0, 0.1, 0.2], |c, v| c.frvo.personal_space_m = v),
        ("frvo.accepted_closeness", vec![0.0, 0.8, 0.95], |c, v| c.frvo.accepted_closeness = v),
        ("frvo.front_half_angle_rad", vec![0.8, 1.2, std::f64::consts::FRAC_PI_2, 2.0, std::f64::consts::PI], |c, v| c.frvo.front_half_angle_rad = v),
        ("group_weight", vec![0.0, 0.25, 0.5, 0.75, 1.0], |c, v| c.group_weight = v),
        ("group_radius_m", vec![1.0, 1.25, 1.5, 1.75, 2.0, 3.0], |c, v| c.group_radius_m = v),
        ("group_max_angle_rad", vec![0.3, 0.4, 0.5, 0.65, 0.8, 1.2], |c, v| c.group_max_angle_rad = v),
        ("group_max_speed_diff_mps", vec![0.2, 0.3, 0.5, 1.0], |c, v| c.group_max_speed_diff_mps = v),
        ("substeps", vec![2.0, 4.0], |c, v| c.substeps = v as usize),
    ]
}

/// Mean F-RVO ADE over the given scenes.
fn objective(scenes: &[&(String, Vec<Window>)], cfg: &PredictConfig) -> f64 {
    scenes.iter().map(|(_, w)| score(w, cfg).frvo.ade).sum::<f64>() / scenes.len() as f64
}

fn tune(scenes: &[&(String, Vec<Window>)], start: PredictConfig, verbose: bool) -> (PredictConfig, f64) {
    let mut best = start;
    let mut best_obj = objective(scenes, &best);
    for round in 0..3 {
        let before = best_obj;
        for (name, values, set) in knobs() {
            for &v in &values {
                let mut c = best.clone();
                set(&mut c, v);
                let o = objective(scenes, &c);
                if o < best_obj - 1e-6 {
                    best_obj = o;
                    best = c;
                    if verbose {
                        eprintln!("round {round}: {name} = {v} -> {o:.4}");
                    }
                }
            }
        }
        if best_obj > before - 1e-5 {
            break;
        }
    }
    (best, best_obj)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let loo = std::env::args().any(|a| a == "--loo");
    let dir = sheepdog_perception::shared::shared_path("data/eth-ucy");
    let scenes = load_scenes(&dir)?;
    let all: Vec<&(String, Vec<Window>)> = scenes.iter().collect();
    let (best, obj) = tune(&all, PredictConfig::default(), true);
    println!("tuned on all five scenes: average F-RVO ADE {obj:.4}");
    println!("{}", serde_json::to_string_pretty(&best)?);
    for s in &scenes {
        let r = score(&s.1, &best);
        println!("{:6} frvo {:.3}/{:.3} cv {:.3}/{:.3}", s.0, r.frvo.ade, r.frvo.fde, r.cv.ade, r.cv.fde);
    }
    if loo {
        let mut sum = 0.0;
        for (i, held) in scenes.iter().enumerate() {
            let train: Vec<_> = scenes.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, s)| s).collect();
            let (cfg, _) = tune(&train, PredictConfig::default(), false);
            let r = score(&held.1, &cfg);
            sum += r.frvo.ade;
            println!("leave-one-out {:6}: frvo {:.3}/{:.3} cv {:.3}/{:.3}", held.0, r.frvo.ade, r.frvo.fde, r.cv.ade, r.cv.fde);
        }
        println!("leave-one-out average F-RVO ADE {:.4}", sum / scenes.len() as f64);
    }
    Ok(())
}
