//! Choosing F-RVO's settings on data, and the honest score of that choice.
//!
//! [`tune`] is coordinate descent over [`knobs`] on the mean F-RVO ADE of the
//! scenes it is given. [`leave_one_scene_out`] is the reported protocol: for
//! every ETH/UCY scene, tune on the other four starting from
//! [`PredictConfig::untuned`], then score the held-out scene once with what
//! was chosen (F-RVO, the ablations of that configuration, and constant
//! velocity). No figure of the report has seen its own scene during tuning.
//! The shipped defaults ([`PredictConfig::default`]) are what [`tune`] chooses
//! on all five scenes: for deployment only, never a reported score.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::eval_predict::{score, Metrics, PredictConfig, Window};

type Setter = fn(&mut PredictConfig, f64);

/// The tunable settings and the values the tuner tries for each.
pub fn knobs() -> Vec<(&'static str, Vec<f64>, Setter)> {
    vec![
        ("history.preferred_window", vec![1.0, 2.0, 3.0, 4.0, 5.0, 7.0], |c, v| c.history.preferred_window = v as usize),
        ("history.preferred_decay", vec![0.4, 0.55, 0.7, 0.85, 1.0], |c, v| c.history.preferred_decay = v),
        ("history.stand_speed_mps", vec![0.0, 0.05, 0.1, 0.2], |c, v| c.history.stand_speed_mps = v),
        ("history.speed_prior_weight", vec![0.0, 0.25, 0.5, 0.75], |c, v| c.history.speed_prior_weight = v),
        ("history.speed_prior_mps", vec![1.0, 1.15, 1.3, 1.45], |c, v| c.history.speed_prior_mps = v),
        ("history.speed_prior_min_mps", vec![0.5, 1.0, 1.3, 1.6], |c, v| c.history.speed_prior_min_mps = v),
        ("history.slow_follow_mps", vec![0.0, 0.3, 0.5, 0.7], |c, v| c.history.slow_follow_mps = v),
        ("history.slow_follow_min_cos", vec![-1.0, 0.5, 0.8, 0.95], |c, v| c.history.slow_follow_min_cos = v),
        ("history.smooth_track_roughness", vec![0.0, 0.05, 0.1, 0.15, 0.2, 0.3], |c, v| c.history.smooth_track_roughness = v),
        ("frvo.relaxation_time_s", vec![0.0, 0.5, 1.0, 2.0, 4.0], |c, v| c.frvo.relaxation_time_s = v),
        ("frvo.neighbor_range_m", vec![1.0, 2.0, 3.0, 5.0], |c, v| c.frvo.neighbor_range_m = v),
        ("frvo.time_horizon_s", vec![0.5, 1.0, 2.0, 3.0], |c, v| c.frvo.time_horizon_s = v),
        ("frvo.personal_space_m", vec![-0.2, -0.1, 0.0, 0.1], |c, v| c.frvo.personal_space_m = v),
        ("frvo.accepted_closeness", vec![0.0, 0.8, 0.95], |c, v| c.frvo.accepted_closeness = v),
        ("frvo.front_half_angle_rad", vec![1.2, std::f64::consts::FRAC_PI_2, std::f64::consts::PI], |c, v| c.frvo.front_half_angle_rad = v),
        ("group_weight", vec![0.0, 0.5, 1.0], |c, v| c.group_weight = v),
        ("group_radius_m", vec![1.0, 1.5, 2.0], |c, v| c.group_radius_m = v),
        ("group_max_angle_rad", vec![0.3, 0.5, 0.8], |c, v| c.group_max_angle_rad = v),
        ("group_max_speed_diff_mps", vec![0.2, 0.3, 0.5], |c, v| c.group_max_speed_diff_mps = v),
    ]
}

/// How much work the tuner may do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TuneBudget {
    /// Coordinate-descent sweeps over all knobs (it stops early when a sweep gains nothing).
    pub rounds: usize,
    /// Each training scene is tuned on at most this many of its windows, evenly
    /// spaced (every window of the held-out scene is still scored).
    pub windows_per_scene: usize,
}

impl Default for TuneBudget {
    fn default() -> Self {
        Self { rounds: 2, windows_per_scene: 400 }
    }
}

/// At most `n` windows, evenly spaced over the recording.
fn subsample(windows: &[Window], n: usize) -> Vec<Window> {
    let stride = windows.len().div_ceil(n.max(1)).max(1);
    windows.iter().step_by(stride).cloned().collect()
}

/// Mean F-RVO ADE over scenes (each scene weighs the same).
fn objective(scenes: &[Vec<Window>], cfg: &PredictConfig) -> f64 {
    scenes.iter().map(|w| score(w, cfg).frvo.ade).sum::<f64>() / scenes.len().max(1) as f64
}

/// Coordinate descent on the mean F-RVO ADE of `scenes`, from `start`.
pub fn tune(scenes: &[&[Window]], start: &PredictConfig, budget: &TuneBudget) -> PredictConfig {
    let train: Vec<Vec<Window>> = scenes.iter().map(|w| subsample(w, budget.windows_per_scene)).collect();
    let mut best = start.clone();
    let mut best_obj = objective(&train, &best);
    for round in 0..budget.rounds {
        let before = best_obj;
        for (name, values, set) in knobs() {
            for &v in &values {
                let mut c = best.clone();
                set(&mut c, v);
                let o = objective(&train, &c);
                if o < best_obj - 1e-6 {
                    tracing::debug!(round, knob = name, value = v, objective = o, "tuner step");
                    best_obj = o;
                    best = c;
                }
            }
        }
        if best_obj > before - 1e-5 {
            break;
        }
    }
    best
}

/// F-RVO with one part switched off, scored on the held-out scene.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Ablations {
    /// No velocity obstacles: every walker follows its own estimate.
    pub no_neighbour_avoidance: Metrics,
    /// No blending with the group's preferred velocity.
    pub no_group: Metrics,
    /// No pull of the preferred speed towards the population prior.
    pub no_speed_prior: Metrics,
}

/// The fold's configuration with one part off.
pub fn ablated(cfg: &PredictConfig) -> [(&'static str, PredictConfig); 3] {
    let mut no_avoid = cfg.clone();
    no_avoid.frvo.max_neighbors = 0;
    let mut no_group = cfg.clone();
    no_group.group_weight = 0.0;
    let mut no_prior = cfg.clone();
    no_prior.history.speed_prior_weight = 0.0;
    [("no_neighbour_avoidance", no_avoid), ("no_group", no_group), ("no_speed_prior", no_prior)]
}

/// One held-out scene.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HeldOutScene {
    pub frvo: Metrics,
    pub cv: Metrics,
    pub ablations: Ablations,
    pub samples: usize,
    /// What the tuner chose on the other four scenes.
    pub tuned_on: Vec<String>,
    pub config: PredictConfig,
}

/// Plain means over the held-out scenes.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct HeldOutAverage {
    pub frvo: Metrics,
    pub cv: Metrics,
    pub ablations: Ablations,
}

/// The reported prediction figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HonestReport {
    pub protocol: String,
    pub scenes: BTreeMap<String, HeldOutScene>,
    pub average: HeldOutAverage,
    /// Average held-out F-RVO ADE over average CV ADE.
    pub ade_ratio: f64,
    /// Scenes whose held-out F-RVO ADE is above CV's.
    pub scenes_worse_than_cv: Vec<String>,
    /// Every fold's starting point.
    pub start_config: PredictConfig,
    pub budget: TuneBudget,
    /// Tuned on all five scenes: the shipped defaults, for deployment only
    /// (absent unless asked for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deployment_config: Option<PredictConfig>,
}

fn mean_metrics<'a>(it: impl Iterator<Item = &'a Metrics>) -> Metrics {
    let v: Vec<&Metrics> = it.collect();
    let n = v.len().max(1) as f64;
    Metrics { ade: v.iter().map(|m| m.ade).sum::<f64>() / n, fde: v.iter().map(|m| m.fde).sum::<f64>() / n }
}

/// One fold: tune on every scene but `held`, score `held`.
fn fold(scenes: &[(String, Vec<Window>)], held: usize, start: &PredictConfig, budget: &TuneBudget) -> HeldOutScene {
    let train: Vec<&[Window]> = scenes.iter().enumerate().filter(|&(j, _)| j != held).map(|(_, s)| s.1.as_slice()).collect();
    let cfg = tune(&train, start, budget);
    let windows = &scenes[held].1;
    let r = score(windows, &cfg);
    let [a, g, p] = ablated(&cfg).map(|(_, c)| score(windows, &c).frvo);
    tracing::info!(scene = %scenes[held].0, frvo_ade = r.frvo.ade, cv_ade = r.cv.ade, "held-out scene scored");
    HeldOutScene {
        frvo: r.frvo,
        cv: r.cv,
        ablations: Ablations { no_neighbour_avoidance: a, no_group: g, no_speed_prior: p },
        samples: r.samples,
        tuned_on: scenes.iter().enumerate().filter(|&(j, _)| j != held).map(|(_, s)| s.0.clone()).collect(),
        config: cfg,
    }
}

/// The leave-one-scene-out protocol over loaded scenes; with `deployment`,
/// also the configuration tuned on all of them.
pub fn leave_one_scene_out(scenes: &[(String, Vec<Window>)], start: &PredictConfig, budget: &TuneBudget, deployment: bool) -> HonestReport {
    let held: BTreeMap<String, HeldOutScene> = (0..scenes.len()).map(|i| (scenes[i].0.clone(), fold(scenes, i, start, budget))).collect();
    let average = HeldOutAverage {
        frvo: mean_metrics(held.values().map(|s| &s.frvo)),
        cv: mean_metrics(held.values().map(|s| &s.cv)),
        ablations: Ablations {
            no_neighbour_avoidance: mean_metrics(held.values().map(|s| &s.ablations.no_neighbour_avoidance)),
            no_group: mean_metrics(held.values().map(|s| &s.ablations.no_group)),
            no_speed_prior: mean_metrics(held.values().map(|s| &s.ablations.no_speed_prior)),
        },
    };
    let deployment_config = deployment.then(|| {
        let all: Vec<&[Window]> = scenes.iter().map(|s| s.1.as_slice()).collect();
        tune(&all, start, budget)
    });
    HonestReport {
        protocol: "leave-one-scene-out".to_string(),
        scenes_worse_than_cv: held.iter().filter(|(_, s)| s.frvo.ade > s.cv.ade).map(|(n, _)| n.clone()).collect(),
        ade_ratio: average.frvo.ade / average.cv.ade,
        scenes: held,
        average,
        start_config: start.clone(),
        budget: *budget,
        deployment_config,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval_predict::Agent;
    use crate::Vec2;

    /// Walkers with a steady pace of `speed` and per-step jitter `noise` (deterministic).
    fn scene(speed: f64, noise: f64, n: usize) -> Vec<Window> {
        (0..n)
            .map(|w| {
                let agents = (0..2)
                    .map(|p| {
                        let pos = |k: usize| {
                            let j = noise * (((w * 31 + p * 17 + k * 7) % 11) as f64 / 5.0 - 1.0);
                            Vec2::new(speed * 0.4 * k as f64 + j, 10.0 * p as f64)
                        };
                        Agent { ped: p as i64, history: (0..8).map(pos).collect(), future: Some((8..20).map(pos).collect()) }
                    })
                    .collect();
                Window { start_frame: w as i64, agents }
            })
            .collect()
    }

    #[test]
    fn subsample_is_even_and_bounded() {
        let ws = scene(1.0, 0.0, 10);
        let s = subsample(&ws, 4);
        assert_eq!(s.iter().map(|w| w.start_frame).collect::<Vec<_>>(), vec![0, 3, 6, 9]);
        assert_eq!(subsample(&ws, 100).len(), 10);
    }

    #[test]
    fn tuning_never_worsens_the_training_objective() {
        let noisy = scene(1.3, 0.15, 12);
        let budget = TuneBudget { rounds: 1, windows_per_scene: 12 };
        let start = PredictConfig::untuned();
        let tuned = tune(&[&noisy], &start, &budget);
        let (before, after) = (score(&noisy, &start).frvo.ade, score(&noisy, &tuned).frvo.ade);
        assert!(after <= before, "{after} > {before}");
        // On jittered straight walks, averaging more steps helps: the tuner finds that.
        assert!(after < before - 1e-3 && tuned.history.preferred_window > 3, "{tuned:?}");
    }

    #[test]
    fn every_fold_is_scored_on_the_scene_it_did_not_see() {
        let scenes = vec![("a".to_string(), scene(1.0, 0.1, 6)), ("b".to_string(), scene(1.4, 0.0, 6)), ("c".to_string(), scene(0.8, 0.2, 6))];
        let budget = TuneBudget { rounds: 1, windows_per_scene: 6 };
        let r = leave_one_scene_out(&scenes, &PredictConfig::untuned(), &budget, false);
        assert_eq!(r.protocol, "leave-one-scene-out");
        for (name, s) in &r.scenes {
            assert!(!s.tuned_on.contains(name) && s.tuned_on.len() == 2, "{name}: {:?}", s.tuned_on);
            let windows = &scenes.iter().find(|x| &x.0 == name).unwrap().1;
            // The held-out figure is the fold's configuration scored on its scene.
            assert_eq!(s.frvo, score(windows, &s.config).frvo);
            assert_eq!(s.cv, score(windows, &s.config).cv);
        }
        let mean = r.scenes.values().map(|s| s.frvo.ade).sum::<f64>() / 3.0;
        assert!((r.average.frvo.ade - mean).abs() < 1e-12);
        assert!((r.ade_ratio - r.average.frvo.ade / r.average.cv.ade).abs() < 1e-12);
        assert!(r.deployment_config.is_none());
    }
}
