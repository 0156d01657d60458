use sheepdog_nav::eval_predict::{load_scenes, predict_cv, predict_frvo, PredictConfig, PRED_LEN};
fn main() {
    let cfg: PredictConfig = std::env::args().nth(1).map(|j| serde_json::from_str(&j).unwrap()).unwrap_or_default();
    let scenes = load_scenes(&sheepdog_nav::shared::shared_path("data/eth-ucy")).unwrap();
    for (name, ws) in &scenes {
        let mut bands = [(0.0f64, 0.0f64, 0usize); 6];
        for w in ws {
            let pc = predict_cv(w);
            let pf = predict_frvo(w, &cfg);
            for ((a, c), f) in w.agents.iter().zip(&pc).zip(&pf) {
                let Some(g) = &a.future else { continue };
                let s = (a.history[7] - a.history[6]).norm() / 0.4;
                let b = ((s / 0.25) as usize).min(5);
                let ec: f64 = g.iter().zip(c).map(|(x, y)| (x - y).norm()).sum::<f64>() / PRED_LEN as f64;
                let ef: f64 = g.iter().zip(f).map(|(x, y)| (x - y).norm()).sum::<f64>() / PRED_LEN as f64;
                bands[b].0 += ec; bands[b].1 += ef; bands[b].2 += 1;
            }
        }
        println!("{name}: {}", bands.iter().enumerate().map(|(i, (c, f, n))| format!("[{:.2}-: n={} cv={:.3} frvo={:.3}]", i as f64 * 0.25, n, c / *n.max(&1) as f64, f / *n.max(&1) as f64)).collect::<Vec<_>>().join(" "));
    }
}
