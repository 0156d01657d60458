//! The bird's-eye PNG of a run: obstacles, patrol waypoints, pedestrian
//! paths and the robot's path.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::peds::Pedestrian;
use super::world::{ObstacleKind, World};
use crate::error::{Result, RobotIoError};

/// Scale of the picture; the world origin is at its centre, x right, y up.
pub const PX_PER_M: f64 = 10.0;

struct Canvas {
    img: RgbImage,
    half: f64,
}

impl Canvas {
    fn to_px(&self, p: [f64; 2]) -> (i64, i64) {
        (((p[0] + self.half) * PX_PER_M) as i64, ((self.half - p[1]) * PX_PER_M) as i64)
    }
    fn put(&mut self, x: i64, y: i64, c: Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }
    fn dot(&mut self, p: [f64; 2], r: i64, c: Rgb<u8>) {
        let (x, y) = self.to_px(p);
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }
    fn line(&mut self, a: [f64; 2], b: [f64; 2], w: i64, c: Rgb<u8>) {
        let (x0, y0) = self.to_px(a);
        let (x1, y1) = self.to_px(b);
        let n = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for i in 0..=n {
            let x = x0 + (x1 - x0) * i / n;
            let y = y0 + (y1 - y0) * i / n;
            for dy in -w / 2..=w / 2 {
                for dx in -w / 2..=w / 2 {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }
    fn polygon(&mut self, poly: &[[f64; 2]], c: Rgb<u8>) {
        let pts: Vec<(f64, f64)> = poly.iter().map(|p| ((p[0] + self.half) * PX_PER_M, (self.half - p[1]) * PX_PER_M)).collect();
        let (minx, maxx) = pts.iter().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
        let (miny, maxy) = pts.iter().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        for y in miny.floor() as i64..=maxy.ceil() as i64 {
            for x in minx.floor() as i64..=maxx.ceil() as i64 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let mut inside = false;
                let mut j = pts.len() - 1;
                for i in 0..pts.len() {
                    let (a, b) = (pts[i], pts[j]);
                    if (a.1 > py) != (b.1 > py) && px < (b.0 - a.0) * (py - a.1) / (b.1 - a.1) + a.0 {
                        inside = !inside;
                    }
                    j = i;
                }
                if inside {
                    self.put(x, y, c);
                }
            }
        }
    }
}

/// Writes the picture of [`birds_eye_image`].
pub fn birds_eye(world: &World, robot_path: &[[f64; 2]], ped_paths: &[Vec<[f64; 2]>], peds: &[Pedestrian], marks: &[[f64; 2]], path: &Path) -> Result<()> {
    birds_eye_image(world, robot_path, ped_paths, peds, marks).save(path).map_err(|source| RobotIoError::Image { path: path.to_path_buf(), source })
}

/// The picture: walkways, obstacles, pedestrian paths and positions, the
/// robot's path, patrol waypoints; `marks` (safety stops) as magenta
/// crosses over an ink outline, so that they read on the red path.
pub fn birds_eye_image(world: &World, robot_path: &[[f64; 2]], ped_paths: &[Vec<[f64; 2]>], peds: &[Pedestrian], marks: &[[f64; 2]]) -> RgbImage {
    let half = world.spec.half_extent_m;
    let size = (2.0 * half * PX_PER_M) as u32;
    let mut cv = Canvas { img: RgbImage::from_pixel(size, size, Rgb([236, 240, 228])), half };
    // the patrol route as a walkway (it loops back to its start)
    let route = &world.spec.patrol;
    for i in 0..route.len() {
        cv.line(route[i], route[(i + 1) % route.len()], 60, Rgb([222, 222, 214]));
    }
    for o in &world.obstacles {
        let c = match o.kind {
            ObstacleKind::Building => Rgb([120, 120, 130]),
            ObstacleKind::Wall => Rgb([80, 70, 60]),
            ObstacleKind::Bench => Rgb([150, 100, 50]),
            ObstacleKind::LampPost => Rgb([30, 30, 30]),
            ObstacleKind::Tree => Rgb([40, 120, 40]),
        };
        cv.polygon(&o.footprint, c);
        if o.bound_radius < 0.4 {
            cv.dot(o.center, 2, c);
        }
    }
    for (i, tr) in ped_paths.iter().enumerate() {
        let hue = (i * 47 % 360) as f64;
        let c = hsv(hue, 0.6, 0.85);
        for w in tr.windows(2) {
            if (w[0][0] - w[1][0]).hypot(w[0][1] - w[1][1]) < 5.0 {
                cv.line(w[0], w[1], 1, c);
            }
        }
    }
    for p in peds.iter().filter(|p| p.active) {
        cv.dot(p.pos, 3, PEDESTRIAN);
    }
    for w in robot_path.windows(2) {
        cv.line(w[0], w[1], 3, ROBOT);
    }
    for wp in &world.spec.patrol {
        cv.dot(*wp, 5, WAYPOINT);
    }
    if let Some(last) = robot_path.last() {
        cv.dot(*last, 6, ROBOT);
    }
    for m in marks {
        let (x, y) = cv.to_px(*m);
        let c = (x as f32, y as f32);
        sheepdog_viz::shapes::cross(&mut cv.img, c, 7.0, 5.0, Rgb([25, 25, 25]));
        sheepdog_viz::shapes::cross(&mut cv.img, c, 7.0, 2.5, STOP);
    }
    cv.img
}

/// The colour of a safety stop's cross.
pub const STOP: Rgb<u8> = Rgb([220, 0, 220]);
/// Pedestrians' true positions.
pub const PEDESTRIAN: Rgb<u8> = Rgb([20, 60, 200]);
/// The robot and its path.
pub const ROBOT: Rgb<u8> = Rgb([220, 30, 30]);
/// Patrol waypoints.
pub const WAYPOINT: Rgb<u8> = Rgb([250, 160, 0]);

fn hsv(h: f64, s: f64, v: f64) -> Rgb<u8> {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    Rgb([((r + m) * 255.0) as u8, ((g + m) * 255.0) as u8, ((b + m) * 255.0) as u8])
}
