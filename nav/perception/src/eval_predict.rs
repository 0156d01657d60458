//! The standard ETH/UCY trajectory prediction protocol (as in Social-GAN, Gupta
//! et al. 2018): sliding windows of 20 consecutive annotated frames (one frame
//! apart), observe 8 (3.2 s), predict 12 (4.8 s); every pedestrian present in all
//! 20 frames of a window is one sample; ADE is the mean displacement over the 12
//! predicted positions, FDE the displacement at the last one, both averaged over
//! samples; a scene's figures pool all its files' samples, the average is the
//! plain mean over the five scenes.
//!
//! Two deliberate details:
//! - Like Social-GAN, a window is kept only when it holds at least
//!   [`MIN_SCORED_PER_WINDOW`] such pedestrians.
//! - Unlike Social-GAN (which indexes unique frame ids and so could bridge a gap
//!   in the annotation), the 20 frames must be consecutive frame ids (step 10),
//!   so that every step really is 0.4 s for the motion model. On the five test
//!   scenes this changes nothing: a re-count with Social-GAN's rule gives the
//!   same samples (181, 1053, 24334, 2253, 5833).

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::eth_ucy::{self, Recording, FRAME_DT_S, FRAME_STEP};
use crate::frvo::{self, FrvoConfig, HistoryConfig, Pedestrian};
use crate::{NavError, Vec2};

pub const OBS_LEN: usize = 8;
pub const PRED_LEN: usize = 12;
pub const SEQ_LEN: usize = OBS_LEN + PRED_LEN;
/// Social-GAN keeps windows with more than `min_ped = 1` fully present people.
pub const MIN_SCORED_PER_WINDOW: usize = 2;

/// The five scenes and their test files (Social-GAN's leave-one-out test split;
/// UNIV is students001 + students003, uni_examples is not used).
pub const SCENES: &[(&str, &[&str])] = &[
    ("eth", &["biwi_eth.txt"]),
    ("hotel", &["biwi_hotel.txt"]),
    ("univ", &["students001.txt", "students003.txt"]),
    ("zara1", &["crowds_zara01.txt"]),
    ("zara2", &["crowds_zara02.txt"]),
];

/// One person seen in a window.
#[derive(Debug, Clone)]
pub struct Agent {
    pub ped: i64,
    /// Consecutive observed positions ending at the last observed frame (1..=8).
    pub history: Vec<Vec2>,
    /// The 12 future positions, for the people scored in this window.
    pub future: Option<Vec<Vec2>>,
}

/// One 20-frame window: everyone visible at its last observed frame.
#[derive(Debug, Clone)]
pub struct Window {
    pub start_frame: i64,
    pub agents: Vec<Agent>,
}

/// All windows of one recording.
pub fn windows(rec: &Recording) -> Vec<Window> {
    let frame_ids: Vec<i64> = rec.frames.keys().copied().collect();
    let mut out = Vec::new();
    for (i, &start) in frame_ids.iter().enumerate() {
        if i + SEQ_LEN > frame_ids.len() {
            break;
        }
        let consecutive = (0..SEQ_LEN).all(|k| frame_ids[i + k] == start + FRAME_STEP * k as i64);
        if !consecutive {
            continue;
        }
        let frame = |k: usize| &rec.frames[&(start + FRAME_STEP * k as i64)];
        let last_obs = frame(OBS_LEN - 1);
        let mut agents = Vec::with_capacity(last_obs.len());
        for (&ped, &pos) in last_obs {
            // Walk back over the consecutive observed frames this person is in.
            let mut history = vec![pos];
            for k in (0..OBS_LEN - 1).rev() {
                match frame(k).get(&ped) {
                    Some(&p) => history.push(p),
                    None => break,
                }
            }
            history.reverse();
            let future = (history.len() == OBS_LEN)
                .then(|| (OBS_LEN..SEQ_LEN).map(|k| frame(k).get(&ped).copied()).collect::<Option<Vec<Vec2>>>())
                .flatten();
            agents.push(Agent { ped, history, future });
        }
        let scored = agents.iter().filter(|a| a.future.is_some()).count();
        if scored >= MIN_SCORED_PER_WINDOW {
            out.push(Window { start_frame: start, agents });
        }
    }
    out
}

/// Constant velocity: the last observed displacement, repeated.
pub fn predict_cv(window: &Window) -> Vec<Vec<Vec2>> {
    window
        .agents
        .iter()
        .map(|a| {
            let n = a.history.len();
            let last = a.history[n - 1];
            let d = if n >= 2 { last - a.history[n - 2] } else { Vec2::zeros() };
            (1..=PRED_LEN).map(|k| last + d * k as f64).collect()
        })
        .collect()
}

/// Settings of the F-RVO predictor.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct PredictConfig {
    pub frvo: FrvoConfig,
    pub history: HistoryConfig,
    /// F-RVO sub-steps per 0.4 s frame.
    pub substeps: usize,
    /// Group coherence: the preferred velocity is blended by this weight with the
    /// mean preferred velocity of the people walking with this one (within
    /// `group_radius_m`, heading within `group_max_angle_rad`). People in a group
    /// keep a common pace, so the group's mean is a less noisy estimate. 0 = off.
    pub group_weight: f64,
    pub group_radius_m: f64,
    pub group_max_angle_rad: f64,
    /// Group mates also walk at a similar pace: speeds differ by at most this, m/s.
    /// (Without it, someone standing beside a passer-by would be carried along.)
    pub group_max_speed_diff_mps: f64,
}

/// The shipped settings: chosen by [`crate::predict_tuning::tune`] on all five
/// scenes, for deployment only. Scored on those scenes they are a fit to the
/// test set; the reported figures come from
/// [`crate::predict_tuning::leave_one_scene_out`], which tunes every fold from
/// [`PredictConfig::untuned`] on the other four scenes.
impl Default for PredictConfig {
    fn default() -> Self {
        Self {
            frvo: FrvoConfig::default(),
            history: HistoryConfig::default(),
            substeps: 4,
            group_weight: 1.0,
            group_radius_m: 1.5,
            group_max_angle_rad: 0.5,
            group_max_speed_diff_mps: 0.3,
        }
    }
}

impl PredictConfig {
    /// Physically motivated settings that no data chose, the tuner's starting
    /// point in every fold: velocity from the last step, preferred velocity
    /// the plain mean of the last three steps (1.2 s, about two strides),
    /// standing below 0.2 m/s, average shoulders (0.45 x 0.28 m) with no extra space,
    /// looking 2 s ahead within 3 m over their frontal half-plane, and
    /// relaxing to their preferred velocity in 0.5 s (Helbing's social force
    /// model); every refinement (speed prior, slow-follow, smooth tracks,
    /// group coherence, accepted closeness) is off.
    pub fn untuned() -> Self {
        Self {
            frvo: FrvoConfig {
                neighbor_range_m: 3.0,
                max_neighbors: 10,
                time_horizon_s: 2.0,
                max_speed_mps: 3.0,
                front_half_angle_rad: std::f64::consts::FRAC_PI_2,
                personal_space_m: 0.0,
                accepted_closeness: 0.0,
                min_facing_speed_mps: 0.2,
                relaxation_time_s: 0.5,
            },
            history: HistoryConfig {
                preferred_window: 3,
                preferred_decay: 1.0,
                velocity_window: 1,
                keep_speed: false,
                adaptive: false,
                adaptive_holdout: 3,
                stand_speed_mps: 0.2,
                speed_prior_mps: 1.3,
                speed_prior_weight: 0.0,
                speed_prior_min_mps: 1.3,
                slow_follow_mps: 0.0,
                slow_follow_min_cos: 0.5,
                smooth_track_roughness: 0.0,
                velocity_fit_positions: 2,
                preferred_fit_positions: 0,
            },
            substeps: 4,
            group_weight: 0.0,
            group_radius_m: 1.5,
            group_max_angle_rad: 0.5,
            group_max_speed_diff_mps: 0.3,
        }
    }

    /// Reads settings from a TOML file; missing keys keep their defaults.
    pub fn from_toml_file(path: &Path) -> Result<Self, NavError> {
        let text = std::fs::read_to_string(path).map_err(|source| NavError::Io { path: path.to_path_buf(), source })?;
        toml::from_str(&text).map_err(|e| NavError::ConfigFile { path: path.to_path_buf(), message: e.to_string() })
    }

    fn substeps(&self) -> usize {
        self.substeps.max(1)
    }
}

/// F-RVO: everyone visible at the last observed frame with a velocity (at least
/// two observed positions) is simulated together; someone seen once only has no
/// velocity and is held still (and gives no constraint).
pub fn predict_frvo(window: &Window, cfg: &PredictConfig) -> Vec<Vec<Vec2>> {
    let mut index = Vec::new();
    let mut peds = Vec::new();
    for (i, a) in window.agents.iter().enumerate() {
        if a.history.len() >= 2 {
            let (velocity, preferred) = frvo::estimate_from_history(&a.history, FRAME_DT_S, &cfg.history);
            index.push(i);
            peds.push(Pedestrian::new(a.history[a.history.len() - 1], velocity, preferred));
        }
    }
    if cfg.group_weight > 0.0 {
        group_coherence(&mut peds, cfg);
    }
    let simulated = frvo::predict(&peds, &cfg.frvo, FRAME_DT_S, PRED_LEN, cfg.substeps());
    let mut out: Vec<Vec<Vec2>> =
        window.agents.iter().map(|a| vec![a.history[a.history.len() - 1]; PRED_LEN]).collect();
    for (i, traj) in index.into_iter().zip(simulated) {
        out[i] = traj;
    }
    out
}

/// Blends every walker's preferred velocity with the mean of its group: the
/// people within `group_radius_m` heading within `group_max_angle_rad` of it at
/// a pace within `group_max_speed_diff_mps`.
fn group_coherence(peds: &mut [Pedestrian], cfg: &PredictConfig) {
    let own: Vec<(Vec2, Vec2)> = peds.iter().map(|p| (p.position, p.preferred_velocity)).collect();
    let cos_max = cfg.group_max_angle_rad.cos();
    let r_sq = cfg.group_radius_m * cfg.group_radius_m;
    for (i, p) in peds.iter_mut().enumerate() {
        let (pi, vi) = own[i];
        let si = vi.norm();
        if si < 1e-6 {
            continue;
        }
        let (mut sum, mut n) = (vi, 1usize);
        for (j, &(pj, vj)) in own.iter().enumerate() {
            let sj = vj.norm();
            if j != i
                && sj > 1e-6
                && (si - sj).abs() <= cfg.group_max_speed_diff_mps
                && (pj - pi).norm_squared() <= r_sq
                && vi.dot(&vj) >= cos_max * si * sj
            {
                sum += vj;
                n += 1;
            }
        }
        if n > 1 {
            p.preferred_velocity = (1.0 - cfg.group_weight) * vi + cfg.group_weight * sum / n as f64;
        }
    }
}

/// Average and final displacement error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub ade: f64,
    pub fde: f64,
}

/// Sums of per-sample errors (kept as sums so scenes with several files pool).
#[derive(Debug, Clone, Copy, Default)]
struct ErrorSums {
    ade: f64,
    fde: f64,
    n: usize,
}

impl ErrorSums {
    fn add_window(&mut self, window: &Window, prediction: &[Vec<Vec2>]) {
        for (a, pred) in window.agents.iter().zip(prediction) {
            let Some(future) = &a.future else { continue };
            let errors: Vec<f64> = future.iter().zip(pred).map(|(g, p)| (g - p).norm()).collect();
            self.ade += errors.iter().sum::<f64>() / PRED_LEN as f64;
            self.fde += errors[PRED_LEN - 1];
            self.n += 1;
        }
    }
    fn merge(mut self, other: ErrorSums) -> ErrorSums {
        self.ade += other.ade;
        self.fde += other.fde;
        self.n += other.n;
        self
    }
    fn metrics(&self) -> Metrics {
        let n = self.n.max(1) as f64;
        Metrics { ade: self.ade / n, fde: self.fde / n }
    }
}

/// Both models' figures on one scene.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SceneReport {
    pub frvo: Metrics,
    pub cv: Metrics,
    pub samples: usize,
}

/// Both models' figures averaged over scenes.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ModelPair {
    pub frvo: Metrics,
    pub cv: Metrics,
}

/// One configuration scored on every scene (in-sample when the configuration
/// was tuned on them: never the reported score; see [`crate::predict_tuning`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    pub scenes: BTreeMap<String, SceneReport>,
    pub average: ModelPair,
    pub config: PredictConfig,
}

/// Scores both models on a set of windows.
pub fn score(windows: &[Window], cfg: &PredictConfig) -> SceneReport {
    // Windows in parallel, sums in window order: the figures are bit-for-bit
    // reproducible whatever the thread count.
    let per_window: Vec<(ErrorSums, ErrorSums)> = windows
        .par_iter()
        .map(|w| {
            let mut f = ErrorSums::default();
            let mut c = ErrorSums::default();
            f.add_window(w, &predict_frvo(w, cfg));
            c.add_window(w, &predict_cv(w));
            (f, c)
        })
        .collect();
    let (frvo_sums, cv_sums) = per_window
        .into_iter()
        .fold((ErrorSums::default(), ErrorSums::default()), |a, b| (a.0.merge(b.0), a.1.merge(b.1)));
    SceneReport { frvo: frvo_sums.metrics(), cv: cv_sums.metrics(), samples: frvo_sums.n }
}

/// Loads the windows of every scene from `dir` (the ETH/UCY directory).
pub fn load_scenes(dir: &Path) -> Result<Vec<(String, Vec<Window>)>, NavError> {
    let mut out = Vec::new();
    for (scene, files) in SCENES {
        let mut all = Vec::new();
        for file in *files {
            let path = dir.join(file);
            if !path.is_file() {
                return Err(NavError::MissingScene {
                    scene: scene.to_string(),
                    dir: dir.to_path_buf(),
                    expected: path.display().to_string(),
                });
            }
            all.extend(windows(&eth_ucy::load(&path)?));
        }
        tracing::info!(scene, windows = all.len(), "scene loaded");
        out.push((scene.to_string(), all));
    }
    Ok(out)
}

/// Scores loaded scenes.
pub fn evaluate_loaded(scenes: &[(String, Vec<Window>)], cfg: &PredictConfig) -> Report {
    let mut reports = BTreeMap::new();
    for (name, ws) in scenes {
        let r = score(ws, cfg);
        tracing::info!(scene = %name, samples = r.samples, frvo_ade = r.frvo.ade, cv_ade = r.cv.ade, "scene scored");
        reports.insert(name.clone(), r);
    }
    let n = reports.len().max(1) as f64;
    let mean = |f: &dyn Fn(&SceneReport) -> f64| reports.values().map(f).sum::<f64>() / n;
    let average = ModelPair {
        frvo: Metrics { ade: mean(&|r| r.frvo.ade), fde: mean(&|r| r.frvo.fde) },
        cv: Metrics { ade: mean(&|r| r.cv.ade), fde: mean(&|r| r.cv.fde) },
    };
    Report { scenes: reports, average, config: cfg.clone() }
}

/// One configuration scored on every scene of the ETH/UCY directory `dir`.
pub fn evaluate(dir: &Path, cfg: &PredictConfig) -> Result<Report, NavError> {
    Ok(evaluate_loaded(&load_scenes(dir)?, cfg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Builds a recording from `(frame index, ped, x, y)`.
    fn recording(rows: &[(i64, i64, f64, f64)]) -> Recording {
        let text: String =
            rows.iter().map(|&(k, p, x, y)| format!("{} {} {} {}\n", k * FRAME_STEP, p, x, y)).collect();
        eth_ucy::parse(&text, Path::new("synthetic.txt")).unwrap()
    }

    #[test]
    fn windows_select_fully_present_people() {
        let mut rows = Vec::new();
        // Ped 1 and 2 in frames 0..21, ped 3 only 5..12 (a neighbour, not scored).
        for k in 0..21 {
            rows.push((k, 1, k as f64, 0.0));
            rows.push((k, 2, 0.0, k as f64));
        }
        for k in 5..12 {
            rows.push((k, 3, 5.0, 5.0));
        }
        let ws = windows(&recording(&rows));
        // 21 frames give two 20-frame windows.
        assert_eq!(ws.len(), 2);
        let w = &ws[0];
        assert_eq!(w.start_frame, 0);
        assert_eq!(w.agents.len(), 3);
        let p3 = w.agents.iter().find(|a| a.ped == 3).unwrap();
        assert!(p3.future.is_none());
        assert_eq!(p3.history.len(), 3); // frames 5, 6, 7
        let p1 = w.agents.iter().find(|a| a.ped == 1).unwrap();
        assert_eq!(p1.history.len(), 8);
        assert_eq!(p1.future.as_ref().unwrap()[11], Vec2::new(19.0, 0.0));
    }

    #[test]
    fn gaps_and_lonely_windows_are_skipped() {
        let mut rows = Vec::new();
        for k in (0..10).chain(11..21) {
            rows.push((k, 1, k as f64, 0.0));
            rows.push((k, 2, 0.0, k as f64));
        }
        // Frame 10 missing: no window of 20 consecutive frames.
        assert!(windows(&recording(&rows)).is_empty());
        // One person only: below Social-GAN's minimum.
        let rows: Vec<_> = (0..20).map(|k| (k, 1, k as f64, 0.0)).collect();
        assert!(windows(&recording(&rows)).is_empty());
    }

    #[test]
    fn constant_velocity_errors_by_hand() {
        // Ped 1 walks at 1 m / frame for 8 frames, then stops: CV overshoots by
        // 1, 2, ..., 12 m -> ADE 6.5, FDE 12. Ped 2 walks straight: zero error.
        let mut rows = Vec::new();
        for k in 0..20 {
            rows.push((k, 1, (k.min(7)) as f64, 0.0));
            rows.push((k, 2, 100.0, 0.5 * k as f64));
        }
        let ws = windows(&recording(&rows));
        let mut sums = ErrorSums::default();
        sums.add_window(&ws[0], &predict_cv(&ws[0]));
        let m = sums.metrics();
        assert_eq!(sums.n, 2);
        assert!((m.ade - 6.5 / 2.0).abs() < 1e-12, "{m:?}");
        assert!((m.fde - 12.0 / 2.0).abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn group_coherence_blends_mates_only() {
        let cfg = PredictConfig { group_weight: 1.0, ..PredictConfig::default() };
        let walker = |x: f64, y: f64, vx: f64, vy: f64| {
            Pedestrian::new(Vec2::new(x, y), Vec2::new(vx, vy), Vec2::new(vx, vy))
        };
        let mut peds = vec![
            walker(0.0, 0.0, 1.0, 0.1),  // walks with the next one
            walker(0.0, 0.8, 1.0, -0.1),
            walker(0.5, -0.5, 0.05, 0.0), // stands beside them: different pace
            walker(0.0, -1.0, -1.0, 0.0), // passes the other way
            walker(9.0, 9.0, 1.0, 0.0),   // far away
        ];
        group_coherence(&mut peds, &cfg);
        // The pair share their mean (1, 0); the others are unchanged.
        assert!((peds[0].preferred_velocity - Vec2::new(1.0, 0.0)).norm() < 1e-12);
        assert!((peds[1].preferred_velocity - Vec2::new(1.0, 0.0)).norm() < 1e-12);
        assert_eq!(peds[2].preferred_velocity, Vec2::new(0.05, 0.0));
        assert_eq!(peds[3].preferred_velocity, Vec2::new(-1.0, 0.0));
        assert_eq!(peds[4].preferred_velocity, Vec2::new(1.0, 0.0));
    }

    #[test]
    fn toml_config_overrides_defaults() {
        let dir = std::env::temp_dir().join(format!("sheepdog-perception-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("predict.toml");
        std::fs::write(&path, "substeps = 2\n[frvo]\ntime_horizon_s = 3.5\n").unwrap();
        let c = PredictConfig::from_toml_file(&path).unwrap();
        assert_eq!(c.substeps, 2);
        assert_eq!(c.frvo.time_horizon_s, 3.5);
        assert_eq!(c.frvo.neighbor_range_m, FrvoConfig::default().neighbor_range_m);
        std::fs::write(&path, "substeps = \"many\"\n").unwrap();
        let err = PredictConfig::from_toml_file(&path).unwrap_err().to_string();
        assert!(err.contains("predict.toml") && err.contains("substeps"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn frvo_equals_cv_for_isolated_straight_walkers() {
        // Far apart, constant velocity: F-RVO must reproduce the straight line.
        let mut rows = Vec::new();
        for k in 0..20 {
            rows.push((k, 1, 0.4 * k as f64, 0.0));
            rows.push((k, 2, 50.0, 0.5 * k as f64));
        }
        let ws = windows(&recording(&rows));
        let r = score(&ws, &PredictConfig::default());
        assert_eq!(r.samples, 2);
        assert!(r.cv.ade < 1e-9 && r.frvo.ade < 1e-9, "{r:?}");
    }
}
