//! Diagnosis aid (not a benchmark): why the imitated policy collides.
//! Collects expert-driven samples on training streams (seed A to fit, seed
//! B held out; never the evaluation seed 1000), fits the network and prints
//! the action error (MSE of the mean against the expert's labels) on the
//! fitted and the held-out states, over all samples and over the avoiding
//! ones, beside the error of the free-space command (what the policy would
//! score if it ignored its scans); then a tiny overfit check and closed-loop
//! circle crossings on the tuning seed 7.
//! `cargo run --workspace --example diagnose -- STAGE SAMPLES EPOCHS AVOID_WEIGHT CROSSING_SHARE [OUT.safetensors [OLD.safetensors]]`
//! (one thread; OLD: an earlier policy scored on the same held-out states).
use std::time::Instant;

use candle_core::Tensor;
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use sheepdog_crowdmove::eval::crowdnav;
use sheepdog_crowdmove::expert::PrivilegedExpert;
use sheepdog_crowdmove::inference::CandleController;
use sheepdog_crowdmove::policy::{Policy, AUX, BEAMS, STACK};
use sheepdog_crowdmove::rollout::Envs;
use sheepdog_crowdmove::scenes::CircleCrossing;
use sheepdog_crowdmove::train::{action_error, collect_round, fit_imitation, Dataset};
use sheepdog_crowdmove::world::Kinematics;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| a.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(d);
    let (stage, samples, epochs, avoid_w) = (arg(1, 1.0) as u8, arg(2, 20000.0) as usize, arg(3, 10.0) as usize, arg(4, 0.0) as f32);
    let share = a.get(5).and_then(|s| s.parse::<f64>().ok()).unwrap_or_else(|| sheepdog_crowdmove::scenes::default_crossing_share(stage));
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let expert = PrivilegedExpert::default();
    let mut rng = sheepdog_crowdmove::rng(11);
    let t = Instant::now();
    let mut train = Dataset::default();
    collect_round(None, &mut Envs::with_mix(8, stage, share, 11, 40.0), &expert, 1.0, samples, &mut rng, &mut train).unwrap();
    let mut held = Dataset::default();
    collect_round(None, &mut Envs::with_mix(8, stage, share, 12, 40.0), &expert, 1.0, samples / 4, &mut rng, &mut held).unwrap();
    let avoid_share = train.avoiding.iter().filter(|x| **x).count() as f64 / train.len() as f64;
    println!("collected {} + {} expert samples in {:.1} s; avoiding share {:.3}", train.len(), held.len(), t.elapsed().as_secs_f64(), avoid_share);
    // Which scenes the samples come from: every robot of a world is a
    // sample per step, so robot circles outweigh the one-robot crossings.
    let mut envs = Envs::with_mix(8, stage, share, 11, 40.0);
    let (mut crossing, mut all) = (0usize, 0usize);
    while all < samples.min(6000) {
        let slots = envs.slots();
        let preds: Vec<_> = envs.worlds.iter().map(|w| sheepdog_crowdmove::expert::predict(w, expert.horizon_steps)).collect();
        let actions: Vec<_> = slots.iter().map(|s| expert.action_with(&envs.worlds[s.env], s.robot, &preds[s.env])).collect();
        for s in &slots {
            let w = &envs.worlds[s.env];
            crossing += usize::from(w.robots.len() == 1 && !w.config.humans_see_robots);
        }
        all += slots.len();
        envs.step(&slots, &actions);
    }
    println!("share of samples from blind-pedestrian crossings (the benchmark's scene): {:.3} of {all}", crossing as f64 / all as f64);
    // The free-space command as a "policy": its error is the bar to beat.
    let free = |d: &Dataset| {
        let (mut all, mut av, mut n) = (0.0, 0.0, 0);
        for i in 0..d.len() {
            // aux[1] is the goal bearing: free space turns toward it at the limit.
            let w = (d.aux[AUX * i + 1] / 0.25).clamp(-1.0, 1.0);
            let e = (((1.0 - d.labels[2 * i]).powi(2) + (w - d.labels[2 * i + 1]).powi(2)) / 2.0) as f64;
            all += e;
            if d.avoiding[i] {
                av += e;
                n += 1;
            }
        }
        (all / d.len() as f64, av / n.max(1) as f64)
    };
    println!("free-space command: fitted {:?} held-out {:?}", free(&train), free(&held));
    if let Some(old) = a.get(7) {
        let p = Policy::load(std::path::Path::new(old)).unwrap();
        println!("{old} on the held-out states: (all, avoiding) {:?}", action_error(&p, &held).unwrap());
    }

    // Tiny overfit: 256 states, many steps; a net/loss bug shows here.
    let mut r = sheepdog_crowdmove::rng(3);
    let tiny = train.subset(&(0..256).map(|i| i * (train.len() / 256)).collect::<Vec<_>>());
    let p = Policy::init(&mut r).unwrap();
    let mut opt = AdamW::new(p.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    let t = Instant::now();
    fit_imitation(&p, &mut opt, &tiny, 150, 64, 0.0, &mut r).unwrap();
    println!("overfit 256 states x 150 epochs: mse {:?} ({:.1} s)", action_error(&p, &tiny).unwrap(), t.elapsed().as_secs_f64());

    // Fitting speed: matmul convolutions vs candle's Conv1d, one batch of 256.
    let dev = p.device().clone();
    let b = 256;
    let s = Tensor::from_slice(&train.scans[..b * STACK * BEAMS], (b, STACK, BEAMS), &dev).unwrap();
    let x = Tensor::from_slice(&train.aux[..b * AUX], (b, AUX), &dev).unwrap();
    for round in 0..2 {
        for conv in [false, true] {
            let t = Instant::now();
            for _ in 0..3 {
                let out = if conv { p.forward_conv(&s, &x).unwrap() } else { p.forward(&s, &x).unwrap() };
                let g = out.mean.sqr().unwrap().mean_all().unwrap().backward().unwrap();
                std::hint::black_box(g);
            }
            println!("round {round} {}: {:.0} samples/s forward+backward", if conv { "candle Conv1d" } else { "matmul conv" }, 3.0 * b as f64 / t.elapsed().as_secs_f64());
        }
    }

    // The real fit.
    let mut r = sheepdog_crowdmove::rng(1);
    let p = Policy::init(&mut r).unwrap();
    let mut opt = AdamW::new(p.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    let t = Instant::now();
    for e in 0..epochs {
        let loss = fit_imitation(&p, &mut opt, &train, 1, 256, avoid_w, &mut r).unwrap();
        println!(
            "epoch {e} loss {loss:.4} fitted {:?} held-out {:?} ({:.0} samples/s)",
            action_error(&p, &train).unwrap(),
            action_error(&p, &held).unwrap(),
            ((e + 1) * train.len()) as f64 / t.elapsed().as_secs_f64()
        );
    }
    let sc = CircleCrossing { kinematics: Kinematics::Unicycle, ..Default::default() };
    let rep = crowdnav(&sc, 100, 7, &mut CandleController { policy: &p }, &|| {});
    println!("closed loop, tuning seed 7, 100 crossings: {rep:?}");
    if let Some(out) = a.get(6).filter(|s| *s != "-") {
        p.save(std::path::Path::new(out)).unwrap();
    }
}
