//! Chooses the shipped F-RVO settings: coordinate descent from the untuned
//! defaults on all five ETH/UCY scenes (deployment only; the reported figures
//! come from `sheepdog eval predict`, which tunes every fold on the other four
//! scenes). Prints the chosen settings as TOML.
//! `cargo run -p sheepdog-perception --example tune_predict`

use sheepdog_perception::eval_predict::{load_scenes, PredictConfig, Window};
use sheepdog_perception::predict_tuning::{tune, TuneBudget};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = sheepdog_perception::shared::shared_path("data/eth-ucy");
    let scenes = load_scenes(&dir)?;
    let all: Vec<&[Window]> = scenes.iter().map(|s| s.1.as_slice()).collect();
    let best = tune(&all, &PredictConfig::untuned(), &TuneBudget::default());
    println!("{}", toml::to_string(&best)?);
    Ok(())
}
