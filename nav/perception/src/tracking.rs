//! DensePeds-style multi-person tracker over generic detections.
//!
//! Per cycle: (1) every track's state is predicted, in the world frame by one
//! F-RVO step of all world tracks together (so predictions respect each other);
//! camera-only tracks by F-RVO in their camera's image plane (foot points in
//! pixels, box width as shoulders, as DensePeds does); (2) step one matches
//! detections to tracks by the cosine similarity of their re-id embeddings,
//! only among the detections *around* each prediction (gated); (3) step two
//! matches what is left by the IoU of predicted and detected boxes (for
//! world-only detections, the IoU of person-sized squares around the positions)
//! with the Hungarian algorithm; (4) the life cycle advances: tentative ->
//! confirmed after `n_init` hits, confirmed -> lost on a miss, lost -> confirmed
//! on a hit, tentative or long-lost -> deleted. IDs are never reused.
//!
//! World-frame state: a Kalman filter over position and velocity whose mean
//! motion is F-RVO's and whose covariance grows by a constant-velocity model
//! with white-noise acceleration; each detection brings its own covariance
//! (a LiDAR fix is centimetres, a foot point at 15 m is metres along the ray),
//! so the gates are Mahalanobis gates and far, noisy sightings are smoothed
//! rather than followed. A same-camera box IoU match is vetoed when both
//! positions exist and fall outside each other's gate (overlapping boxes of
//! people at different depths).
//!
//! Multi-camera: detections carry their camera; box IoU only compares boxes of
//! the same camera, world gating works across cameras, and a second detection
//! of a person already matched this cycle from another camera (world positions
//! within `duplicate_radius_m`) is merged instead of starting a new track.

use std::collections::BTreeMap;

use nalgebra::{Matrix2, Matrix4, Matrix4x2};
use serde::{Deserialize, Serialize};

use crate::frvo::{self, FrvoConfig, Pedestrian, DEFAULT_SHOULDER_LENGTH_M, DEFAULT_SHOULDER_WIDTH_M};
use crate::geometry::BoxXyxy;
use crate::hungarian::{matched_pairs, WeightMatrix};
use crate::Vec2;

pub type CameraId = u32;

/// Height of a standing person, for the pixels-per-metre scale of image-plane F-RVO.
const PERSON_HEIGHT_M: f64 = 1.7;

/// One person detection, from any source: a box in a camera image, a world
/// position (from LiDAR depth or the ground plane), or both; optionally a re-id
/// appearance embedding.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection {
    pub camera: CameraId,
    pub box_px: Option<BoxXyxy>,
    pub position_world: Option<Vec2>,
    /// Covariance of `position_world` (m^2); `None`: `measurement_sigma_m` in every direction.
    pub position_covariance: Option<Matrix2<f64>>,
    pub embedding: Option<Vec<f32>>,
}

/// Track life cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackState {
    Tentative,
    Confirmed,
    Lost,
    Deleted,
}

/// Tracker settings; all have defaults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackerConfig {
    /// Consecutive hits that confirm a tentative track.
    pub n_init: u32,
    /// Misses a tentative track survives (0: the first miss deletes it).
    pub tentative_max_misses: u32,
    /// Consecutive misses after which a lost track is deleted.
    pub max_lost_misses: u32,
    /// World gate: squared Mahalanobis distance of a detection from a track's
    /// predicted position (9.21: 99 % for two degrees of freedom). Appearance
    /// matching only looks inside it, and world matches outside it are refused.
    pub gate_chi2: f64,
    /// ...or, for camera-only tracks, in the image, whose foot point is within this many predicted box
    /// heights of the predicted foot point.
    pub appearance_gate_box_heights: f64,
    /// Lowest cosine similarity accepted in step one.
    pub min_cosine: f64,
    /// Lowest IoU accepted in step two.
    pub min_iou: f64,
    /// Weight of the old embedding in the running mean (0: latest only).
    pub embedding_momentum: f32,
    /// Side of the person-sized square used for world-frame IoU, metres.
    pub world_box_m: f64,
    /// World filter: white-noise acceleration of a walking person (m/s^2), the
    /// position error of a detection without a covariance (m), the velocity
    /// uncertainty of a new track (m/s).
    pub process_accel_sigma_mps2: f64,
    pub measurement_sigma_m: f64,
    pub initial_velocity_sigma_mps: f64,
    /// Image plane: alpha-beta gain on the foot point's pixel velocity.
    pub filter_beta: f64,
    /// Step three re-acquires a lost track only within this distance of its
    /// prediction, however wide its covariance has grown, metres.
    pub reacquire_radius_m: f64,
    /// Boxes narrower than this are compared at this width, pixels (a person
    /// 10 m from an 80°, 640 px camera; farther ones are narrower and their
    /// boxes' edge noise is a large part of their width).
    pub iou_min_width_px: f64,
    /// A newly confirmed track inside a lost track's world gate (their two
    /// covariances together) and at most this far from its prediction is
    /// that person back, metres (0: never).
    pub handover_radius_m: f64,
    /// Same-camera weight = box IoU x (floor + (1 - floor) x world-square
    /// IoU): 1 ignores the world positions, 0 lets them veto.
    pub world_weight_floor: f64,
    /// Image plane: gain of the box's width and height towards each detection's (1: no smoothing).
    pub box_size_alpha: f64,
    /// Time constant of the preferred velocity (the smoothed velocity), seconds.
    pub preferred_time_constant_s: f64,
    /// Another camera's detection this close to a track matched this cycle is the same person, metres.
    pub duplicate_radius_m: f64,
    /// Longest prediction step; larger clock jumps are clamped (and logged), seconds.
    pub max_dt_s: f64,
    /// F-RVO sub-step length, seconds.
    pub frvo_substep_s: f64,
    pub frvo: FrvoConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            n_init: 3,
            tentative_max_misses: 0,
            max_lost_misses: 50,
            gate_chi2: 9.21,
            appearance_gate_box_heights: 0.5,
            min_cosine: 0.6,
            min_iou: 0.1,
            embedding_momentum: 0.8,
            world_box_m: 1.0,
            process_accel_sigma_mps2: 1.0,
            measurement_sigma_m: 0.1,
            initial_velocity_sigma_mps: 1.0,
            filter_beta: 0.5,
            reacquire_radius_m: 1.0,
            iou_min_width_px: 20.0,
            handover_radius_m: 3.5,
            world_weight_floor: 0.5,
            box_size_alpha: 0.3,
            preferred_time_constant_s: 1.0,
            duplicate_radius_m: 0.5,
            max_dt_s: 1.0,
            frvo_substep_s: 0.1,
            frvo: FrvoConfig::default(),
        }
    }
}

/// One tracked person.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: u64,
    pub state: TrackState,
    /// Camera of the latest box.
    pub camera: CameraId,
    /// Latest (or predicted, after a miss) box in `camera`'s image.
    pub box_px: Option<BoxXyxy>,
    /// Foot point velocity in the image (measured), pixels per second.
    pub box_velocity_px: Vec2,
    /// Smoothed foot point velocity: the preferred velocity of image-plane F-RVO.
    pub box_preferred_px: Vec2,
    /// Where the foot point would be at this cycle by its measured velocity alone.
    box_cv_foot: Option<Vec2>,
    /// F-RVO state in the world frame, when the detections have positions.
    pub pedestrian: Option<Pedestrian>,
    /// Measured velocity (alpha-beta filter), world frame. Kept apart from the
    /// F-RVO velocity: the motion model predicts where people go, but must not
    /// feed its own avoidance manoeuvres back in as if they had been observed.
    pub velocity_measured: Vec2,
    /// Where the track would be at this cycle by its measured velocity alone.
    cv_prediction: Option<Vec2>,
    /// Covariance of the world state `[x, y, vx, vy]`.
    pub covariance: Matrix4<f64>,
    /// Unit-norm running mean of the appearance embeddings.
    pub embedding: Option<Vec<f32>>,
    /// Total hits, consecutive misses, cycles since creation.
    pub hits: u32,
    pub misses: u32,
    pub age: u32,
}

impl Track {
    pub fn is_confirmed(&self) -> bool {
        self.state == TrackState::Confirmed
    }
    pub fn position_world(&self) -> Option<Vec2> {
        self.pedestrian.map(|p| p.position)
    }
}

/// What one update did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UpdateReport {
    /// For every input detection, the ID of the track it went to (`None`: dropped as invalid).
    pub assignment: Vec<Option<u64>>,
    /// Detections matched in step one (appearance) and step two (IoU).
    pub matched_appearance: usize,
    pub matched_iou: usize,
    /// Detections matched to lost tracks by their world gate (step three).
    pub reacquired: usize,
    /// Tracks confirmed this cycle that a lost track took over: (newcomer's ID, the kept ID).
    pub handed_over: Vec<(u64, u64)>,
    /// Detections merged into a track seen this cycle by another camera.
    pub merged_duplicates: usize,
    pub created: Vec<u64>,
    pub deleted: Vec<u64>,
    /// Invalid detections dropped (non-finite, empty box, nothing to locate).
    pub dropped: usize,
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    tracks: Vec<Track>,
    next_id: u64,
    last_time_s: Option<f64>,
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    if a.len() != b.len() {
        return f64::NEG_INFINITY;
    }
    // Both unit norm (tracks keep theirs normalised, detections are normalised on entry).
    a.iter().zip(b).map(|(x, y)| (*x as f64) * (*y as f64)).sum()
}

fn normalised(e: &[f32]) -> Option<Vec<f32>> {
    let n = e.iter().map(|x| (*x as f64) * (*x as f64)).sum::<f64>().sqrt();
    (n.is_finite() && n > 1e-12 && !e.is_empty()).then(|| e.iter().map(|x| (*x as f64 / n) as f32).collect())
}

/// Constant-velocity transition of `[x, y, vx, vy]` over `dt`.
fn transition(dt: f64) -> Matrix4<f64> {
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    f
}

/// White-noise acceleration process noise over `dt`.
fn process_noise(dt: f64, accel_sigma: f64) -> Matrix4<f64> {
    let q = accel_sigma * accel_sigma;
    let (a, b, c) = (q * dt.powi(4) / 4.0, q * dt.powi(3) / 2.0, q * dt * dt);
    Matrix4::new(a, 0.0, b, 0.0, 0.0, a, 0.0, b, b, 0.0, c, 0.0, 0.0, b, 0.0, c)
}

impl Tracker {
    pub fn new(cfg: TrackerConfig) -> Self {
        Self { cfg, tracks: Vec::new(), next_id: 1, last_time_s: None }
    }

    /// Live tracks (tentative, confirmed, lost).
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    pub fn confirmed(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().filter(|t| t.is_confirmed())
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// Cleans one detection; `None` if nothing usable is left.
    fn sanitise(d: &Detection) -> Option<Detection> {
        let box_px = d.box_px.filter(|b| b.is_finite() && b.area() > 0.0);
        let position_world = d.position_world.filter(|p| p.iter().all(|x| x.is_finite()));
        // A covariance must be symmetric positive definite to be used.
        let position_covariance = d.position_covariance.filter(|c| {
            c.iter().all(|x| x.is_finite()) && (c[(0, 1)] - c[(1, 0)]).abs() <= 1e-9 * c.abs().max() && c[(0, 0)] > 0.0 && c.determinant() > 0.0
        });
        if d.position_covariance.is_some() && position_covariance.is_none() && position_world.is_some() {
            tracing::warn!(covariance = ?d.position_covariance, "invalid position covariance: using the default measurement error");
        }
        let embedding = d.embedding.as_deref().and_then(normalised);
        (box_px.is_some() || position_world.is_some()).then_some(Detection {
            camera: d.camera,
            box_px,
            position_world,
            position_covariance,
            embedding,
        })
    }

    /// Step from the last update to `time_s`, guarded against clock trouble.
    fn step_dt(&mut self, time_s: f64) -> f64 {
        if !time_s.is_finite() {
            tracing::warn!(time_s, "non-finite detection time: no motion predicted this cycle");
            return 0.0;
        }
        let dt = match self.last_time_s {
            None => 0.0,
            Some(t) => time_s - t,
        };
        self.last_time_s = Some(time_s);
        if dt < 0.0 {
            tracing::warn!(dt, "clock went backwards: no motion predicted this cycle");
            0.0
        } else if dt > self.cfg.max_dt_s {
            tracing::warn!(dt, max = self.cfg.max_dt_s, "clock jumped: prediction step clamped");
            self.cfg.max_dt_s
        } else {
            dt
        }
    }

    /// Moves every track to its predicted state after `dt` seconds.
    fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let world: Vec<usize> = (0..self.tracks.len()).filter(|&i| self.tracks[i].pedestrian.is_some()).collect();
        let peds: Vec<Pedestrian> = world.iter().filter_map(|&i| self.tracks[i].pedestrian).collect();
        if !peds.is_empty() {
            let n = (dt / self.cfg.frvo_substep_s.max(1e-3)).ceil().max(1.0) as usize;
            let h = dt / n as f64;
            let mut state = peds;
            for _ in 0..n {
                state = frvo::step(&state, &self.cfg.frvo, h);
            }
            let (f, q) = (transition(dt), process_noise(dt, self.cfg.process_accel_sigma_mps2));
            for (&i, p) in world.iter().zip(state) {
                let t = &mut self.tracks[i];
                t.cv_prediction = t.pedestrian.map(|q| q.position + t.velocity_measured * dt);
                t.pedestrian = Some(p);
                t.covariance = f * t.covariance * f.transpose() + q;
            }
        }
        // Camera-only tracks: F-RVO in each camera's image plane, as DensePeds
        // predicts boxes; tracks with a world state move their box at its own
        // pixel velocity (their F-RVO prediction is the world one above).
        let mut by_camera: BTreeMap<CameraId, Vec<usize>> = BTreeMap::new();
        for (i, t) in self.tracks.iter_mut().enumerate() {
            let Some(b) = t.box_px else { continue };
            t.box_cv_foot = Some(b.foot() + t.box_velocity_px * dt);
            if t.pedestrian.is_none() {
                by_camera.entry(t.camera).or_default().push(i);
            } else {
                t.box_px = Some(b.with_foot(b.foot() + t.box_velocity_px * dt));
            }
        }
        for idx in by_camera.values() {
            self.predict_in_image(idx, dt);
        }
    }

    /// One image-plane F-RVO prediction of the camera-only tracks `idx` (all in
    /// one camera). Pixels stand in for metres: the scale is the median box
    /// height over a standing person's height, the shoulders are the box width.
    fn predict_in_image(&mut self, idx: &[usize], dt: f64) {
        let mut heights: Vec<f64> = idx.iter().filter_map(|&i| self.tracks[i].box_px.map(|b| b.height())).collect();
        heights.sort_by(|a, b| a.total_cmp(b));
        let px_per_m = heights.get(heights.len() / 2).copied().unwrap_or(0.0) / PERSON_HEIGHT_M;
        let boxes: Vec<BoxXyxy> = idx.iter().filter_map(|&i| self.tracks[i].box_px).collect();
        if !(px_per_m.is_finite() && px_per_m > 0.0) || boxes.len() != idx.len() {
            for &i in idx {
                let t = &mut self.tracks[i];
                if let (Some(b), Some(f)) = (t.box_px, t.box_cv_foot) {
                    t.box_px = Some(b.with_foot(f));
                }
            }
            return;
        }
        let m = &self.cfg.frvo;
        let cfg_px = FrvoConfig {
            neighbor_range_m: m.neighbor_range_m * px_per_m,
            max_speed_mps: m.max_speed_mps * px_per_m,
            personal_space_m: m.personal_space_m * px_per_m,
            min_facing_speed_mps: m.min_facing_speed_mps * px_per_m,
            ..m.clone()
        };
        let peds: Vec<Pedestrian> = idx
            .iter()
            .zip(&boxes)
            .map(|(&i, b)| {
                let t = &self.tracks[i];
                Pedestrian {
                    position: b.foot(),
                    velocity: t.box_velocity_px,
                    preferred_velocity: t.box_preferred_px,
                    shoulder_length: b.width(),
                    shoulder_width: b.width() * DEFAULT_SHOULDER_WIDTH_M / DEFAULT_SHOULDER_LENGTH_M,
                }
            })
            .collect();
        let n = (dt / self.cfg.frvo_substep_s.max(1e-3)).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut state = peds;
        for _ in 0..n {
            state = frvo::step(&state, &cfg_px, h);
        }
        for ((&i, b), p) in idx.iter().zip(&boxes).zip(state) {
            self.tracks[i].box_px = Some(b.with_foot(p.position));
        }
    }

    /// Measurement covariance of a (sanitised) detection.
    fn measurement_covariance(&self, d: &Detection) -> Matrix2<f64> {
        d.position_covariance.unwrap_or_else(|| Matrix2::identity() * self.cfg.measurement_sigma_m.powi(2))
    }

    /// Squared Mahalanobis distance of `d`'s position from `t`'s prediction
    /// (`None` unless both have world positions).
    fn mahalanobis2(&self, t: &Track, d: &Detection) -> Option<f64> {
        let (p, z) = (t.position_world()?, d.position_world?);
        let s = t.covariance.fixed_view::<2, 2>(0, 0) + self.measurement_covariance(d);
        let y = z - p;
        Some(s.try_inverse().map_or(f64::INFINITY, |inv| (y.transpose() * inv * y)[(0, 0)]))
    }

    /// Whether detection `d` is in track `t`'s gate for appearance matching.
    fn in_gate(&self, t: &Track, d: &Detection) -> bool {
        if let Some(m2) = self.mahalanobis2(t, d) {
            return m2 <= self.cfg.gate_chi2;
        }
        match (t.box_px, d.box_px) {
            (Some(a), Some(b)) if t.camera == d.camera => {
                (a.foot() - b.foot()).norm() <= self.cfg.appearance_gate_box_heights * a.height()
            }
            _ => false,
        }
    }

    /// Step-two weight (0: no match): box IoU in the same camera (at least
    /// `min_iou`), scaled down where the world positions disagree (see
    /// `world_weight_floor`); else the IoU of person-sized squares around the
    /// positions (widened by the uncertainty), at least `min_iou`.
    /// Deliberately not gated by the Mahalanobis distance: people swerve and
    /// LiDAR clusters jump, the innovations are heavy-tailed, and on the
    /// simulator a world veto split more tracks than it saved
    /// (2.43 vs 2.30 ID switches per 100 track-frames); likelihood weights
    /// let wide, long-lost tracks compete with fresh ones and swapped
    /// neighbours' IDs on ETH/UCY (2.2 vs 0.35 on HOTEL).
    fn overlap(&self, t: &Track, d: &Detection) -> f64 {
        match (t.box_px, d.box_px) {
            (Some(a), Some(b)) if t.camera == d.camera => {
                // Far away a person is a few pixels wide and box noise alone
                // can make two boxes of them miss each other: both are
                // compared at least `iou_min_width_px` wide.
                let w = self.cfg.iou_min_width_px;
                let image = a.widened_to(w).iou(&b.widened_to(w));
                if image < self.cfg.min_iou {
                    return 0.0;
                }
                // Overlapping boxes of people at different depths: the
                // world positions tell them apart, without a veto.
                let floor = self.cfg.world_weight_floor.clamp(0.0, 1.0);
                self.world_overlap(t, d).map_or(image, |w| image * (floor + (1.0 - floor) * w))
            }
            _ => self.world_overlap(t, d).filter(|w| *w >= self.cfg.min_iou).unwrap_or(0.0),
        }
    }

    /// IoU of person-sized squares around the track's and the detection's
    /// world positions, widened to two standard deviations of the
    /// detection's error along each axis (not the track's: a long-lost
    /// track's wide covariance would let it steal its neighbours' detections).
    fn world_overlap(&self, t: &Track, d: &Detection) -> Option<f64> {
        let (p, q) = (t.position_world()?, d.position_world?);
        let s = self.measurement_covariance(d);
        let half = 0.5 * self.cfg.world_box_m;
        let (hx, hy) = (half.max(2.0 * s[(0, 0)].max(0.0).sqrt()), half.max(2.0 * s[(1, 1)].max(0.0).sqrt()));
        let rect = |c: Vec2| BoxXyxy::new(c.x - hx, c.y - hy, c.x + hx, c.y + hy);
        Some(rect(p).iou(&rect(q)))
    }

    /// Folds detection `d` into track `ti` (a hit).
    fn correct(&mut self, ti: usize, d: &Detection, dt: f64) {
        let cfg = &self.cfg;
        let t = &mut self.tracks[ti];
        if let Some(z) = d.position_world {
            let r = d.position_covariance.unwrap_or_else(|| Matrix2::identity() * cfg.measurement_sigma_m.powi(2));
            t.pedestrian = Some(match t.pedestrian {
                None => {
                    let mut p0 = Matrix4::zeros();
                    p0.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
                    p0.fixed_view_mut::<2, 2>(2, 2).copy_from(&(Matrix2::identity() * cfg.initial_velocity_sigma_mps.powi(2)));
                    t.covariance = p0;
                    Pedestrian::new(z, Vec2::zeros(), Vec2::zeros())
                }
                Some(mut p) => {
                    // Kalman gain of the position measurement.
                    let s_inv = (t.covariance.fixed_view::<2, 2>(0, 0) + r).try_inverse().unwrap_or_else(Matrix2::zeros);
                    let k: Matrix4x2<f64> = t.covariance.fixed_view::<4, 2>(0, 0) * s_inv;
                    // Position: the F-RVO prediction corrected by the detection.
                    p.position += k.fixed_view::<2, 2>(0, 0) * (z - p.position);
                    if dt > 0.0 {
                        // Velocity: corrected against the constant-velocity prediction.
                        let residual = z - t.cv_prediction.unwrap_or(p.position);
                        let mut v = t.velocity_measured + k.fixed_view::<2, 2>(2, 0) * residual;
                        let speed = v.norm();
                        if speed > cfg.frvo.max_speed_mps {
                            v *= cfg.frvo.max_speed_mps / speed;
                        }
                        t.velocity_measured = v;
                        p.velocity = v;
                        let k = if cfg.preferred_time_constant_s > 0.0 {
                            (dt / cfg.preferred_time_constant_s).min(1.0)
                        } else {
                            1.0
                        };
                        p.preferred_velocity += k * (v - p.preferred_velocity);
                    }
                    // Joseph form: stays symmetric positive definite.
                    let mut h = nalgebra::Matrix2x4::zeros();
                    h[(0, 0)] = 1.0;
                    h[(1, 1)] = 1.0;
                    let a = Matrix4::identity() - k * h;
                    t.covariance = a * t.covariance * a.transpose() + k * r * k.transpose();
                    p
                }
            });
        }
        if let Some(b) = d.box_px {
            if let Some(prev) = t.box_px.filter(|_| t.camera == d.camera && dt > 0.0) {
                // The velocity is corrected against the constant-velocity
                // prediction, not the F-RVO one (see `velocity_measured`).
                let r = b.foot() - t.box_cv_foot.unwrap_or(prev.foot());
                t.box_velocity_px += (cfg.filter_beta / dt) * r;
                let k = if cfg.preferred_time_constant_s > 0.0 {
                    (dt / cfg.preferred_time_constant_s).min(1.0)
                } else {
                    1.0
                };
                t.box_preferred_px += k * (t.box_velocity_px - t.box_preferred_px);
            } else if t.camera != d.camera {
                // New camera, new image plane: pixel motion starts afresh.
                t.box_velocity_px = Vec2::zeros();
                t.box_preferred_px = Vec2::zeros();
            }
            // The box keeps the detection's foot point and a smoothed size:
            // far away a person is a few pixels wide and the detector's edge
            // noise alone would make consecutive boxes miss each other.
            t.box_px = Some(match t.box_px.filter(|_| t.camera == d.camera) {
                Some(prev) if cfg.box_size_alpha < 1.0 => {
                    let a = cfg.box_size_alpha.clamp(0.0, 1.0);
                    let (w, h) = (prev.width() + a * (b.width() - prev.width()), prev.height() + a * (b.height() - prev.height()));
                    let f = b.foot();
                    BoxXyxy::new(f.x - 0.5 * w, f.y - h, f.x + 0.5 * w, f.y)
                }
                _ => b,
            });
            t.camera = d.camera;
        }
        if let Some(e) = &d.embedding {
            t.embedding = Some(match &t.embedding {
                Some(old) if old.len() == e.len() => {
                    let m = cfg.embedding_momentum;
                    let mixed: Vec<f32> = old.iter().zip(e).map(|(a, b)| m * a + (1.0 - m) * b).collect();
                    normalised(&mixed).unwrap_or_else(|| e.clone())
                }
                _ => e.clone(),
            });
        }
        t.hits += 1;
        t.misses = 0;
        t.state = match t.state {
            TrackState::Tentative if t.hits >= cfg.n_init => TrackState::Confirmed,
            TrackState::Lost => TrackState::Confirmed,
            s => s,
        };
    }

    /// One tracking cycle with this cycle's detections (from all cameras) taken at `time_s`.
    pub fn update(&mut self, detections: &[Detection], time_s: f64) -> UpdateReport {
        let mut report = UpdateReport { assignment: vec![None; detections.len()], ..Default::default() };
        let dt = self.step_dt(time_s);
        self.predict(dt);
        for t in &mut self.tracks {
            t.age += 1;
        }

        let clean: Vec<Option<Detection>> = detections.iter().map(Self::sanitise).collect();
        report.dropped = clean.iter().filter(|d| d.is_none()).count();
        if report.dropped > 0 {
            tracing::warn!(dropped = report.dropped, "invalid detections dropped");
        }
        let mut det_free: Vec<usize> = (0..clean.len()).filter(|&j| clean[j].is_some()).collect();
        let mut track_free: Vec<usize> = (0..self.tracks.len()).collect();
        let mut matches: Vec<(usize, usize)> = Vec::new();

        // Step one: appearance among gated detections.
        let app_tracks: Vec<usize> = track_free.iter().copied().filter(|&i| self.tracks[i].embedding.is_some()).collect();
        let app_dets: Vec<usize> =
            det_free.iter().copied().filter(|&j| clean[j].as_ref().is_some_and(|d| d.embedding.is_some())).collect();
        if !app_tracks.is_empty() && !app_dets.is_empty() {
            let mut w = WeightMatrix::filled(app_tracks.len(), app_dets.len(), f64::NEG_INFINITY);
            for (r, &i) in app_tracks.iter().enumerate() {
                let t = &self.tracks[i];
                for (c, &j) in app_dets.iter().enumerate() {
                    let Some(d) = clean[j].as_ref() else { continue };
                    if let (Some(te), Some(de)) = (&t.embedding, &d.embedding) {
                        if self.in_gate(t, d) {
                            w.set(r, c, cosine(te, de));
                        }
                    }
                }
            }
            for (r, c) in matched_pairs(&w, self.cfg.min_cosine) {
                matches.push((app_tracks[r], app_dets[c]));
            }
            report.matched_appearance = matches.len();
        }
        track_free.retain(|i| !matches.iter().any(|m| m.0 == *i));
        det_free.retain(|j| !matches.iter().any(|m| m.1 == *j));

        // Step two: IoU Hungarian on the rest. (A DeepSORT-style matching
        // cascade, tracks seen last cycle first, was measured here: fewer ID
        // switches beyond 10 m, more within, so not used.)
        if !track_free.is_empty() && !det_free.is_empty() {
            let mut w = WeightMatrix::filled(track_free.len(), det_free.len(), 0.0);
            for (r, &i) in track_free.iter().enumerate() {
                for (c, &j) in det_free.iter().enumerate() {
                    if let Some(d) = clean[j].as_ref() {
                        w.set(r, c, self.overlap(&self.tracks[i], d));
                    }
                }
            }
            let before = matches.len();
            for (r, c) in matched_pairs(&w, 1e-12) {
                matches.push((track_free[r], det_free[c]));
            }
            report.matched_iou = matches.len() - before;
        }

        // Step three: re-acquisition. A person reappearing after an
        // occlusion, or whose box jumped this cycle, may not overlap the
        // predicted box but is still inside the world gate of their confirmed
        // track (and within `reacquire_radius_m` of it, however wide its
        // covariance has grown, or a crowded doorway would hand newcomers the
        // IDs of those who left). Only detections that would otherwise start
        // a new track take part, so no match is taken away; and tracks take
        // part in order of their misses (a cascade, as DeepSORT's): a wide,
        // long-lost track is closer in Mahalanobis terms to everything and
        // must not win over the track that saw this person last cycle.
        track_free.retain(|i| !matches.iter().any(|m| m.0 == *i));
        det_free.retain(|j| !matches.iter().any(|m| m.1 == *j));
        let mut unmatched: Vec<usize> = track_free.iter().copied().filter(|&i| self.tracks[i].hits >= self.cfg.n_init).collect();
        unmatched.sort_by_key(|&i| self.tracks[i].misses);
        let before = matches.len();
        for tier in unmatched.chunk_by(|&a, &b| self.tracks[a].misses == self.tracks[b].misses) {
            if det_free.is_empty() {
                break;
            }
            let mut w = WeightMatrix::filled(tier.len(), det_free.len(), 0.0);
            for (r, &i) in tier.iter().enumerate() {
                for (c, &j) in det_free.iter().enumerate() {
                    let Some(d) = clean[j].as_ref() else { continue };
                    let near = self.tracks[i].position_world().zip(d.position_world).is_some_and(|(p, q)| (p - q).norm() <= self.cfg.reacquire_radius_m);
                    if let Some(m2) = self.mahalanobis2(&self.tracks[i], d).filter(|m2| near && *m2 <= self.cfg.gate_chi2) {
                        w.set(r, c, 1.0 - m2 / (2.0 * self.cfg.gate_chi2));
                    }
                }
            }
            let tier_matches: Vec<(usize, usize)> = matched_pairs(&w, 1e-12).into_iter().map(|(r, c)| (tier[r], det_free[c])).collect();
            det_free.retain(|j| !tier_matches.iter().any(|m| m.1 == *j));
            matches.extend(tier_matches);
        }
        report.reacquired = matches.len() - before;

        for &(i, j) in &matches {
            if let Some(d) = clean[j].as_ref() {
                self.correct(i, d, dt);
                report.assignment[j] = Some(self.tracks[i].id);
            }
        }

        // Misses and the life cycle.
        for (i, t) in self.tracks.iter_mut().enumerate() {
            if matches.iter().any(|m| m.0 == i) {
                continue;
            }
            t.misses += 1;
            t.state = match t.state {
                TrackState::Tentative if t.misses > self.cfg.tentative_max_misses => TrackState::Deleted,
                TrackState::Confirmed => TrackState::Lost,
                TrackState::Lost if t.misses > self.cfg.max_lost_misses => TrackState::Deleted,
                s => s,
            };
        }

        // Hand-over: a track confirmed this cycle that stands inside a lost
        // track's gate is that person back (too far from the prediction to be
        // re-acquired at first sight, but three sightings agree): the lost
        // track takes over its state and keeps its old ID. (Seeds 1-3 of the
        // simulator: 0.97-1.10 -> 0.88-0.95 ID switches per 100 track-frames;
        // ETH/UCY fewer too.)
        let just_confirmed: Vec<usize> = matches
            .iter()
            .map(|m| m.0)
            .filter(|&i| self.tracks[i].state == TrackState::Confirmed && self.tracks[i].hits == self.cfg.n_init)
            .collect();
        for i in just_confirmed {
            let Some(p) = self.tracks[i].position_world() else { continue };
            let lost = (0..self.tracks.len())
                .filter(|&k| k != i && self.tracks[k].state == TrackState::Lost)
                .filter_map(|k| {
                    let y = p - self.tracks[k].position_world()?;
                    // Inside the lost track's gate, its covariance and the newcomer's together.
                    let s = self.tracks[k].covariance.fixed_view::<2, 2>(0, 0) + self.tracks[i].covariance.fixed_view::<2, 2>(0, 0);
                    let m2 = s.try_inverse().map_or(f64::INFINITY, |inv| (y.transpose() * inv * y)[(0, 0)]);
                    (m2 <= self.cfg.gate_chi2).then_some((k, y.norm()))
                })
                .filter(|(_, d)| *d <= self.cfg.handover_radius_m)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((k, _)) = lost {
                let newcomer = self.tracks[i].clone();
                let old = &self.tracks[k];
                let (old_id, hits, age) = (old.id, old.hits + newcomer.hits, old.age);
                let embedding = old.embedding.clone().or(newcomer.embedding.clone());
                let new_id = newcomer.id;
                self.tracks[k] = Track { id: old_id, hits, age, embedding, state: TrackState::Confirmed, misses: 0, ..newcomer };
                self.tracks[i].state = TrackState::Deleted;
                for a in report.assignment.iter_mut().filter(|a| **a == Some(new_id)) {
                    *a = Some(old_id);
                }
                report.handed_over.push((new_id, old_id));
            }
        }

        // Unmatched detections: duplicates of a person seen by another camera, or new tracks.
        let matched_now: Vec<usize> = matches.iter().map(|m| m.0).collect();
        for (j, d) in clean.iter().enumerate() {
            let Some(d) = d.as_ref() else { continue };
            if report.assignment[j].is_some() {
                continue;
            }
            let duplicate_of = d.position_world.and_then(|q| {
                matched_now.iter().copied().find(|&i| {
                    let t = &self.tracks[i];
                    t.camera != d.camera
                        && t.position_world().is_some_and(|p| (p - q).norm() <= self.cfg.duplicate_radius_m)
                })
            });
            if let Some(i) = duplicate_of {
                report.assignment[j] = Some(self.tracks[i].id);
                report.merged_duplicates += 1;
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.tracks.push(Track {
                id,
                state: TrackState::Tentative,
                camera: d.camera,
                box_px: None,
                box_velocity_px: Vec2::zeros(),
                box_preferred_px: Vec2::zeros(),
                box_cv_foot: None,
                pedestrian: None,
                velocity_measured: Vec2::zeros(),
                cv_prediction: None,
                covariance: Matrix4::zeros(),
                embedding: None,
                hits: 0,
                misses: 0,
                age: 1,
            });
            // The first detection is the first hit (a zero step: no velocity yet).
            self.correct(self.tracks.len() - 1, d, 0.0);
            report.assignment[j] = Some(id);
            report.created.push(id);
        }

        report.deleted = self.tracks.iter().filter(|t| t.state == TrackState::Deleted).map(|t| t.id).collect();
        self.tracks.retain(|t| t.state != TrackState::Deleted);
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64) -> Detection {
        Detection { position_world: Some(Vec2::new(x, y)), ..Default::default() }
    }

    #[test]
    fn life_cycle_tentative_confirmed_lost_deleted() {
        let cfg = TrackerConfig { n_init: 3, max_lost_misses: 2, ..TrackerConfig::default() };
        let mut tr = Tracker::new(cfg);
        let r = tr.update(&[at(0.0, 0.0)], 0.0);
        let id = r.created[0];
        assert_eq!(tr.tracks()[0].state, TrackState::Tentative);
        tr.update(&[at(0.1, 0.0)], 0.1);
        assert_eq!(tr.tracks()[0].state, TrackState::Tentative);
        tr.update(&[at(0.2, 0.0)], 0.2);
        assert_eq!(tr.tracks()[0].state, TrackState::Confirmed);
        // Two misses: lost, still there.
        tr.update(&[], 0.3);
        assert_eq!(tr.tracks()[0].state, TrackState::Lost);
        tr.update(&[], 0.4);
        // Seen again near where it was predicted to be: same ID, confirmed again.
        let r = tr.update(&[at(0.5, 0.0)], 0.5);
        assert_eq!(r.assignment, vec![Some(id)]);
        assert_eq!(tr.tracks()[0].state, TrackState::Confirmed);
        // Three misses (> max_lost_misses = 2): deleted.
        tr.update(&[], 0.6);
        tr.update(&[], 0.7);
        let r = tr.update(&[], 0.8);
        assert_eq!(r.deleted, vec![id]);
        assert!(tr.tracks().is_empty());
        // A tentative track that misses once is deleted at once; IDs are not reused.
        let r = tr.update(&[at(5.0, 5.0)], 0.9);
        assert!(r.created[0] > id);
        let r = tr.update(&[], 1.0);
        assert_eq!(r.deleted.len(), 1);
    }

    /// A walker seen from far away: metres of error along the viewing ray
    /// (x), centimetres across it. Given that covariance the tracker keeps one
    /// track, smooths the range and keeps the bearing; told nothing (the
    /// default 0.1 m), it takes the jumps for other people and splits.
    #[test]
    fn anisotropic_measurements_are_smoothed_along_the_ray() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut gauss = move || -> f64 { (0..12).map(|_| rng.gen::<f64>()).sum::<f64>() - 6.0 };
        let cov = Matrix2::new(0.8f64.powi(2), 0.0, 0.0, 0.05f64.powi(2));
        let mut with_cov = Tracker::new(TrackerConfig::default());
        let mut without = Tracker::new(TrackerConfig::default());
        let (mut err_track, mut err_raw) = (0.0, 0.0);
        for k in 0..100 {
            let t = 0.1 * k as f64;
            let truth = Vec2::new(15.0, -2.0 + 1.0 * t);
            let z = truth + Vec2::new(0.8 * gauss(), 0.05 * gauss());
            let det = |c: Option<Matrix2<f64>>| Detection { position_world: Some(z), position_covariance: c, ..Default::default() };
            with_cov.update(&[det(Some(cov))], t);
            without.update(&[det(None)], t);
            if k >= 20 {
                err_track += (with_cov.tracks()[0].position_world().unwrap() - truth).norm_squared();
                err_raw += (z - truth).norm_squared();
            }
        }
        let (track, raw) = ((err_track / 80.0).sqrt(), (err_raw / 80.0).sqrt());
        assert_eq!(with_cov.tracks().len(), 1);
        assert_eq!(with_cov.tracks()[0].id, 1, "one track from start to end");
        assert!(without.tracks().iter().map(|t| t.id).max() > Some(1), "the uninformed tracker splits");
        assert!(track < 0.5 * raw, "filtered {track:.3} m vs raw {raw:.3} m");
        // The track's own covariance reflects the anisotropy.
        let p = with_cov.tracks()[0].covariance;
        assert!(p[(0, 0)] > 10.0 * p[(1, 1)], "{p}");
    }

    /// After five hidden cycles the person's box no longer overlaps the
    /// coasting one (the camera's view of them jumped), but their world
    /// position is where the track predicts: step three keeps the ID.
    #[test]
    fn reappearing_person_is_reacquired_by_the_world_gate() {
        let mut tracker = Tracker::new(TrackerConfig::default());
        let det = |t: f64, box_x: f64| Detection {
            camera: 0,
            box_px: Some(BoxXyxy::new(box_x, 100.0, box_x + 20.0, 160.0)),
            position_world: Some(Vec2::new(10.0 + 1.0 * t, 2.0)),
            position_covariance: Some(Matrix2::identity() * 0.05f64.powi(2)),
            embedding: None,
        };
        for k in 0..10 {
            let t = 0.1 * k as f64;
            tracker.update(&[det(t, 300.0 + 5.0 * k as f64)], t);
        }
        for k in 10..15 {
            tracker.update(&[], 0.1 * k as f64);
        }
        // Back at t = 1.5 s, 2.5 m further on; the box is 200 px from the coasting one.
        let r = tracker.update(&[det(1.5, 570.0)], 1.5);
        assert_eq!(r.reacquired, 1, "{r:?}");
        assert_eq!(r.assignment, vec![Some(1)]);
        assert!(r.created.is_empty());
        // A stranger 3 m away from any prediction is not taken for them.
        let far = Detection { position_world: Some(Vec2::new(11.5, 5.0)), ..det(1.6, 100.0) };
        let r = tracker.update(&[far], 1.6);
        assert_eq!(r.reacquired, 0);
        assert_eq!(r.created.len(), 1);
    }

    /// Hidden for a second, the person comes back slower than their track
    /// coasted, a metre behind its prediction and outside its gate at first
    /// sight, so step three refuses them and a new track starts; by the time
    /// three sightings confirm it, the lost track's covariance has grown to
    /// include it, and the lost track takes it over with the old ID.
    #[test]
    fn confirmed_newcomer_inside_a_lost_gate_is_handed_over() {
        let mut tracker = Tracker::new(TrackerConfig::default());
        let det = |x: f64| Detection {
            position_world: Some(Vec2::new(x, 2.0)),
            position_covariance: Some(Matrix2::identity() * 0.05f64.powi(2)),
            ..Default::default()
        };
        for k in 0..10 {
            tracker.update(&[det(10.0 + 0.1 * k as f64)], 0.1 * k as f64);
        }
        for k in 10..20 {
            tracker.update(&[], 0.1 * k as f64);
        }
        // The track coasted on at about 1 m/s to x = 11.75; the person is at 10.9.
        let predicted = tracker.tracks()[0].position_world().unwrap().x;
        assert!(predicted - 10.9 > 0.8, "coasted to {predicted}");
        let mut last = UpdateReport::default();
        for k in 20..23 {
            last = tracker.update(&[det(10.9)], 0.1 * k as f64);
            assert_eq!(last.reacquired, 0, "outside the gate of step three");
        }
        assert_eq!(last.handed_over.len(), 1, "{last:?}");
        assert_eq!(last.handed_over[0].1, 1);
        assert_eq!(last.assignment, vec![Some(1)]);
        assert_eq!(tracker.tracks().len(), 1);
        assert!(tracker.tracks()[0].is_confirmed());
        assert!((tracker.tracks()[0].position_world().unwrap() - Vec2::new(10.9, 2.0)).norm() < 0.1);
    }

    #[test]
    fn bad_detections_and_clocks_do_not_panic() {
        let mut tr = Tracker::new(TrackerConfig::default());
        let bad = [
            at(f64::NAN, 0.0),
            Detection { box_px: Some(BoxXyxy::new(1.0, 1.0, 1.0, 5.0)), ..Default::default() },
            Detection { embedding: Some(vec![f32::NAN; 4]), position_world: Some(Vec2::new(1.0, 1.0)), ..Default::default() },
        ];
        let r = tr.update(&bad, 0.0);
        assert_eq!(r.dropped, 2);
        assert_eq!(r.assignment[2], r.created.first().copied());
        // NaN embedding was removed, the position kept.
        assert!(tr.tracks()[0].embedding.is_none());
        // Time going backwards, then jumping an hour: logged, no panic, track kept nearby.
        tr.update(&[at(1.0, 1.0)], -5.0);
        tr.update(&[at(1.0, 1.0)], 3600.0);
        tr.update(&[at(1.0, 1.0)], f64::NAN);
        assert_eq!(tr.tracks().len(), 1);
        assert!((tr.tracks()[0].position_world().unwrap() - Vec2::new(1.0, 1.0)).norm() < 0.2);
    }

    #[test]
    fn appearance_wins_over_position_inside_gate() {
        // Two people side by side, 0.4 m apart; the embeddings say they swapped
        // detections order and position slightly: step one must follow appearance.
        let mut tr = Tracker::new(TrackerConfig { n_init: 1, ..TrackerConfig::default() });
        let ea = vec![1.0, 0.0, 0.0];
        let eb = vec![0.0, 1.0, 0.0];
        let det = |x: f64, e: &Vec<f32>| Detection { position_world: Some(Vec2::new(x, 0.0)), embedding: Some(e.clone()), ..Default::default() };
        let r0 = tr.update(&[det(0.0, &ea), det(0.4, &eb)], 0.0);
        let (a, b) = (r0.assignment[0].unwrap(), r0.assignment[1].unwrap());
        // Next cycle A is detected at 0.3 and B at 0.1: by position alone they would swap.
        let r1 = tr.update(&[det(0.1, &eb), det(0.3, &ea)], 0.1);
        assert_eq!(r1.assignment, vec![Some(b), Some(a)]);
        assert_eq!(r1.matched_appearance, 2);
    }

    #[test]
    fn second_camera_sighting_is_merged() {
        let mut tr = Tracker::new(TrackerConfig::default());
        let cam = |c: CameraId, x: f64| Detection { camera: c, position_world: Some(Vec2::new(x, 2.0)), ..Default::default() };
        let r = tr.update(&[cam(0, 0.0)], 0.0);
        let id = r.created[0];
        // Seen by cameras 0 and 1 at once (overlapping fields of view): one person.
        let r = tr.update(&[cam(0, 0.05), cam(1, 0.1)], 0.1);
        assert_eq!(r.assignment, vec![Some(id), Some(id)]);
        assert_eq!(r.merged_duplicates, 1);
        assert_eq!(tr.tracks().len(), 1);
        // Then only camera 1 sees them: same track across cameras.
        let r = tr.update(&[cam(1, 0.15)], 0.2);
        assert_eq!(r.assignment, vec![Some(id)]);
    }

    /// Camera-only tracks coasting towards each other (no detections): the
    /// image-plane F-RVO prediction makes them pass, not merge.
    #[test]
    fn image_plane_frvo_keeps_coasting_boxes_apart() {
        let mut tr = Tracker::new(TrackerConfig { n_init: 1, ..TrackerConfig::default() });
        let b = |x: f64, y: f64| Detection { box_px: Some(BoxXyxy::new(x - 20.0, y - 100.0, x + 20.0, y)), ..Default::default() };
        // Head-on along the image row y = 300, 100 px/s each, 400 px apart.
        for k in 0..10 {
            let d = 10.0 * k as f64;
            tr.update(&[b(100.0 + d, 300.0), b(500.0 - d, 301.0)], 0.1 * k as f64);
        }
        let mut closest = f64::INFINITY;
        for k in 10..40 {
            tr.update(&[], 0.1 * k as f64);
            let feet: Vec<Vec2> = tr.tracks().iter().filter_map(|t| t.box_px.map(|b| b.foot())).collect();
            closest = closest.min((feet[0] - feet[1]).norm());
        }
        // Constant velocity would bring the foot points within 1 px of each other;
        // F-RVO keeps about two half-shoulders (box widths) apart.
        assert!(closest > 25.0, "closest predicted foot distance {closest} px");
        // And they did get past each other.
        let xs: Vec<f64> = tr.tracks().iter().filter_map(|t| t.box_px.map(|b| b.foot().x)).collect();
        assert!(xs[0] > 350.0 && xs[1] < 250.0, "{xs:?}");
    }

    mod garbage {
        use super::*;
        use proptest::prelude::*;

        fn num() -> impl Strategy<Value = f64> {
            prop_oneof![
                8 => -1e3f64..1e3,
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => Just(-1e300),
            ]
        }

        fn detection() -> impl Strategy<Value = Detection> {
            (
                0u32..4,
                prop::option::of((num(), num(), num(), num())),
                prop::option::of((num(), num())),
                prop::option::of(prop::collection::vec(prop_oneof![4 => -1.0f32..1.0, 1 => Just(f32::NAN)], 0..6)),
                // Covariances: garbage (negative, singular, asymmetric, NaN) as well as valid ones.
                prop::option::of((num(), num(), num(), num())),
            )
                .prop_map(|(camera, b, p, e, c)| Detection {
                    camera,
                    box_px: b.map(|(a, b, c, d)| BoxXyxy { x0: a, y0: b, x1: c, y1: d }),
                    position_world: p.map(|(x, y)| Vec2::new(x, y)),
                    position_covariance: c.map(|(a, b, c, d)| Matrix2::new(a, b, c, d)),
                    embedding: e,
                })
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(200))]
            /// Any detections at any times: no panic, IDs unique, every valid
            /// detection assigned, no non-finite state kept.
            #[test]
            fn tracker_survives_garbage(
                cycles in prop::collection::vec((prop::collection::vec(detection(), 0..12), num()), 1..15),
            ) {
                let mut tr = Tracker::new(TrackerConfig { n_init: 1, ..TrackerConfig::default() });
                for (dets, t) in cycles {
                    let r = tr.update(&dets, t);
                    prop_assert_eq!(r.assignment.len(), dets.len());
                    prop_assert_eq!(r.assignment.iter().filter(|a| a.is_none()).count(), r.dropped);
                    let mut ids: Vec<u64> = tr.tracks().iter().map(|t| t.id).collect();
                    ids.sort_unstable();
                    let n = ids.len();
                    ids.dedup();
                    prop_assert_eq!(ids.len(), n);
                    for t in tr.tracks() {
                        if let Some(p) = t.pedestrian {
                            prop_assert!(p.position.iter().chain(p.velocity.iter()).all(|x| x.is_finite()), "{:?}", p);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn image_only_tracks_follow_boxes() {
        let mut tr = Tracker::new(TrackerConfig { n_init: 2, ..TrackerConfig::default() });
        let b = |x: f64| Detection { box_px: Some(BoxXyxy::new(x, 100.0, x + 40.0, 200.0)), ..Default::default() };
        let r0 = tr.update(&[b(0.0), b(300.0)], 0.0);
        let mut ids = r0.assignment.clone();
        // Both walk right at 200 px/s, 20 px per 0.1 s cycle, boxes 40 px wide.
        for k in 1..20 {
            let x = 20.0 * k as f64;
            let r = tr.update(&[b(x), b(300.0 + x)], 0.1 * k as f64);
            assert_eq!(r.assignment, ids, "cycle {k}");
            ids = r.assignment;
        }
        assert_eq!(tr.confirmed().count(), 2);
        // The pixel velocity was learnt: close to 200 px/s.
        assert!((tr.tracks()[0].box_velocity_px.x - 200.0).abs() < 20.0, "{}", tr.tracks()[0].box_velocity_px);
    }
}
