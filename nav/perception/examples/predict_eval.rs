//! Runs the ETH/UCY prediction evaluation with the default (or a TOML-less,
//! JSON-given) configuration and prints the table: a quick loop for tuning.
//! `cargo run -p sheepdog-perception --example predict_eval [-- '<PredictConfig JSON>']`

use sheepdog_perception::eval_predict::{evaluate_loaded, load_scenes, PredictConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg: PredictConfig = match std::env::args().nth(1) {
        Some(json) => serde_json::from_str(&json)?,
        None => PredictConfig::default(),
    };
    let dir = sheepdog_perception::shared::shared_path("data/eth-ucy");
    let scenes = load_scenes(&dir)?;
    let t = std::time::Instant::now();
    let r = evaluate_loaded(&scenes, &cfg);
    for (name, s) in &r.scenes {
        println!(
            "{name:6} n={:5}  frvo {:.3}/{:.3}  cv {:.3}/{:.3}",
            s.samples, s.frvo.ade, s.frvo.fde, s.cv.ade, s.cv.fde
        );
    }
    let a = r.average;
    println!(
        "avg           frvo {:.3}/{:.3}  cv {:.3}/{:.3}  ratio {:.3}  ({:.1}s)",
        a.frvo.ade, a.frvo.fde, a.cv.ade, a.cv.fde, a.frvo.ade / a.cv.ade, t.elapsed().as_secs_f64()
    );
    Ok(())
}
