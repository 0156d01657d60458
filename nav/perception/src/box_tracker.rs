//! Image-plane multi-person tracker for one fixed camera, in the style of
//! DeepSORT / StrongSORT / ByteTrack / BoT-SORT: what `sheepdog track` and
//! `sheepdog eval mot` run on a video. (The robot's loop uses the world-frame
//! tracker in [`crate::tracking`]; the two share no state.)
//!
//! Per frame, as stages (each a named function below):
//! 1. **Predict** every track with a constant-velocity Kalman filter over the
//!    box `[cx, cy, w, h]` and its rates (BoT-SORT's state; noise scales with
//!    the box height, so near and far people are treated alike).
//! 2. **Split** the detections by score (ByteTrack): high ones can start and
//!    re-find tracks, low ones only continue tracks seen in the last frame.
//! 3. **Associate** the high detections with every confirmed track (seen or
//!    coasting) in one global assignment (StrongSORT dropped DeepSORT's
//!    cascade for this): cost = `appearance_weight` x cosine distance to the
//!    track's appearance + the rest x (1 - IoU of the predicted box), pairs
//!    gated by the Kalman Mahalanobis distance (chi-square, 4 dof) and by a
//!    largest cosine distance.
//! 4. **Low-score second association** (ByteTrack): confirmed tracks left over
//!    that were seen in the last frame against the low detections, by IoU.
//! 5. **IoU association of the unconfirmed and the leftover** (DeepSORT):
//!    tentative tracks and leftover tracks seen in the last frame against the
//!    high detections still free, by IoU.
//! 6. **Birth and death**: a free detection of score >= `new_track_score`
//!    starts a tentative track; `n_init` consecutive hits confirm it; a
//!    tentative track dies on its first miss, a confirmed one after
//!    `max_age_frames` consecutive misses.
//!
//! Measurement noise follows the detection's score (NSA Kalman, GIAOTracker):
//! `R x (1 - score)`, so a confident box pulls the state harder. The
//! appearance of a track is an exponential moving average of its embeddings
//! (StrongSORT's EMA) and/or a gallery of its latest ones (DeepSORT's budget);
//! the cosine distance is the smaller of the two. An embedding updates the
//! appearance only when its box is not overlapped by another detection
//! (occluded crops mix two people's features).
//!
//! The camera is assumed still (no camera-motion compensation): the videos
//! this runs on are from a fixed mast; a moving camera would need BoT-SORT's
//! global motion step before prediction.

use std::collections::VecDeque;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::geometry::BoxXyxy;
use crate::hungarian::{matched_pairs, WeightMatrix};

type State = SVector<f64, 8>;
type Cov = SMatrix<f64, 8, 8>;
type Meas = SVector<f64, 4>;
type MeasCov = SMatrix<f64, 4, 4>;

/// Takes an association stage's (track, detection) pairs out of the free
/// sets and records them as hits (`high_score`: the detection's score was
/// high, so its appearance may update the track).
fn claim(pairs: &[(usize, usize)], high_score: bool, track_free: &mut [bool], det_free: &mut [bool], hits: &mut Vec<(usize, usize, bool)>) {
    for &(t, d) in pairs {
        track_free[t] = false;
        det_free[d] = false;
        hits.push((t, d, high_score));
    }
}

/// One detection in the image: a box, the detector's score, optionally a re-id embedding.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxDetection {
    pub box_px: BoxXyxy,
    pub score: f64,
    pub embedding: Option<Vec<f32>>,
}

/// Settings; every one has a default. Those marked "tuned" were chosen on
/// PETS S2.L1 frames 0-99 only (see README, `eval mot`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoxTrackerConfig {
    /// Detections at or above this score are "high" (first association, births).
    pub high_score: f64,
    /// Detections below this score are dropped; between the two they are "low".
    pub low_score: f64,
    /// Lowest score that starts a new track.
    pub new_track_score: f64,
    /// Consecutive hits that confirm a tentative track.
    pub n_init: u32,
    /// Consecutive misses after which a confirmed track is deleted.
    pub max_age_frames: u32,
    /// Weight of the appearance in the first association's cost (the rest is 1 - IoU).
    pub appearance_weight: f64,
    /// Largest cosine distance accepted in the first association.
    pub max_cosine_distance: f64,
    /// Largest fused cost accepted in the first association.
    pub max_cost: f64,
    /// Mahalanobis gate (squared, 4 dof) of the first association: 9.4877 is 95 %.
    pub gate_chi2: f64,
    /// Lowest IoU of the low-score association (ByteTrack) and of the unconfirmed/leftover one.
    pub min_iou_low: f64,
    pub min_iou_unconfirmed: f64,
    /// EMA factor of the appearance (weight of the old feature).
    pub ema_momentum: f32,
    /// Embeddings kept per track for the gallery distance (0: EMA only).
    pub gallery_size: usize,
    /// An embedding updates the appearance only if its box overlaps no other detection by more than this IoU.
    pub feature_max_overlap: f64,
    /// Kalman noise, in box heights: measurement std (of cx, cy, w, h), white-noise
    /// acceleration of the centre (per s^2) and of the size (per s^2), initial velocity std (per s).
    pub measurement_std: f64,
    pub accel_std: f64,
    pub size_accel_std: f64,
    pub initial_velocity_std: f64,
    /// Floor of the NSA factor (1 - score), so no box is taken as exact.
    pub nsa_floor: f64,
    /// Tracks born in the first frame are confirmed at once (ByteTrack): nothing came before them.
    pub confirm_first_frame: bool,
    /// Longest prediction step; larger clock jumps are clamped, seconds.
    pub max_dt_s: f64,
    /// A confirmed track missed for at most this many frames is still output,
    /// at its predicted box (a person walking behind a pole or another person
    /// is still there); 0: only the tracks updated this frame are output.
    pub coast_output_frames: u32,
    /// ... and only if it was updated at least this many times (a long track's
    /// velocity is known well enough to predict through a short gap).
    pub coast_min_hits: u32,
}

impl Default for BoxTrackerConfig {
    fn default() -> Self {
        Self {
            high_score: 0.5,
            low_score: 0.1,
            new_track_score: 0.6,
            n_init: 3,
            max_age_frames: 30,
            appearance_weight: 0.7,
            max_cosine_distance: 0.3,
            max_cost: 0.7,
            gate_chi2: 9.4877,
            min_iou_low: 0.5,
            min_iou_unconfirmed: 0.3,
            ema_momentum: 0.9,
            gallery_size: 30,
            feature_max_overlap: 0.3,
            measurement_std: 0.05,
            accel_std: 0.5,
            size_accel_std: 0.1,
            initial_velocity_std: 1.0,
            nsa_floor: 0.1,
            confirm_first_frame: true,
            max_dt_s: 1.0,
            coast_output_frames: 0,
            coast_min_hits: 10,
        }
    }
}

/// Track life cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxTrackState {
    Tentative,
    Confirmed,
}

/// One tracked person in the image.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxTrack {
    pub id: u64,
    pub state: BoxTrackState,
    /// Kalman state `[cx, cy, w, h, vcx, vcy, vw, vh]` (pixels, pixels per second) and covariance.
    mean: State,
    cov: Cov,
    /// Unit-norm EMA of the embeddings, and the latest ones (newest last).
    feature: Option<Vec<f32>>,
    gallery: VecDeque<Vec<f32>>,
    /// Total hits, consecutive hits, consecutive misses.
    pub hits: u32,
    pub streak: u32,
    pub misses: u32,
    /// The box it was last updated with (the detection's, not the filter's).
    pub last_box: BoxXyxy,
}

impl BoxTrack {
    pub fn is_confirmed(&self) -> bool {
        self.state == BoxTrackState::Confirmed
    }
    /// The filter's box (predicted after a miss).
    pub fn box_px(&self) -> BoxXyxy {
        box_of(&self.mean)
    }
    /// The box to show now: the detection's when seen this frame, else the prediction.
    pub fn current_box(&self) -> BoxXyxy {
        if self.misses == 0 {
            self.last_box
        } else {
            self.box_px()
        }
    }
    /// The filter's velocity of the foot point, pixels per second.
    pub fn foot_velocity_px(&self) -> crate::Vec2 {
        crate::Vec2::new(self.mean[4], self.mean[5] + 0.5 * self.mean[7])
    }
}

/// One person the tracker reports in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxOutput {
    pub id: u64,
    /// The detection's box when updated this frame, else the prediction.
    pub box_px: BoxXyxy,
    /// Whether a detection updated the track this frame.
    pub seen: bool,
}

/// What one update did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoxUpdateReport {
    /// For every input detection, the track it went to (`None`: below `low_score`,
    /// unmatched low, or invalid).
    pub assignment: Vec<Option<u64>>,
    /// Matches per stage: appearance + motion, low score, IoU of the unconfirmed / leftover.
    pub matched_first: usize,
    pub matched_low: usize,
    pub matched_iou: usize,
    pub created: Vec<u64>,
    pub deleted: Vec<u64>,
    /// Invalid detections dropped (non-finite or empty box, non-finite score).
    pub dropped: usize,
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct BoxTracker {
    cfg: BoxTrackerConfig,
    tracks: Vec<BoxTrack>,
    next_id: u64,
    last_time_s: Option<f64>,
    frames: u64,
}

fn measurement_of(b: &BoxXyxy) -> Meas {
    let c = b.center();
    Meas::new(c.x, c.y, b.width(), b.height())
}

fn box_of(x: &State) -> BoxXyxy {
    let (w, h) = (x[2].max(1e-3), x[3].max(1e-3));
    BoxXyxy::new(x[0] - 0.5 * w, x[1] - 0.5 * h, x[0] + 0.5 * w, x[1] + 0.5 * h)
}

fn normalised(e: &[f32]) -> Option<Vec<f32>> {
    let n = e.iter().map(|x| (*x as f64) * (*x as f64)).sum::<f64>().sqrt();
    (n.is_finite() && n > 1e-12 && !e.is_empty()).then(|| e.iter().map(|x| (*x as f64 / n) as f32).collect())
}

/// Cosine distance of two unit vectors (1 when their lengths differ).
fn cosine_distance(a: &[f32], b: &[f32]) -> f64 {
    if a.len() != b.len() {
        return 1.0;
    }
    1.0 - a.iter().zip(b).map(|(x, y)| (*x as f64) * (*y as f64)).sum::<f64>()
}

impl BoxTracker {
    pub fn new(cfg: BoxTrackerConfig) -> Self {
        Self { cfg, tracks: Vec::new(), next_id: 1, last_time_s: None, frames: 0 }
    }

    /// Live tracks (tentative and confirmed, seen or coasting).
    pub fn tracks(&self) -> &[BoxTrack] {
        &self.tracks
    }

    pub fn config(&self) -> &BoxTrackerConfig {
        &self.cfg
    }

    /// What the tracker reports after the last update: every confirmed track
    /// updated in it (with its detection's box) and, per `coast_output_frames`,
    /// the confirmed ones coasting through a short gap (at their prediction).
    pub fn output(&self) -> Vec<BoxOutput> {
        let cfg = &self.cfg;
        self.tracks
            .iter()
            .filter(|t| t.is_confirmed())
            .filter(|t| t.misses == 0 || (t.misses <= cfg.coast_output_frames && t.hits >= cfg.coast_min_hits))
            .map(|t| BoxOutput { id: t.id, box_px: t.current_box(), seen: t.misses == 0 })
            .collect()
    }

    /// Whether track `id` is alive and confirmed.
    pub fn is_confirmed(&self, id: u64) -> bool {
        self.tracks.iter().any(|t| t.id == id && t.is_confirmed())
    }

    /// One frame at `time_s`: predict, associate, update, birth and death.
    pub fn update(&mut self, detections: &[BoxDetection], time_s: f64) -> BoxUpdateReport {
        let mut report = BoxUpdateReport { assignment: vec![None; detections.len()], ..Default::default() };
        let dets: Vec<Option<BoxDetection>> = detections.iter().map(sanitise).collect();
        report.dropped = dets.iter().filter(|d| d.is_none()).count();
        let dt = self.step_dt(time_s);
        self.predict(dt);
        let (high, low) = self.split_by_score(&dets);
        let seen_last: Vec<bool> = self.tracks.iter().map(|t| t.misses == 0).collect();
        let mut track_free = vec![true; self.tracks.len()];
        let mut det_free = vec![true; dets.len()];
        let clean_feature = self.unoccluded(&dets);

        // Stage 3: appearance + motion, confirmed tracks vs high detections.
        let confirmed: Vec<usize> = (0..self.tracks.len()).filter(|&i| self.tracks[i].is_confirmed()).collect();
        let pairs = self.associate_first(&confirmed, &high, &dets);
        report.matched_first = pairs.len();
        let mut hits: Vec<(usize, usize, bool)> = Vec::new();
        claim(&pairs, true, &mut track_free, &mut det_free, &mut hits);
        // Stage 4: ByteTrack's low-score association, by IoU.
        let recent: Vec<usize> = confirmed.iter().copied().filter(|&t| track_free[t] && seen_last[t]).collect();
        let pairs = self.associate_iou(&recent, &low, &dets, self.cfg.min_iou_low);
        report.matched_low = pairs.len();
        claim(&pairs, false, &mut track_free, &mut det_free, &mut hits);
        // Stage 5: the unconfirmed and the leftover, by IoU.
        let rest: Vec<usize> = (0..self.tracks.len()).filter(|&t| track_free[t] && (seen_last[t] || !self.tracks[t].is_confirmed())).collect();
        let free_high: Vec<usize> = high.iter().copied().filter(|&d| det_free[d]).collect();
        let pairs = self.associate_iou(&rest, &free_high, &dets, self.cfg.min_iou_unconfirmed);
        report.matched_iou = pairs.len();
        claim(&pairs, true, &mut track_free, &mut det_free, &mut hits);
        // Updates of the matched tracks.
        for &(t, d, high_score) in &hits {
            let det = dets[d].as_ref().expect("matched detections are valid");
            self.correct(t, det, high_score && clean_feature[d]);
            report.assignment[d] = Some(self.tracks[t].id);
        }
        // Stage 6: death of the missed, birth of the free.
        for (t, free) in track_free.iter().enumerate() {
            if *free {
                self.tracks[t].misses += 1;
                self.tracks[t].streak = 0;
            }
        }
        let first_frame = self.frames == 0;
        for &d in &high {
            let det = dets[d].as_ref().expect("high detections are valid");
            if det_free[d] && det.score >= self.cfg.new_track_score {
                let id = self.birth(det, first_frame && self.cfg.confirm_first_frame);
                report.assignment[d] = Some(id);
                report.created.push(id);
            }
        }
        report.deleted = self.deaths();
        self.frames += 1;
        report
    }

    /// Step from the last update to `time_s`, guarded against clock trouble.
    fn step_dt(&mut self, time_s: f64) -> f64 {
        if !time_s.is_finite() {
            tracing::warn!(time_s, "non-finite frame time: no motion predicted this frame");
            return 0.0;
        }
        let dt = self.last_time_s.map_or(0.0, |t| time_s - t);
        self.last_time_s = Some(time_s);
        if dt < 0.0 {
            tracing::warn!(dt, "clock went backwards: no motion predicted this frame");
            0.0
        } else {
            dt.min(self.cfg.max_dt_s)
        }
    }

    /// Stage 1: the Kalman prediction of every track over `dt` seconds.
    /// White-noise acceleration with a standard deviation proportional to
    /// the box height (a person's pixel speed scales with their size).
    fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let mut f = Cov::identity();
        for k in 0..4 {
            f[(k, k + 4)] = dt;
        }
        for t in &mut self.tracks {
            let h = t.mean[3].max(1.0);
            let mut q = Cov::zeros();
            for k in 0..4 {
                let s = h * if k < 2 { self.cfg.accel_std } else { self.cfg.size_accel_std };
                let s2 = s * s;
                q[(k, k)] = s2 * dt.powi(4) / 4.0;
                q[(k, k + 4)] = s2 * dt.powi(3) / 2.0;
                q[(k + 4, k)] = s2 * dt.powi(3) / 2.0;
                q[(k + 4, k + 4)] = s2 * dt * dt;
            }
            t.mean = f * t.mean;
            t.cov = f * t.cov * f.transpose() + q;
            // A box cannot shrink to nothing while coasting.
            t.mean[2] = t.mean[2].max(1.0);
            t.mean[3] = t.mean[3].max(1.0);
        }
    }

    /// Stage 2: indices of the high and of the low detections.
    fn split_by_score(&self, dets: &[Option<BoxDetection>]) -> (Vec<usize>, Vec<usize>) {
        let (mut high, mut low) = (Vec::new(), Vec::new());
        for (i, d) in dets.iter().enumerate() {
            let Some(d) = d else { continue };
            if d.score >= self.cfg.high_score {
                high.push(i);
            } else if d.score >= self.cfg.low_score {
                low.push(i);
            }
        }
        (high, low)
    }

    /// For each detection, whether no other detection overlaps it by more
    /// than `feature_max_overlap` (its crop shows one person).
    fn unoccluded(&self, dets: &[Option<BoxDetection>]) -> Vec<bool> {
        dets.iter()
            .enumerate()
            .map(|(i, a)| {
                let Some(a) = a else { return false };
                dets.iter().enumerate().all(|(j, b)| j == i || b.as_ref().is_none_or(|b| a.box_px.iou(&b.box_px) <= self.cfg.feature_max_overlap))
            })
            .collect()
    }

    /// Measurement covariance of a detection of height `h` and score `score` (NSA).
    fn measurement_cov(&self, h: f64, score: f64) -> MeasCov {
        let s = self.cfg.measurement_std * h;
        let nsa = (1.0 - score).clamp(self.cfg.nsa_floor, 1.0);
        MeasCov::identity() * (s * s * nsa)
    }

    /// Squared Mahalanobis distance of a detection from a track's predicted box.
    fn mahalanobis2(&self, t: &BoxTrack, d: &BoxDetection) -> f64 {
        let z = measurement_of(&d.box_px);
        let s = t.cov.fixed_view::<4, 4>(0, 0).into_owned() + self.measurement_cov(t.mean[3].max(1.0), d.score);
        let y = z - t.mean.fixed_rows::<4>(0);
        s.try_inverse().map_or(f64::INFINITY, |inv| (y.transpose() * inv * y)[(0, 0)])
    }

    /// Cosine distance of a detection's embedding from a track's appearance
    /// (the smaller of the EMA's and the gallery's); `None` if either has none.
    fn appearance_distance(&self, t: &BoxTrack, d: &BoxDetection) -> Option<f64> {
        let e = d.embedding.as_deref()?;
        let ema = t.feature.as_deref().map(|f| cosine_distance(f, e));
        let gallery = t.gallery.iter().map(|g| cosine_distance(g, e)).fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x))));
        match (ema, gallery) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Stage 3's global assignment; pairs (track index, detection index).
    fn associate_first(&self, tracks: &[usize], cand: &[usize], dets: &[Option<BoxDetection>]) -> Vec<(usize, usize)> {
        let mut w = WeightMatrix::filled(tracks.len(), cand.len(), f64::NEG_INFINITY);
        for (r, &ti) in tracks.iter().enumerate() {
            let t = &self.tracks[ti];
            let predicted = t.box_px();
            for (c, &di) in cand.iter().enumerate() {
                let d = dets[di].as_ref().expect("candidates are valid");
                if self.mahalanobis2(t, d) > self.cfg.gate_chi2 {
                    continue;
                }
                let iou = predicted.iou(&d.box_px);
                let cost = match self.appearance_distance(t, d) {
                    Some(a) if a > self.cfg.max_cosine_distance => continue,
                    Some(a) => self.cfg.appearance_weight * a + (1.0 - self.cfg.appearance_weight) * (1.0 - iou),
                    // No appearance on one side: motion alone.
                    None => 1.0 - iou,
                };
                if cost <= self.cfg.max_cost {
                    w.set(r, c, self.cfg.max_cost - cost);
                }
            }
        }
        matched_pairs(&w, 0.0).into_iter().map(|(r, c)| (tracks[r], cand[c])).collect()
    }

    /// IoU assignment of `tracks` (predicted boxes) to detections `cand`, at least `min_iou`.
    fn associate_iou(&self, tracks: &[usize], cand: &[usize], dets: &[Option<BoxDetection>], min_iou: f64) -> Vec<(usize, usize)> {
        let mut w = WeightMatrix::filled(tracks.len(), cand.len(), f64::NEG_INFINITY);
        for (r, &ti) in tracks.iter().enumerate() {
            let predicted = self.tracks[ti].box_px();
            for (c, &di) in cand.iter().enumerate() {
                let iou = predicted.iou(&dets[di].as_ref().expect("candidates are valid").box_px);
                if iou >= min_iou {
                    w.set(r, c, iou);
                }
            }
        }
        matched_pairs(&w, min_iou).into_iter().map(|(r, c)| (tracks[r], cand[c])).collect()
    }

    /// Folds detection `d` into track `ti` (a hit); `feature`: whether its
    /// embedding may update the appearance.
    fn correct(&mut self, ti: usize, d: &BoxDetection, feature: bool) {
        let r = self.measurement_cov(self.tracks[ti].mean[3].max(1.0), d.score);
        let (n_init, momentum, gallery_size) = (self.cfg.n_init, self.cfg.ema_momentum, self.cfg.gallery_size);
        let t = &mut self.tracks[ti];
        let z = measurement_of(&d.box_px);
        let p_ht = t.cov.fixed_view::<8, 4>(0, 0).into_owned();
        let s = t.cov.fixed_view::<4, 4>(0, 0).into_owned() + r;
        if let Some(s_inv) = s.try_inverse() {
            let k = p_ht * s_inv;
            let y = z - t.mean.fixed_rows::<4>(0);
            t.mean += k * y;
            let mut h = SMatrix::<f64, 4, 8>::zeros();
            for i in 0..4 {
                h[(i, i)] = 1.0;
            }
            t.cov = (Cov::identity() - k * h) * t.cov;
            t.cov = 0.5 * (t.cov + t.cov.transpose());
        }
        if feature {
            if let Some(e) = &d.embedding {
                t.feature = Some(match &t.feature {
                    Some(f) if f.len() == e.len() => {
                        normalised(&f.iter().zip(e).map(|(a, b)| momentum * a + (1.0 - momentum) * b).collect::<Vec<_>>()).unwrap_or_else(|| e.clone())
                    }
                    _ => e.clone(),
                });
                if gallery_size > 0 {
                    t.gallery.push_back(e.clone());
                    while t.gallery.len() > gallery_size {
                        t.gallery.pop_front();
                    }
                }
            }
        }
        t.hits += 1;
        t.streak += 1;
        t.misses = 0;
        t.last_box = d.box_px;
        if t.state == BoxTrackState::Tentative && t.streak >= n_init {
            t.state = BoxTrackState::Confirmed;
        }
    }

    /// A new track from detection `d`; returns its ID.
    fn birth(&mut self, d: &BoxDetection, confirmed: bool) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        let z = measurement_of(&d.box_px);
        let mut mean = State::zeros();
        mean.fixed_rows_mut::<4>(0).copy_from(&z);
        let h = z[3].max(1.0);
        let mut cov = Cov::zeros();
        let (p, v) = (2.0 * self.cfg.measurement_std * h, self.cfg.initial_velocity_std * h);
        for k in 0..4 {
            cov[(k, k)] = p * p;
            // Sizes change far more slowly than people walk.
            let vk = if k < 2 { v } else { 0.1 * v };
            cov[(k + 4, k + 4)] = vk * vk;
        }
        let confirmed = confirmed || self.cfg.n_init <= 1;
        self.tracks.push(BoxTrack {
            id,
            state: if confirmed { BoxTrackState::Confirmed } else { BoxTrackState::Tentative },
            mean,
            cov,
            feature: d.embedding.clone(),
            gallery: d.embedding.iter().cloned().filter(|_| self.cfg.gallery_size > 0).collect(),
            hits: 1,
            streak: 1,
            misses: 0,
            last_box: d.box_px,
        });
        id
    }

    /// Removes tentative tracks that missed and confirmed ones missed too long; their IDs.
    fn deaths(&mut self) -> Vec<u64> {
        let max_age = self.cfg.max_age_frames;
        let mut gone = Vec::new();
        self.tracks.retain(|t| {
            let dead = match t.state {
                BoxTrackState::Tentative => t.misses > 0,
                BoxTrackState::Confirmed => t.misses > max_age,
            };
            if dead {
                gone.push(t.id);
            }
            !dead
        });
        gone
    }
}

/// A usable copy of a detection (finite box of positive area, finite score
/// clamped to [0, 1], unit-norm embedding), or `None`.
fn sanitise(d: &BoxDetection) -> Option<BoxDetection> {
    (d.box_px.is_finite() && d.box_px.area() > 0.0 && d.score.is_finite()).then(|| BoxDetection {
        box_px: d.box_px,
        score: d.score.clamp(0.0, 1.0),
        embedding: d.embedding.as_deref().and_then(normalised),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: f64, y: f64, score: f64, emb: Option<[f32; 3]>) -> BoxDetection {
        BoxDetection { box_px: BoxXyxy::new(x, y, x + 20.0, y + 50.0), score, embedding: emb.map(|e| e.to_vec()) }
    }

    #[test]
    fn a_walking_person_keeps_one_id_and_is_confirmed_after_n_init() {
        let mut t = BoxTracker::new(BoxTrackerConfig { confirm_first_frame: false, ..Default::default() });
        let mut ids = Vec::new();
        for f in 0..10 {
            let r = t.update(&[det(100.0 + 5.0 * f as f64, 100.0, 0.9, Some([1.0, 0.0, 0.0]))], f as f64 * 0.1);
            ids.push(r.assignment[0].unwrap());
            assert_eq!(t.is_confirmed(ids[f]), f >= 2, "frame {f}");
        }
        assert!(ids.iter().all(|&i| i == ids[0]));
    }

    #[test]
    fn bad_detections_are_dropped_not_tracked() {
        let mut t = BoxTracker::new(BoxTrackerConfig::default());
        let nan = BoxDetection { box_px: BoxXyxy::new(f64::NAN, 0.0, 1.0, 1.0), score: 0.9, embedding: None };
        let empty = BoxDetection { box_px: BoxXyxy::new(5.0, 5.0, 5.0, 9.0), score: 0.9, embedding: None };
        let bad_score = BoxDetection { score: f64::NAN, ..det(0.0, 0.0, 0.9, None) };
        let r = t.update(&[nan, empty, bad_score], 0.0);
        assert_eq!((r.dropped, r.assignment, t.tracks().len()), (3, vec![None, None, None], 0));
        let r = t.update(&[det(0.0, 0.0, 0.9, None)], f64::NAN);
        assert_eq!(r.created.len(), 1);
    }

    /// Runs `frames` (detections per frame, 10 fps) and returns the ID each detection got.
    fn run(cfg: BoxTrackerConfig, frames: &[Vec<BoxDetection>]) -> Vec<Vec<Option<u64>>> {
        let mut t = BoxTracker::new(cfg);
        frames.iter().enumerate().map(|(i, f)| t.update(f, i as f64 * 0.1).assignment).collect()
    }

    const RED: [f32; 3] = [1.0, 0.1, 0.0];
    const BLUE: [f32; 3] = [0.0, 0.1, 1.0];

    #[test]
    fn two_people_crossing_keep_their_ids_through_the_occlusion() {
        // A (red) walks right, B (blue) walks left on the same line, 8 px per
        // frame each; for frames 9-11 they overlap and the detector sees only
        // the front one (B); then both reappear on the far sides. Motion alone
        // would hand the IDs over; the appearance keeps them: A is ID 1, B is ID 2
        // in every frame where each is seen.
        let frames: Vec<Vec<BoxDetection>> = (0..22)
            .map(|f| {
                let (xa, xb) = (100.0 + 8.0 * f as f64, 260.0 - 8.0 * f as f64);
                let (a, b) = (det(xa, 100.0, 0.9, Some(RED)), det(xb, 100.0, 0.9, Some(BLUE)));
                if (9..=11).contains(&f) {
                    vec![b]
                } else {
                    vec![a, b]
                }
            })
            .collect();
        let ids = run(BoxTrackerConfig::default(), &frames);
        for (f, got) in ids.iter().enumerate() {
            let want = if (9..=11).contains(&f) { vec![Some(2)] } else { vec![Some(1), Some(2)] };
            assert_eq!(got, &want, "frame {f}");
        }
    }

    #[test]
    fn low_score_boxes_continue_a_track_but_never_start_one() {
        // One person seen at 0.9 for 5 frames, then at 0.3 (partly hidden) for
        // 3 frames: ByteTrack's second association keeps ID 1. A lone 0.3 box
        // elsewhere starts nothing.
        let frames: Vec<Vec<BoxDetection>> = (0..8)
            .map(|f| {
                let s = if f < 5 { 0.9 } else { 0.3 };
                vec![det(100.0 + 4.0 * f as f64, 100.0, s, Some(RED)), det(400.0, 300.0, 0.3, Some(BLUE))]
            })
            .collect();
        let ids = run(BoxTrackerConfig::default(), &frames);
        for (f, got) in ids.iter().enumerate() {
            assert_eq!(got, &vec![Some(1), None], "frame {f}");
        }
    }

    #[test]
    fn a_person_who_comes_back_within_max_age_keeps_the_id_and_later_gets_a_new_one() {
        // Standing still, unseen for 10 frames (kept: max_age 30), then for
        // 40 frames (deleted): ID 1, ID 1 again, then a new ID 2.
        let cfg = BoxTrackerConfig { max_age_frames: 30, ..Default::default() };
        let seen = |f: usize| f < 5 || (15..20).contains(&f) || f >= 60;
        let frames: Vec<Vec<BoxDetection>> = (0..65).map(|f| if seen(f) { vec![det(200.0, 100.0, 0.9, Some(RED))] } else { vec![] }).collect();
        let ids = run(cfg, &frames);
        assert!(ids[..20].iter().filter(|v| !v.is_empty()).all(|v| v == &vec![Some(1)]), "{ids:?}");
        assert!(ids[60..].iter().all(|v| v == &vec![Some(2)]), "{ids:?}");
    }

    #[test]
    fn a_confirmed_walker_missed_for_a_few_frames_is_output_at_the_prediction() {
        // 5 px per frame to the right; no detection in frames 12-14. With
        // coasting on (3 frames, 10 hits), the output keeps ID 1 there, unseen,
        // within a pixel of where the walker truly is; with it off, nothing.
        let truth = |f: usize| 100.0 + 5.0 * f as f64;
        let frames: Vec<Vec<BoxDetection>> = (0..18).map(|f| if (12..15).contains(&f) { vec![] } else { vec![det(truth(f), 100.0, 0.9, Some(RED))] }).collect();
        for coast in [0, 3] {
            let mut t = BoxTracker::new(BoxTrackerConfig { coast_output_frames: coast, coast_min_hits: 10, ..Default::default() });
            for (f, d) in frames.iter().enumerate() {
                t.update(d, f as f64 * 0.1);
                let out = t.output();
                if (12..15).contains(&f) && coast == 0 {
                    assert!(out.is_empty(), "frame {f}: {out:?}");
                    continue;
                }
                assert_eq!(out.len(), 1, "frame {f} coast {coast}");
                assert_eq!((out[0].id, out[0].seen), (1, !(12..15).contains(&f)), "frame {f}");
                assert!((out[0].box_px.x0 - truth(f)).abs() < 1.0, "frame {f}: {:?} vs x0 {}", out[0].box_px, truth(f));
            }
        }
    }

    #[test]
    fn settings_read_from_toml_and_unknown_fields_are_refused() {
        let c: BoxTrackerConfig = toml::from_str("n_init = 2\nmax_cost = 0.5\n").unwrap();
        assert_eq!((c.n_init, c.max_cost, c.max_age_frames), (2, 0.5, BoxTrackerConfig::default().max_age_frames));
        assert!(toml::from_str::<BoxTrackerConfig>("n_inti = 2\n").is_err());
    }
}
