//! Simulated cameras: ground-truth boxes of the people each camera of the
//! rig can see, with pixel noise, random misses and occlusion by the world
//! and by other people.

use nalgebra::Point3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::lidar::gaussian;
use super::peds::{Pedestrian, PED_HEIGHT_M, PED_RADIUS_M};
use super::world::World;
use crate::types::{CameraFrame, CameraInfo, PersonBox, PixelFormat, Pose2};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimCameraConfig {
    pub rate_hz: f64,
    /// Standard deviation of each box edge, pixels.
    pub noise_px: f64,
    /// Probability that a visible person is not reported.
    pub miss_probability: f64,
    /// Boxes of people less visible than this are not reported.
    pub min_visible_fraction: f64,
    pub max_range_m: f64,
}

impl SimCameraConfig {
    /// Every field finite and in range; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        use crate::laikago::in_range;
        in_range("camera.rate_hz", self.rate_hz, 0.1, 100.0)?;
        in_range("camera.noise_px", self.noise_px, 0.0, 100.0)?;
        in_range("camera.miss_probability", self.miss_probability, 0.0, 1.0)?;
        in_range("camera.min_visible_fraction", self.min_visible_fraction, 0.0, 1.0)?;
        in_range("camera.max_range_m", self.max_range_m, 0.3, 1000.0)
    }
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        Self { rate_hz: 10.0, noise_px: 2.0, miss_probability: 0.05, min_visible_fraction: 0.4, max_range_m: 30.0 }
    }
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

/// One frame per camera with the truth boxes it sees.
pub fn render(cfg: &SimCameraConfig, t: f64, robot: Pose2, rig: &[CameraInfo], world: &World, peds: &[Pedestrian], rng: &mut ChaCha8Rng) -> Vec<CameraFrame> {
    let world_from_robot = robot.to_isometry(0.0);
    rig.iter()
        .map(|cam| {
            let cam_from_world = cam.camera_from_robot * world_from_robot.inverse();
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
                for (lat, z) in samples {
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
                    }
                }
                let visible_fraction = seen as f64 / samples.len() as f64;
                if visible_fraction < cfg.min_visible_fraction || rng.gen::<f64>() < cfg.miss_probability {
                    continue;
                }
                let n = cfg.noise_px;
                let mut b = [x0 + gaussian(rng) * n, y0 + gaussian(rng) * n, x1 + gaussian(rng) * n, y1 + gaussian(rng) * n];
                b[0] = b[0].clamp(0.0, intr.width as f64);
                b[2] = b[2].clamp(0.0, intr.width as f64);
                b[1] = b[1].clamp(0.0, intr.height as f64);
                b[3] = b[3].clamp(0.0, intr.height as f64);
                if b[2] - b[0] < 2.0 || b[3] - b[1] < 2.0 {
                    continue;
                }
                boxes.push(PersonBox { person_id: p.id, bbox_px: b, visible_fraction });
            }
            CameraFrame { stamp: t, camera: cam.clone(), format: PixelFormat::Rgb8, pixels: Vec::new(), truth_boxes: boxes }
        })
        .collect()
}
