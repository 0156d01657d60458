//! Simulated cameras: the boxes a person detector would report for the
//! people each camera of the rig can see, with the errors of a real one:
//! edge noise that grows with the box, random misses, boxes cut to the
//! visible part of a partly occluded body, false positives, a camera mounted
//! slightly off its calibrated pose (the rig the robot is given stays the
//! nominal one) and time stamps that jitter. Occlusion by the world and by
//! other people is traced along sight lines.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::lidar::gaussian;
use super::peds::{Pedestrian, PED_HEIGHT_M, PED_RADIUS_M};
use super::sprites::PersonSprites;
use super::world::World;
use crate::types::{CameraFrame, CameraInfo, PersonBox, PixelFormat, Pose2};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimCameraConfig {
    pub rate_hz: f64,
    /// Standard deviation of each box edge, pixels (the part that does not
    /// grow with the box).
    pub noise_px: f64,
    /// ... plus this fraction of the box height (combined in quadrature): a
    /// detector's edges wander with the object's size.
    pub noise_fraction: f64,
    /// Boxes of partly occluded people cover only their visible part, as a
    /// detector's do.
    pub truncate_occluded: bool,
    /// Mean number of false person boxes per camera frame (Poisson).
    pub false_positives_per_frame: f64,
    /// Each camera's true mount differs from the calibrated one by a fixed
    /// rotation of this angle (random axis) and a shift of this length
    /// (random direction), drawn once from `calibration_seed`.
    pub extrinsic_rotation_error_rad: f64,
    pub extrinsic_translation_error_m: f64,
    pub calibration_seed: u64,
    /// Standard deviation of the frame's time stamp around its exposure, seconds.
    pub stamp_jitter_s: f64,
    /// Probability that a visible person is not reported.
    pub miss_probability: f64,
    /// Boxes of people less visible than this are not reported.
    pub min_visible_fraction: f64,
    pub max_range_m: f64,
    /// Draw a picture for every frame ([`super::pixels`]: people cut from
    /// the PETS footage in the shared folder), for the real detector; the
    /// boxes then stay as the truth the detections are scored against.
    pub pixels: bool,
}

impl SimCameraConfig {
    /// Every field finite and in range; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        use crate::laikago::in_range;
        in_range("camera.rate_hz", self.rate_hz, 0.1, 100.0)?;
        in_range("camera.noise_px", self.noise_px, 0.0, 100.0)?;
        in_range("camera.noise_fraction", self.noise_fraction, 0.0, 1.0)?;
        in_range("camera.false_positives_per_frame", self.false_positives_per_frame, 0.0, 50.0)?;
        in_range("camera.extrinsic_rotation_error_rad", self.extrinsic_rotation_error_rad, 0.0, 0.5)?;
        in_range("camera.extrinsic_translation_error_m", self.extrinsic_translation_error_m, 0.0, 0.5)?;
        in_range("camera.stamp_jitter_s", self.stamp_jitter_s, 0.0, 0.5)?;
        in_range("camera.miss_probability", self.miss_probability, 0.0, 1.0)?;
        in_range("camera.min_visible_fraction", self.min_visible_fraction, 0.0, 1.0)?;
        in_range("camera.max_range_m", self.max_range_m, 0.3, 1000.0)
    }
}

/// The defaults are the simulator's first, forgiving cameras (truth boxes
/// with 2 px edge noise and 5 % misses) that the control-loop tests were
/// written against; [`SimCameraConfig::detector_like`] is the harder camera
/// the perception evaluation reports on.
impl Default for SimCameraConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            noise_px: 2.0,
            noise_fraction: 0.0,
            truncate_occluded: false,
            false_positives_per_frame: 0.0,
            extrinsic_rotation_error_rad: 0.0,
            extrinsic_translation_error_m: 0.0,
            calibration_seed: 1,
            stamp_jitter_s: 0.0,
            miss_probability: 0.05,
            min_visible_fraction: 0.4,
            max_range_m: 30.0,
            pixels: false,
        }
    }
}

impl SimCameraConfig {
    /// A detector's errors, not the truth: 1 px plus 3 % of the box height
    /// per edge, 5 % misses, visible-part boxes, 0.3 false boxes per frame, a
    /// mount 1 degree and 2 cm off its calibration, 5 ms stamp jitter.
    pub fn detector_like() -> Self {
        Self {
            noise_px: 1.0,
            noise_fraction: 0.03,
            truncate_occluded: true,
            false_positives_per_frame: 0.3,
            extrinsic_rotation_error_rad: 1f64.to_radians(),
            extrinsic_translation_error_m: 0.02,
            stamp_jitter_s: 0.005,
            ..Self::default()
        }
    }

    /// Pictures for the detector, with the camera's own errors (a mount 1
    /// degree and 2 cm off its calibration, 5 ms stamp jitter): the boxes
    /// beside them are the exact visible parts of everyone at least partly
    /// seen, the reference the detector is scored against (no noise,
    /// misses or false boxes: those are the detector's to make).
    pub fn rendered() -> Self {
        Self {
            noise_px: 0.0,
            noise_fraction: 0.0,
            miss_probability: 0.0,
            false_positives_per_frame: 0.0,
            min_visible_fraction: 0.2,
            pixels: true,
            ..Self::detector_like()
        }
    }

    /// Exact projections of every visible person: no noise, misses, false
    /// boxes, calibration error or jitter (for tests of the geometry).
    pub fn ideal() -> Self {
        Self {
            noise_px: 0.0,
            miss_probability: 0.0,
            ..Self::default()
        }
    }

    /// Camera `index`'s true mount: the calibrated one moved by this
    /// configuration's fixed error.
    pub fn true_camera_from_robot(&self, index: usize, calibrated: &Isometry3<f64>) -> Isometry3<f64> {
        if self.extrinsic_rotation_error_rad == 0.0 && self.extrinsic_translation_error_m == 0.0 {
            return *calibrated;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.calibration_seed.wrapping_mul(0x9E37_79B9).wrapping_add(index as u64));
        let mut unit = || {
            let v = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
            if v.norm() > 1e-9 {
                v.normalize()
            } else {
                Vector3::x()
            }
        };
        let rotation = UnitQuaternion::from_scaled_axis(unit() * self.extrinsic_rotation_error_rad);
        let shift = Translation3::from(unit() * self.extrinsic_translation_error_m);
        // The error is of the camera in the robot's frame: applied on the robot side.
        calibrated * Isometry3::from_parts(shift, rotation)
    }
}

/// The person ID of a false box (no one is there).
pub const FALSE_POSITIVE_ID: u32 = u32::MAX;

/// Poisson sample (Knuth's method; small means only).
fn poisson(rng: &mut ChaCha8Rng, mean: f64) -> usize {
    let limit = (-mean).exp();
    let (mut k, mut p) = (0usize, rng.gen::<f64>());
    while p > limit && k < 100 {
        k += 1;
        p *= rng.gen::<f64>();
    }
    k
}

/// A false box: what a person 1.7 m tall would cover, standing on the ground
/// at a random range and bearing inside the image (a pole, a shadow, a bin).
fn false_box(cam_from_world: &Isometry3<f64>, world_from_cam: &Isometry3<f64>, intr: &crate::types::CameraIntrinsics, rng: &mut ChaCha8Rng) -> Option<[f64; 4]> {
    let u = rng.gen_range(0.0..intr.width as f64);
    let range = rng.gen_range(2.0..20.0);
    // The ray through column u at the principal row, on the ground plane at `range`.
    let ray_cam = Vector3::new((u - intr.cx) / intr.fx, 0.0, 1.0);
    let ray = world_from_cam.rotation * ray_cam;
    let horiz = ray.x.hypot(ray.y).max(1e-9);
    let eye = world_from_cam.translation.vector;
    let foot = [eye.x + ray.x / horiz * range, eye.y + ray.y / horiz * range];
    let top = intr.project(&(cam_from_world * Point3::new(foot[0], foot[1], 1.7)))?;
    let bottom = intr.project(&(cam_from_world * Point3::new(foot[0], foot[1], 0.0)))?;
    let half_w = 0.2 * (bottom[1] - top[1]).abs();
    let b = [(u - half_w).max(0.0), top[1].max(0.0), (u + half_w).min(intr.width as f64), bottom[1].min(intr.height as f64)];
    (b[2] - b[0] >= 2.0 && b[3] - b[1] >= 4.0).then_some(b)
}

/// The part of the body's vertical extent that is seen: from the visibility
/// of the sight-line samples (head, chest, left, right, knees), the image
/// rows `[y_top, y_bottom]` and columns `[x0, x1]` are cut where the body is
/// hidden (a hidden head lowers the top to the chest, hidden knees raise the
/// bottom to the hips, a hidden side moves that edge to the centre line).
fn visible_part(b: [f64; 4], seen: [bool; 5]) -> [f64; 4] {
    let [head, chest, left, right, knees] = seen;
    let (h, w) = (b[3] - b[1], b[2] - b[0]);
    let mut out = b;
    if !head {
        out[1] = b[1] + 0.25 * h;
    }
    if !knees {
        out[3] = b[3] - 0.35 * h;
    }
    if !head && !chest && !knees {
        return b; // only the sides are seen: keep the full box
    }
    // `left` (lateral +) is the image's left side for a camera looking at the person.
    if !left && right {
        out[0] = b[0] + 0.4 * w;
    }
    if !right && left {
        out[2] = b[2] - 0.4 * w;
    }
    out
}

/// Does the segment a->b (2D) pass within `r` of `c`?
fn segment_hits_circle(a: [f64; 2], b: [f64; 2], c: [f64; 2], r: f64) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    if len2 < 1e-12 {
        return false;
    }
    let u = (((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
    let (px, py) = (a[0] + u * dx - c[0], a[1] + u * dy - c[1]);
    px * px + py * py < r * r
}

/// One frame per camera with the truth boxes it sees, and its picture when
/// `sprites` are given (the configuration's `pixels`).
pub fn render(cfg: &SimCameraConfig, t: f64, robot: Pose2, rig: &[CameraInfo], world: &World, peds: &[Pedestrian], sprites: Option<&PersonSprites>, rng: &mut ChaCha8Rng) -> Vec<CameraFrame> {
    let world_from_robot = robot.to_isometry(0.0);
    let mut frames: Vec<(CameraFrame, Isometry3<f64>)> = rig
        .iter()
        .enumerate()
        .map(|(index, cam)| {
            let cam_from_world = cfg.true_camera_from_robot(index, &cam.camera_from_robot) * world_from_robot.inverse();
            let world_from_cam = cam_from_world.inverse();
            let eye = world_from_cam.translation.vector;
            let intr = &cam.intrinsics;
            let mut boxes = Vec::new();
            for (i, p) in peds.iter().enumerate() {
                if !p.active {
                    continue;
                }
                let dist = (p.pos[0] - eye.x).hypot(p.pos[1] - eye.y);
                if dist > cfg.max_range_m || dist < 0.3 {
                    continue;
                }
                let centre = cam_from_world * Point3::new(p.pos[0], p.pos[1], p.height_m / 2.0);
                let Some(cpx) = intr.project(&centre) else { continue };
                if cpx[0] < 0.0 || cpx[0] >= intr.width as f64 {
                    continue;
                }
                let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
                let mut behind = false;
                for k in 0..8 {
                    let a = k as f64 / 8.0 * std::f64::consts::TAU;
                    for z in [0.0, p.height_m] {
                        let q = cam_from_world * Point3::new(p.pos[0] + p.radius_m * a.cos(), p.pos[1] + p.radius_m * a.sin(), z);
                        match intr.project(&q) {
                            Some(px) => {
                                x0 = x0.min(px[0]);
                                x1 = x1.max(px[0]);
                                y0 = y0.min(px[1]);
                                y1 = y1.max(px[1]);
                            }
                            None => behind = true,
                        }
                    }
                }
                if behind {
                    continue;
                }
                // Occlusion: sight lines to five points on the body.
                // Head, chest, both shoulders and knees of the nominal body,
                // scaled to this one.
                let (h, w) = (p.height_m / PED_HEIGHT_M, 0.2 * p.radius_m / PED_RADIUS_M);
                let samples = [(0.0, 1.6 * h), (0.0, 1.0 * h), (w, 1.0 * h), (-w, 1.0 * h), (0.0, 0.3 * h)];
                let (ux, uy) = ((p.pos[0] - eye.x) / dist, (p.pos[1] - eye.y) / dist);
                let mut seen = 0;
                let mut seen_each = [false; 5];
                for (k, (lat, z)) in samples.into_iter().enumerate() {
                    let target = [p.pos[0] - uy * lat, p.pos[1] + ux * lat, z];
                    let dir = [target[0] - eye.x, target[1] - eye.y, target[2] - eye.z];
                    let len = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
                    let dn = [dir[0] / len, dir[1] / len, dir[2] / len];
                    if world.cast_ray([eye.x, eye.y, eye.z], dn, len - 0.05).is_some() {
                        continue;
                    }
                    let blocked = peds.iter().enumerate().any(|(j, q)| {
                        j != i && q.active && segment_hits_circle([eye.x, eye.y], [target[0], target[1]], q.pos, q.radius_m) && {
                            // only people nearer than the target occlude it
                            (q.pos[0] - eye.x).hypot(q.pos[1] - eye.y) < dist
                        }
                    });
                    if !blocked {
                        seen += 1;
                        seen_each[k] = true;
                    }
                }
                let visible_fraction = seen as f64 / samples.len() as f64;
                if visible_fraction < cfg.min_visible_fraction || rng.gen::<f64>() < cfg.miss_probability {
                    continue;
                }
                let exact = if cfg.truncate_occluded { visible_part([x0, y0, x1, y1], seen_each) } else { [x0, y0, x1, y1] };
                let n = cfg.noise_px.hypot(cfg.noise_fraction * (y1 - y0));
                let mut b = exact.map(|e| e + gaussian(rng) * n);
                b[0] = b[0].clamp(0.0, intr.width as f64);
                b[2] = b[2].clamp(0.0, intr.width as f64);
                b[1] = b[1].clamp(0.0, intr.height as f64);
                b[3] = b[3].clamp(0.0, intr.height as f64);
                if b[2] - b[0] < 2.0 || b[3] - b[1] < 2.0 {
                    continue;
                }
                boxes.push(PersonBox { person_id: p.id, bbox_px: b, visible_fraction });
            }
            if cfg.false_positives_per_frame > 0.0 {
                for _ in 0..poisson(rng, cfg.false_positives_per_frame) {
                    if let Some(b) = false_box(&cam_from_world, &world_from_cam, intr, rng) {
                        boxes.push(PersonBox { person_id: FALSE_POSITIVE_ID, bbox_px: b, visible_fraction: 1.0 });
                    }
                }
            }
            let stamp = if cfg.stamp_jitter_s > 0.0 { (t + gaussian(rng) * cfg.stamp_jitter_s).max(0.0) } else { t };
            (CameraFrame { stamp, camera: cam.clone(), format: PixelFormat::Rgb8, pixels: Vec::new(), truth_boxes: boxes }, cam_from_world)
        })
        .collect();
    if let Some(sprites) = sprites {
        // The pictures after the boxes, so that the random draws stay in
        // one order; one camera per core.
        use rayon::prelude::*;
        frames.par_iter_mut().for_each(|(frame, cam_from_world)| {
            frame.pixels = super::pixels::paint(cam_from_world, &frame.camera.intrinsics, world, peds, sprites, cfg.max_range_m);
        });
    }
    frames.into_iter().map(|(frame, _)| frame).collect()
}
