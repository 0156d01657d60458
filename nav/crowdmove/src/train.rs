//! Training: imitation of the privileged expert ([`crate::expert`]: it sees
//! every agent's true state, the student only its scans; DAgger: the student
//! drives more and more of the steps, the expert labels every one), then PPO on the
//! published reward with many robots sharing the policy. Everything random
//! comes from the run's seed, so a seed fixes the result.

use std::time::Instant;

use candle_core::{Tensor, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::expert::{predict, PrivilegedExpert, Prediction};
use crate::error::Result;
use crate::policy::{log_prob, Policy, AUX, BEAMS, STACK};
use crate::rollout::{normal, Envs, Slot};
use crate::world::Action;

#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainConfig {
    /// 1: few agents in open circles; 2: more agents, obstacles, corridors.
    pub stage: u8,
    /// PPO environment samples (robot steps).
    pub steps: usize,
    pub seed: u64,
    pub envs: usize,
    /// Steps per world per PPO rollout.
    pub horizon: usize,
    pub epochs: usize,
    pub minibatch: usize,
    pub lr: f64,
    pub gamma: f64,
    pub lambda: f64,
    pub clip: f64,
    pub entropy_coef: f64,
    pub value_coef: f64,
    /// Imitation samples per DAgger round (0 skips imitation).
    pub imitation_samples: usize,
    pub imitation_rounds: usize,
    pub imitation_epochs: usize,
    pub imitation_lr: f64,
    /// The imitation learning rate of the last round (geometric steps from
    /// `imitation_lr` over the rounds).
    pub imitation_lr_end: f64,
    /// Extra loss weight of the samples where the expert does not do what
    /// it would in free space (it slows or turns away for someone): they
    /// are a small share of the steps but the whole point of the policy.
    pub avoid_weight: f32,
    /// The imitation loss between the policy's mean and the expert's command.
    pub imitation_loss: ImitationLoss,
    /// Share of the training scenes that are circle crossings (None: the
    /// stage's default, [`crate::scenes::default_crossing_share`]).
    pub crossing_share: Option<f64>,
    /// The log standard deviation PPO starts from after imitation.
    pub ppo_log_std: f32,
    pub time_limit_s: f64,
    /// Where the weights are saved after every imitation round (so a run
    /// cut short still leaves its latest policy).
    #[serde(skip)]
    pub checkpoint: Option<std::path::PathBuf>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            stage: 1,
            steps: 100_000,
            seed: 1,
            envs: 8,
            horizon: 64,
            epochs: 3,
            minibatch: 256,
            lr: 1e-4,
            gamma: 0.99,
            lambda: 0.95,
            clip: 0.1,
            entropy_coef: 1e-3,
            value_coef: 0.2,
            imitation_samples: 6000,
            imitation_rounds: 4,
            imitation_epochs: 4,
            imitation_lr: 1e-3,
            imitation_lr_end: 1e-3,
            avoid_weight: 0.0,
            imitation_loss: ImitationLoss::Mse,
            crossing_share: None,
            ppo_log_std: -1.6,
            time_limit_s: 40.0,
            checkpoint: None,
        }
    }
}

/// How imitation compares the policy's mean with the expert's command.
///
/// The expert's commands are nearly bang-bang (its yaw rate is at the
/// +-1 rad/s limit in most steps, it either keeps its speed or stops) and
/// which way it turns flips with small changes of the scene that three
/// scans hardly show. Squared error fits the mean of such labels: a yaw
/// rate near 0 between "pass left" and "pass right", a speed between "go"
/// and "stop", which drives the student straight into the pedestrian.
/// Absolute error fits their median: the command most of the similar
/// states got, one side or the other.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum ImitationLoss {
    /// Mean squared error (fits the mean of the labels).
    Mse,
    /// Mean absolute error (fits their median).
    L1,
}

impl TrainConfig {
    /// The crossing share of `stage`'s scenes in this run.
    pub fn share(&self, stage: u8) -> f64 {
        self.crossing_share.unwrap_or_else(|| crate::scenes::default_crossing_share(stage))
    }
}

/// One point of the learning curve.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CurvePoint {
    pub phase: &'static str,
    /// Samples seen so far (imitation and PPO together).
    pub samples: usize,
    pub wall_s: f64,
    /// Of the robot-episodes that ended in this interval.
    pub success: f64,
    pub collision: f64,
    pub episodes: usize,
    pub loss: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainReport {
    pub config: TrainConfig,
    pub curve: Vec<CurvePoint>,
    pub imitation_samples: usize,
    pub imitation_wall_s: f64,
    /// Of the imitation's wall time: stepping the worlds and labelling by
    /// the expert, and fitting the network.
    pub imitation_collect_s: f64,
    pub imitation_fit_s: f64,
    /// Samples passed through the network in the imitation's fitting
    /// (epochs x the aggregated data set, summed over the rounds).
    pub imitation_fit_passes: usize,
    /// Imitation samples collected per second of collection.
    pub imitation_collect_per_s: f64,
    /// Fitting throughput, samples (forward + backward) per second.
    pub imitation_fit_per_s: f64,
    pub ppo_samples: usize,
    pub ppo_wall_s: f64,
    pub wall_s: f64,
    /// PPO environment samples per second, collection and updates together.
    pub ppo_samples_per_s: f64,
}

/// Trains from the seed; `progress(done, total, point)` after every round.
pub fn train(config: &TrainConfig, progress: &mut dyn FnMut(usize, usize, &CurvePoint)) -> Result<(Policy, TrainReport)> {
    train_from(None, config, progress)
}

/// Trains `init` further (a stage-1 policy for stage 2), or fresh weights.
pub fn train_from(init: Option<Policy>, config: &TrainConfig, progress: &mut dyn FnMut(usize, usize, &CurvePoint)) -> Result<(Policy, TrainReport)> {
    let start = Instant::now();
    let mut rng = crate::rng(config.seed);
    let fresh = Policy::init(&mut rng)?;
    let policy = init.unwrap_or(fresh);
    let mut curve = Vec::new();
    let total = config.imitation_samples * config.imitation_rounds + config.steps;
    let mut done = 0;
    let mut im = ImitationTimes::default();
    if config.imitation_samples > 0 {
        im = imitate(&policy, config, &mut rng, &mut curve, &mut done, total, &start, progress)?;
        set_log_std(&policy, config.ppo_log_std)?;
    }
    let imitation_wall_s = start.elapsed().as_secs_f64();
    let imitation_done = done;
    ppo(&policy, config, &mut rng, &mut curve, &mut done, total, &start, progress)?;
    let wall_s = start.elapsed().as_secs_f64();
    let ppo_wall_s = wall_s - imitation_wall_s;
    let ppo_samples = done - imitation_done;
    let report = TrainReport {
        config: config.clone(),
        curve,
        imitation_samples: imitation_done,
        imitation_wall_s,
        imitation_collect_s: im.collect_s,
        imitation_fit_s: im.fit_s,
        imitation_fit_passes: im.fit_passes,
        imitation_collect_per_s: imitation_done as f64 / im.collect_s.max(1e-9),
        imitation_fit_per_s: im.fit_passes as f64 / im.fit_s.max(1e-9),
        ppo_samples,
        ppo_wall_s,
        wall_s,
        ppo_samples_per_s: ppo_samples as f64 / ppo_wall_s.max(1e-9),
    };
    Ok((policy, report))
}

fn set_log_std(policy: &Policy, value: f32) -> Result<()> {
    if let Some((_, v)) = policy.vars.iter().find(|(n, _)| n == "log_std") {
        v.set(&Tensor::from_vec(vec![value; 2], 2, policy.device())?)?;
    }
    Ok(())
}

fn clip_action(a: [f32; 2]) -> Action {
    Action::Unicycle { v: a[0].clamp(0.0, 1.0) as f64, w: a[1].clamp(-1.0, 1.0) as f64 }
}

/// The expert's (forward speed, yaw rate) for a slot, given its world's prediction.
fn expert_label(envs: &Envs, expert: &PrivilegedExpert, pred: &Prediction, s: &Slot) -> [f32; 2] {
    match expert.action_with(&envs.worlds[s.env], s.robot, pred) {
        Action::Unicycle { v, w } => [v.clamp(0.0, 1.0) as f32, w.clamp(-1.0, 1.0) as f32],
        Action::Holonomic { .. } => [0.0, 0.0],
    }
}

/// Where the imitation's time went.
#[derive(Default)]
struct ImitationTimes {
    collect_s: f64,
    fit_s: f64,
    fit_passes: usize,
}

/// Imitation samples: observations, the expert's labels and loss weights.
#[derive(Default, Clone)]
pub struct Dataset {
    /// `len x 1536`.
    pub scans: Vec<f32>,
    /// `len x 4`.
    pub aux: Vec<f32>,
    /// `len x 2`: the expert's (forward speed, yaw rate), clipped.
    pub labels: Vec<f32>,
    /// Whether the expert's command differs from its free-space one.
    pub avoiding: Vec<bool>,
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.avoiding.len()
    }

    pub fn is_empty(&self) -> bool {
        self.avoiding.is_empty()
    }

    /// The samples at `idx` as a new data set.
    pub fn subset(&self, idx: &[usize]) -> Dataset {
        let (scans, aux) = gather(&self.scans, &self.aux, idx);
        Dataset { scans, aux, labels: idx.iter().flat_map(|&i| [self.labels[2 * i], self.labels[2 * i + 1]]).collect(), avoiding: idx.iter().map(|&i| self.avoiding[i]).collect() }
    }
}

/// What the expert commands with nobody about: full speed, turning toward
/// the goal at the yaw-rate limit. A label that differs from it (by more
/// than a slight slowing or turn) is an avoiding action.
pub fn free_space_label(world: &crate::world::World, i: usize) -> [f32; 2] {
    let r = &world.robots[i];
    let d = crate::geometry::sub(r.goal, r.pos);
    let w = (crate::geometry::wrap_angle(d[1].atan2(d[0]) - r.yaw) / world.config.dt).clamp(-r.w_max, r.w_max);
    [r.v_max.clamp(0.0, 1.0) as f32, w.clamp(-1.0, 1.0) as f32]
}

fn is_avoiding(label: [f32; 2], free: [f32; 2]) -> bool {
    (label[0] - free[0]).abs() > 0.2 || (label[1] - free[1]).abs() > 0.25
}

/// One DAgger round's collection: `samples` robot steps in `envs`, each
/// labelled by the expert in the state the mix drove to; the expert's
/// command is executed with probability `beta`, the student's otherwise
/// (`policy` None: the expert drives).
pub fn collect_round(policy: Option<&Policy>, envs: &mut Envs, expert: &PrivilegedExpert, beta: f64, samples: usize, rng: &mut ChaCha8Rng, data: &mut Dataset) -> Result<usize> {
    let mut collected = 0;
    while collected < samples {
        let slots = envs.slots();
        let (s, a) = envs.observe(&slots);
        let student = match policy {
            Some(p) if beta < 1.0 => p.forward_host(&s, &a)?.0,
            _ => vec![[0.0; 2]; slots.len()],
        };
        // One prediction of the other agents per world, shared by its robots.
        let preds: Vec<Prediction> = envs.worlds.iter().map(|w| predict(w, expert.horizon_steps)).collect();
        let mut actions = Vec::with_capacity(slots.len());
        for (k, slot) in slots.iter().enumerate() {
            let label = expert_label(envs, expert, &preds[slot.env], slot);
            data.labels.extend_from_slice(&label);
            data.avoiding.push(is_avoiding(label, free_space_label(&envs.worlds[slot.env], slot.robot)));
            actions.push(clip_action(if rng.gen::<f64>() < beta { label } else { student[k] }));
        }
        data.scans.extend_from_slice(&s);
        data.aux.extend_from_slice(&a);
        collected += slots.len();
        envs.step(&slots, &actions);
    }
    Ok(collected)
}

#[allow(clippy::too_many_arguments)]
fn imitate(policy: &Policy, config: &TrainConfig, rng: &mut ChaCha8Rng, curve: &mut Vec<CurvePoint>, done: &mut usize, total: usize, start: &Instant, progress: &mut dyn FnMut(usize, usize, &CurvePoint)) -> Result<ImitationTimes> {
    let mut times = ImitationTimes::default();
    let expert = PrivilegedExpert::default();
    // The paper's two stages: with --stage 2 the first half of the rounds
    // run stage-1 scenes (fewer agents), the rest the harder mixed ones.
    let stage_of = |round: usize| if config.stage >= 2 && round >= config.imitation_rounds / 2 { 2 } else { 1 };
    let mut envs = Envs::with_mix(config.envs, stage_of(0), config.share(stage_of(0)), config.seed, config.time_limit_s);
    let mut opt = AdamW::new(policy.trainable(), ParamsAdamW { lr: config.imitation_lr, weight_decay: 0.0, ..Default::default() })?;
    let mut data = Dataset::default();
    for round in 0..config.imitation_rounds {
        // The expert drives everything in the first round, then less and less.
        let beta = 0.5f64.powi(round as i32);
        if stage_of(round) != envs.stage {
            envs = Envs::with_mix(config.envs, stage_of(round), config.share(stage_of(round)), config.seed ^ 0x5354_4732, config.time_limit_s);
        }
        let frac = if config.imitation_rounds > 1 { round as f64 / (config.imitation_rounds - 1) as f64 } else { 0.0 };
        opt.set_learning_rate(config.imitation_lr * (config.imitation_lr_end / config.imitation_lr).powf(frac));
        let t_collect = Instant::now();
        let collected = collect_round(Some(policy), &mut envs, &expert, beta, config.imitation_samples, rng, &mut data)?;
        *done += collected;
        times.collect_s += t_collect.elapsed().as_secs_f64();
        let t_fit = Instant::now();
        let loss = fit_imitation(policy, &mut opt, &data, config.imitation_epochs, config.minibatch, config.avoid_weight, config.imitation_loss, rng)?;
        times.fit_s += t_fit.elapsed().as_secs_f64();
        times.fit_passes += config.imitation_epochs * data.len();
        if let Some(path) = &config.checkpoint {
            policy.save(path)?;
        }
        let (arr, col, tout) = envs.take_stats();
        let point = curve_point("imitation", *done, start, arr, col, tout, loss);
        progress(*done, total, &point);
        curve.push(point);
    }
    Ok(times)
}

/// Epochs of the (weighted) imitation loss between the policy's mean and
/// the labels; returns the last epoch's mean loss.
#[allow(clippy::too_many_arguments)]
pub fn fit_imitation(policy: &Policy, opt: &mut AdamW, data: &Dataset, epochs: usize, minibatch: usize, avoid_weight: f32, loss_kind: ImitationLoss, rng: &mut ChaCha8Rng) -> Result<f64> {
    let n = data.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut last = 0.0;
    let dev = policy.device().clone();
    for _ in 0..epochs {
        order.shuffle(rng);
        let (mut sum, mut batches) = (0.0, 0);
        for chunk in order.chunks(minibatch.max(1)) {
            let (s, a) = gather(&data.scans, &data.aux, chunk);
            let l: Vec<f32> = chunk.iter().flat_map(|&i| [data.labels[2 * i], data.labels[2 * i + 1]]).collect();
            let out = policy.forward(&Tensor::from_vec(s, (chunk.len(), STACK, BEAMS), &dev)?, &Tensor::from_vec(a, (chunk.len(), AUX), &dev)?)?;
            let diff = (out.mean - Tensor::from_vec(l, (chunk.len(), 2), &dev)?)?;
            let err = match loss_kind {
                ImitationLoss::Mse => diff.sqr()?,
                ImitationLoss::L1 => diff.abs()?,
            };
            let loss = if avoid_weight > 0.0 {
                let w: Vec<f32> = chunk.iter().map(|&i| 1.0 + if data.avoiding[i] { avoid_weight } else { 0.0 }).collect();
                let total: f32 = w.iter().sum();
                let w = Tensor::from_vec(w, (chunk.len(), 1), &dev)?;
                (err.broadcast_mul(&w)?.sum_all()? / (2.0 * total as f64))?
            } else {
                err.mean_all()?
            };
            opt.backward_step(&loss)?;
            sum += loss.to_scalar::<f32>()? as f64;
            batches += 1;
        }
        last = sum / batches.max(1) as f64;
    }
    Ok(last)
}

/// Mean-squared error of the policy's mean against the labels of `data`,
/// over all samples and over the avoiding ones (no gradient).
pub fn action_error(policy: &Policy, data: &Dataset) -> Result<(f64, f64)> {
    let (mut all, mut avoid, mut n_avoid) = (0.0, 0.0, 0usize);
    let per = STACK * BEAMS;
    for start in (0..data.len()).step_by(512) {
        let end = (start + 512).min(data.len());
        let (mean, _, _) = policy.forward_host(&data.scans[start * per..end * per], &data.aux[start * AUX..end * AUX])?;
        for (k, m) in mean.iter().enumerate() {
            let i = start + k;
            let e = ((m[0] - data.labels[2 * i]).powi(2) + (m[1] - data.labels[2 * i + 1]).powi(2)) as f64 / 2.0;
            all += e;
            if data.avoiding[i] {
                avoid += e;
                n_avoid += 1;
            }
        }
    }
    Ok((all / data.len().max(1) as f64, avoid / n_avoid.max(1) as f64))
}

fn gather(scans: &[f32], aux: &[f32], idx: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let per = STACK * BEAMS;
    let mut s = Vec::with_capacity(idx.len() * per);
    let mut a = Vec::with_capacity(idx.len() * AUX);
    for &i in idx {
        s.extend_from_slice(&scans[i * per..(i + 1) * per]);
        a.extend_from_slice(&aux[i * AUX..(i + 1) * AUX]);
    }
    (s, a)
}

fn curve_point(phase: &'static str, samples: usize, start: &Instant, arrived: usize, collided: usize, timeout: usize, loss: f64) -> CurvePoint {
    let episodes = arrived + collided + timeout;
    let n = episodes.max(1) as f64;
    CurvePoint { phase, samples, wall_s: start.elapsed().as_secs_f64(), success: arrived as f64 / n, collision: collided as f64 / n, episodes, loss }
}

/// One PPO rollout's samples.
#[derive(Default)]
struct Batch {
    scans: Vec<f32>,
    aux: Vec<f32>,
    actions: Vec<f32>,
    logp: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
}

#[allow(clippy::too_many_arguments)]
fn ppo(policy: &Policy, config: &TrainConfig, rng: &mut ChaCha8Rng, curve: &mut Vec<CurvePoint>, done: &mut usize, total: usize, start: &Instant, progress: &mut dyn FnMut(usize, usize, &CurvePoint)) -> Result<()> {
    let mut envs = Envs::with_mix(config.envs, config.stage.max(1), config.share(config.stage.max(1)), config.seed ^ 0x5050, config.time_limit_s);
    let mut opt = AdamW::new(policy.trainable(), ParamsAdamW { lr: config.lr, weight_decay: 0.0, ..Default::default() })?;
    let mut ppo_done = 0;
    let mut first = true;
    while ppo_done < config.steps {
        let batch = collect(policy, &mut envs, config, rng)?;
        let n = batch.logp.len();
        ppo_done += n;
        *done += n;
        // The first update fits the value head alone: the critic starts
        // random, and its advantages would undo the imitation.
        let loss = update(policy, &mut opt, &batch, config, rng, first)?;
        first = false;
        let (arr, col, tout) = envs.take_stats();
        let point = curve_point("ppo", *done, start, arr, col, tout, loss);
        progress(*done, total, &point);
        curve.push(point);
    }
    Ok(())
}

/// Open trajectory of one robot-episode: sample indices, rewards, values.
#[derive(Default)]
struct Traj {
    idx: Vec<usize>,
    rewards: Vec<f32>,
    values: Vec<f32>,
}

fn collect(policy: &Policy, envs: &mut Envs, config: &TrainConfig, rng: &mut ChaCha8Rng) -> Result<Batch> {
    let mut b = Batch::default();
    let mut open: std::collections::BTreeMap<usize, Traj> = Default::default();
    let mut closed: Vec<(Traj, f32)> = Vec::new();
    for _ in 0..config.horizon {
        let slots = envs.slots();
        let (s, a) = envs.observe(&slots);
        let (mean, value, log_std) = policy.forward_host(&s, &a)?;
        let std = [log_std[0].exp(), log_std[1].exp()];
        let mut actions = Vec::with_capacity(slots.len());
        for (k, slot) in slots.iter().enumerate() {
            let act = [mean[k][0] + std[0] * normal(rng), mean[k][1] + std[1] * normal(rng)];
            let lp: f32 = (0..2).map(|d| -0.5 * ((act[d] - mean[k][d]) / std[d]).powi(2) - log_std[d] - 0.5 * (std::f32::consts::TAU).ln()).sum();
            let i = b.logp.len();
            b.actions.extend_from_slice(&act);
            b.logp.push(lp);
            let t = open.entry(slot.episode).or_default();
            t.idx.push(i);
            t.values.push(value[k]);
            actions.push(clip_action(act));
        }
        b.scans.extend_from_slice(&s);
        b.aux.extend_from_slice(&a);
        let trans = envs.step(&slots, &actions);
        for (slot, tr) in slots.iter().zip(&trans) {
            let Some(t) = open.get_mut(&slot.episode) else { continue };
            t.rewards.push(tr.reward);
            if tr.terminal || tr.truncated {
                let last_v = if tr.terminal { 0.0 } else { t.values.last().copied().unwrap_or(0.0) };
                if let Some(t) = open.remove(&slot.episode) {
                    closed.push((t, last_v));
                }
            }
        }
    }
    // Cut the still-open trajectories, bootstrapping from the value now.
    let slots = envs.slots();
    let (s, a) = envs.observe(&slots);
    let values = if slots.is_empty() { Vec::new() } else { policy.forward_host(&s, &a)?.1 };
    for (slot, v) in slots.iter().zip(values) {
        if let Some(t) = open.remove(&slot.episode) {
            closed.push((t, v));
        }
    }
    closed.extend(open.into_values().map(|t| (t, 0.0)));
    let n = b.logp.len();
    b.adv = vec![0.0; n];
    b.ret = vec![0.0; n];
    for (t, bootstrap) in &closed {
        gae(t, *bootstrap, config, &mut b.adv, &mut b.ret);
    }
    Ok(b)
}

/// Generalised advantage estimation over one trajectory.
fn gae(t: &Traj, bootstrap: f32, config: &TrainConfig, adv: &mut [f32], ret: &mut [f32]) {
    let (g, l) = (config.gamma as f32, config.lambda as f32);
    let mut next_v = bootstrap;
    let mut acc = 0.0;
    for k in (0..t.idx.len().min(t.rewards.len())).rev() {
        let delta = t.rewards[k] + g * next_v - t.values[k];
        acc = delta + g * l * acc;
        adv[t.idx[k]] = acc;
        ret[t.idx[k]] = acc + t.values[k];
        next_v = t.values[k];
    }
}

fn update(policy: &Policy, opt: &mut AdamW, b: &Batch, config: &TrainConfig, rng: &mut ChaCha8Rng, value_only: bool) -> Result<f64> {
    let n = b.logp.len();
    let mean_adv = b.adv.iter().sum::<f32>() / n.max(1) as f32;
    let std_adv = (b.adv.iter().map(|a| (a - mean_adv).powi(2)).sum::<f32>() / n.max(1) as f32).sqrt().max(1e-6);
    let mut order: Vec<usize> = (0..n).collect();
    let dev = policy.device().clone();
    let mut last = 0.0;
    for _ in 0..config.epochs {
        order.shuffle(rng);
        let (mut sum, mut count) = (0.0, 0);
        for chunk in order.chunks(config.minibatch) {
            let m = chunk.len();
            let (s, a) = gather(&b.scans, &b.aux, chunk);
            let pick = |v: &[f32]| chunk.iter().map(|&i| v[i]).collect::<Vec<f32>>();
            let acts: Vec<f32> = chunk.iter().flat_map(|&i| [b.actions[2 * i], b.actions[2 * i + 1]]).collect();
            let adv: Vec<f32> = chunk.iter().map(|&i| (b.adv[i] - mean_adv) / std_adv).collect();
            let out = policy.forward(&Tensor::from_vec(s, (m, STACK, BEAMS), &dev)?, &Tensor::from_vec(a, (m, AUX), &dev)?)?;
            let value_loss = (out.value - Tensor::from_vec(pick(&b.ret), m, &dev)?)?.sqr()?.mean_all()?;
            let loss = if value_only {
                (value_loss * config.value_coef)?
            } else {
                let lp = log_prob(&out.mean, &out.log_std, &Tensor::from_vec(acts, (m, 2), &dev)?)?;
                let ratio = (lp - Tensor::from_vec(pick(&b.logp), m, &dev)?)?.exp()?;
                let adv = Tensor::from_vec(adv, m, &dev)?;
                let s1 = (&ratio * &adv)?;
                let s2 = (ratio.clamp(1.0 - config.clip, 1.0 + config.clip)? * &adv)?;
                let policy_loss = s1.minimum(&s2)?.mean_all()?.neg()?;
                let entropy = out.log_std.sum(D::Minus1)?;
                ((policy_loss + (value_loss * config.value_coef)?)? - (entropy * config.entropy_coef)?)?
            };
            opt.backward_step(&loss)?;
            sum += loss.to_scalar::<f32>()? as f64;
            count += 1;
        }
        last = sum / count.max(1) as f64;
    }
    Ok(last)
}
