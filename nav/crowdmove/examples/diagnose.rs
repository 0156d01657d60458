//! Diagnosis aid (not a benchmark): why the imitated policy collides.
//! Collects expert-driven samples on training streams (seed A to fit, seed
//! B held out; never the evaluation seed 1000), fits the network and prints
//! the action error (MSE of the mean against the expert's labels) on the
//! fitted and the held-out states, over all samples and over the avoiding
//! ones, beside the error of the free-space command (what the policy would
//! score if it ignored its scans); then a tiny overfit check and closed-loop
//! circle crossings on the tuning seed 7.
//! `cargo run --workspace --example diagnose -- STAGE SAMPLES EPOCHS AVOID_WEIGHT CROSSING_SHARE [OUT.safetensors [OLD.safetensors]]`
//! (one thread; OLD: an earlier policy scored on the same held-out states;
//! with EPOCHS 0 also its closed loop on seed 7, and nothing is fitted).
use std::time::Instant;

use candle_core::Tensor;
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use sheepdog_crowdmove::eval::crowdnav;
use sheepdog_crowdmove::expert::PrivilegedExpert;
use sheepdog_crowdmove::inference::CandleController;
use sheepdog_crowdmove::policy::{Policy, AUX, BEAMS, STACK};
use sheepdog_crowdmove::rollout::Envs;
use sheepdog_crowdmove::scenes::CircleCrossing;
use sheepdog_crowdmove::train::{action_error, collect_round, fit_imitation, Dataset, ImitationLoss};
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
        // The same states with every beam free: how much the scans matter to it.
        let mut blind = held.clone();
        blind.scans.iter_mut().for_each(|x| *x = 0.5);
        println!("{old} on the same states with empty scans: {:?}", action_error(&p, &blind).unwrap());
        if epochs == 0 {
            let sc = CircleCrossing { kinematics: Kinematics::Unicycle, ..Default::default() };
            println!("{old}, closed loop, tuning seed 7, 100 crossings: {:?}", crowdnav(&sc, 100, 7, &mut CandleController { policy: &p }, &|| {}));
        }
    }
    if epochs == 0 {
        return; // EPOCHS 0: only the data and the given policy
    }
    if stage == 0 {
        // STAGE 0: the expert knowing only the pedestrians within a range
        // (what the policy's scan can show it), closed loop on seed 7.
        let sc = CircleCrossing { kinematics: Kinematics::Unicycle, ..Default::default() };
        if let Some(old) = a.get(7) {
            critical_states(&Policy::load(std::path::Path::new(old)).unwrap(), &expert, &sc);
            return;
        }
        chatter(&expert, &sc);
        for range in [f64::INFINITY, 8.0, 6.0, 4.0, 3.0] {
            let mut c = RangeLimited { expert: PrivilegedExpert::default(), range_m: range };
            println!("expert seeing pedestrians within {range} m, seed 7, 100 crossings: {:?}", crowdnav(&sc, 100, 7, &mut c, &|| {}));
        }
        return;
    }

    // Tiny overfit: 256 states, many steps; a net/loss bug shows here.
    let mut r = sheepdog_crowdmove::rng(3);
    let tiny = train.subset(&(0..256).map(|i| i * (train.len() / 256)).collect::<Vec<_>>());
    let p = Policy::init(&mut r).unwrap();
    let mut opt = AdamW::new(p.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    let t = Instant::now();
    fit_imitation(&p, &mut opt, &tiny, 150, 64, 0.0, ImitationLoss::Mse, &mut r).unwrap();
    println!("overfit 256 states x 150 epochs: mse {:?} ({:.1} s)", action_error(&p, &tiny).unwrap(), t.elapsed().as_secs_f64());

    // Fitting speed, one batch of 256, forward and backward.
    let dev = p.device().clone();
    let b = 256;
    let s = Tensor::from_slice(&train.scans[..b * STACK * BEAMS], (b, STACK, BEAMS), &dev).unwrap();
    let x = Tensor::from_slice(&train.aux[..b * AUX], (b, AUX), &dev).unwrap();
    let t = Instant::now();
    for _ in 0..3 {
        let g = p.forward(&s, &x).unwrap().mean.sqr().unwrap().mean_all().unwrap().backward().unwrap();
        std::hint::black_box(g);
    }
    println!("{:.0} samples/s forward+backward", 3.0 * b as f64 / t.elapsed().as_secs_f64());

    // The real fit.
    let mut r = sheepdog_crowdmove::rng(1);
    let p = Policy::init(&mut r).unwrap();
    let mut opt = AdamW::new(p.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    let t = Instant::now();
    for e in 0..epochs {
        let loss = fit_imitation(&p, &mut opt, &train, 1, 256, avoid_w, ImitationLoss::Mse, &mut r).unwrap();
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

/// The privileged expert blind to the pedestrians beyond `range_m` at the
/// moment of deciding.
struct RangeLimited {
    expert: PrivilegedExpert,
    range_m: f64,
}

impl sheepdog_crowdmove::controller::Controller for RangeLimited {
    fn actions(&mut self, world: &sheepdog_crowdmove::world::World) -> Vec<sheepdog_crowdmove::world::Action> {
        let mut pred = sheepdog_crowdmove::expert::predict(world, self.expert.horizon_steps);
        let me = world.robots[0].pos;
        let keep: Vec<bool> = pred.humans[0].iter().map(|p| ((p[0] - me[0]).powi(2) + (p[1] - me[1]).powi(2)).sqrt() <= self.range_m).collect();
        for step in &mut pred.humans {
            *step = step.iter().zip(&keep).filter(|(_, k)| **k).map(|(p, _)| *p).collect();
        }
        pred.human_radius = pred.human_radius.iter().zip(&keep).filter(|(_, k)| **k).map(|(r, _)| *r).collect();
        vec![self.expert.action_with(world, 0, &pred)]
    }
}

/// The student drives 100 crossings of seed 7; at every step the expert
/// labels the state. Prints the student's error on the steps far from and
/// just before (last 1 s of) its collisions, and how often there the
/// expert stops or turns hard while the student does not.
fn critical_states(p: &Policy, expert: &PrivilegedExpert, sc: &CircleCrossing) {
    use sheepdog_crowdmove::controller::Controller;
    let config = sheepdog_crowdmove::world::WorldConfig::default();
    let mut student = CandleController { policy: p };
    let (mut far, mut near) = (Vec::new(), Vec::new());
    for k in 0..100u64 {
        let mut rng = sheepdog_crowdmove::rng(sheepdog_crowdmove::eval::eval_stream(7, k));
        let mut world = sc.build(&mut rng, &config);
        let mut log: Vec<([f32; 2], [f32; 2])> = Vec::new();
        let mut collided = false;
        while !world.all_done() && world.time_s < sc.time_limit_s - 1e-9 {
            let pred = sheepdog_crowdmove::expert::predict(&world, expert.horizon_steps);
            let e = match expert.action_with(&world, 0, &pred) {
                sheepdog_crowdmove::world::Action::Unicycle { v, w } => [v as f32, w as f32],
                _ => [0.0, 0.0],
            };
            let acts = student.actions(&world);
            let s = match acts[0] {
                sheepdog_crowdmove::world::Action::Unicycle { v, w } => [v as f32, w as f32],
                _ => [0.0, 0.0],
            };
            log.push((s, e));
            let out = world.step(&acts);
            collided |= out[0].collided;
        }
        let cut = if collided { log.len().saturating_sub(4) } else { log.len() };
        far.extend_from_slice(&log[..cut]);
        near.extend_from_slice(&log[cut..]);
    }
    let summary = |name: &str, x: &[([f32; 2], [f32; 2])]| {
        let n = x.len().max(1) as f32;
        let mse = x.iter().map(|(s, e)| ((s[0] - e[0]).powi(2) + (s[1] - e[1]).powi(2)) / 2.0).sum::<f32>() / n;
        let stop_missed = x.iter().filter(|(s, e)| e[0] <= 0.25 && s[0] > 0.5).count() as f32 / n;
        let expert_stops = x.iter().filter(|(_, e)| e[0] <= 0.25).count() as f32 / n;
        let turn_missed = x.iter().filter(|(s, e)| e[1].abs() > 0.5 && (s[1] * e[1] < 0.0 || s[1].abs() < 0.2)).count() as f32 / n;
        let expert_turns = x.iter().filter(|(_, e)| e[1].abs() > 0.5).count() as f32 / n;
        let mean_s = x.iter().fold([0.0f32; 2], |a, (s, _)| [a[0] + s[0] / n, a[1] + s[1].abs() / n]);
        let mean_e = x.iter().fold([0.0f32; 2], |a, (_, e)| [a[0] + e[0] / n, a[1] + e[1].abs() / n]);
        println!("{name}: {} steps, mse {mse:.3}; expert stops (v<=0.25) {expert_stops:.2}, of all steps student at v>0.5 there {stop_missed:.2}; expert turns hard {expert_turns:.2}, student not or the other way {turn_missed:.2}; mean v, |w| student {mean_s:.2?} expert {mean_e:.2?}", x.len());
    };
    summary("steps before the last 1 s of collided episodes (and all of the others)", &far);
    summary("last 1 s before each collision", &near);
}

/// How often the expert's own yaw rate flips between the two limits from
/// one step to the next on its crossings of seed 7: labels that zigzag.
pub fn chatter(expert: &PrivilegedExpert, sc: &CircleCrossing) {
    use sheepdog_crowdmove::controller::Controller;
    let config = sheepdog_crowdmove::world::WorldConfig::default();
    let mut e = expert.clone();
    let (mut steps, mut hard, mut flips) = (0usize, 0usize, 0usize);
    for k in 0..100u64 {
        let mut rng = sheepdog_crowdmove::rng(sheepdog_crowdmove::eval::eval_stream(7, k));
        let mut world = sc.build(&mut rng, &config);
        let mut last = 0.0f64;
        while !world.all_done() && world.time_s < sc.time_limit_s - 1e-9 {
            let acts = e.actions(&world);
            let sheepdog_crowdmove::world::Action::Unicycle { w, .. } = acts[0] else { break };
            steps += 1;
            hard += usize::from(w.abs() > 0.5);
            flips += usize::from(w.abs() > 0.5 && last.abs() > 0.5 && w * last < 0.0);
            last = w;
            world.step(&acts);
        }
    }
    println!("expert on its own crossings (seed 7): {steps} steps, |w| > 0.5 in {:.2}, flips from one limit to the other in {:.2} of the steps", hard as f64 / steps as f64, flips as f64 / steps as f64);
}
