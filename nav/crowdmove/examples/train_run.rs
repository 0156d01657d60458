//! The same training as `sheepdog train crowdmove` (the same library call
//! on the same configuration, one thread), for a build that has only this
//! crate: `cargo run -p sheepdog-crowdmove --example train_run -- STAGE
//! IMITATION ROUNDS EPOCHS STEPS SEED OUT.safetensors [MINIBATCH LR LR_END
//! AVOID_WEIGHT CROSSING_SHARE LOSS]` (the CLI's `--minibatch`, `--imitation-lr`,
//! `--imitation-lr-end`, `--avoid-weight`, `--crossing-share`, `--imitation-loss l1|mse`). Writes the
//! weights, the curve (.png) and the report (.json) beside them, as the CLI
//! does.
use std::path::PathBuf;

use sheepdog_crowdmove::train::{train_from, TrainConfig};

fn main() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    rayon::ThreadPoolBuilder::new().num_threads(1).build_global().ok();
    let a: Vec<String> = std::env::args().collect();
    let n = |i: usize| -> usize { a.get(i).and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("argument {i}: STAGE IMITATION ROUNDS EPOCHS STEPS SEED OUT")) };
    let mut config = TrainConfig { stage: n(1) as u8, imitation_samples: n(2), imitation_rounds: n(3), imitation_epochs: n(4), steps: n(5), seed: n(6) as u64, ..Default::default() };
    let out = PathBuf::from(a.get(7).expect("OUT.safetensors"));
    let f = |i: usize| a.get(i).map(|s| s.parse::<f64>().unwrap_or_else(|_| panic!("argument {i}: {s} is not a number")));
    if let Some(m) = f(8) {
        config.minibatch = (m as usize).max(1);
    }
    if let Some(lr) = f(9) {
        (config.imitation_lr, config.imitation_lr_end) = (lr, lr);
    }
    if let Some(lr) = f(10) {
        config.imitation_lr_end = lr;
    }
    if let Some(w) = f(11) {
        config.avoid_weight = w as f32;
    }
    config.crossing_share = f(12);
    if let Some(l) = a.get(13) {
        config.imitation_loss = match l.as_str() {
            "l1" => sheepdog_crowdmove::train::ImitationLoss::L1,
            "mse" => sheepdog_crowdmove::train::ImitationLoss::Mse,
            _ => panic!("argument 13: the imitation loss is l1 or mse, not {l}"),
        };
    }
    config.checkpoint = Some(out.with_extension("partial.safetensors"));
    let (policy, report) = train_from(None, &config, &mut |done, total, p| {
        eprintln!("{done}/{total} {} success {:.3} collision {:.3} episodes {} loss {:.4} wall {:.0} s", p.phase, p.success, p.collision, p.episodes, p.loss, p.wall_s);
    })
    .expect("training");
    policy.save(&out).expect("saving the weights");
    sheepdog_crowdmove::curve::draw_curve(&report, &out.with_extension("png")).expect("curve");
    std::fs::write(out.with_extension("json"), serde_json::to_string_pretty(&report).unwrap()).expect("report");
    println!(
        "imitation {} samples {:.1} s (collect {:.1} s {:.0}/s, fit {:.1} s {:.0}/s, {} passes); ppo {} samples {:.1} s; total {:.1} s",
        report.imitation_samples, report.imitation_wall_s, report.imitation_collect_s, report.imitation_collect_per_s, report.imitation_fit_s, report.imitation_fit_per_s, report.imitation_fit_passes, report.ppo_samples, report.ppo_wall_s, report.wall_s
    );
}
