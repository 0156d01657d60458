//! Pictures for the simulated cameras, so that the real detector and re-id
//! network can run inside the simulated loop: the sky, a paved ground, the
//! campus's obstacles flat-shaded with some texture (windows, bricks,
//! bark), and the people as upright billboards of real pedestrians cut from
//! the PETS footage ([`super::sprites`]), scaled to each person's true
//! height and distance and hidden in depth order.
//!
//! Every pixel is a ray from the camera's true mount (with its calibration
//! error), so a person's pixels sit exactly where the LiDAR sees their
//! body; the picture is drawn in three stages (background, obstacles,
//! people) over one depth buffer.

use nalgebra::{Isometry3, Point3, Vector3};

use super::peds::Pedestrian;
use super::sprites::PersonSprites;
use super::world::{Obstacle, ObstacleKind, ObstacleShape, World};
use crate::types::CameraIntrinsics;

/// Where the light comes from (unit, world frame): high in the south-west,
/// so that the four sides of a building read as different shades.
const SUN: [f64; 3] = [-0.45, -0.30, 0.84];
/// Distance over which colours fade halfway to the horizon's haze, metres.
const HAZE_HALF_M: f64 = 90.0;
const HAZE: [f64; 3] = [196.0, 204.0, 210.0];

/// A picture being drawn: colours and the distance along each pixel's ray.
struct Canvas {
    width: usize,
    height: usize,
    rgb: Vec<[u8; 3]>,
    depth: Vec<f64>,
}

/// The camera for one picture: its pose in the world and its intrinsics.
struct View<'a> {
    intr: &'a CameraIntrinsics,
    cam_from_world: Isometry3<f64>,
    eye: Vector3<f64>,
    /// World-frame rotation of optical-frame directions.
    world_from_cam: nalgebra::Rotation3<f64>,
}

impl View<'_> {
    /// The rays of row `v`, unnormalised (they are linear in the column).
    fn row(&self, v: usize) -> RowRays {
        let first = Vector3::new((0.5 - self.intr.cx) / self.intr.fx, (v as f64 + 0.5 - self.intr.cy) / self.intr.fy, 1.0);
        RowRays { first: self.world_from_cam * first, step: self.world_from_cam * Vector3::new(1.0 / self.intr.fx, 0.0, 0.0) }
    }

    /// The pixel rectangle `[u0, u1) x [v0, v1)` covering these world
    /// points; the whole picture when one is behind the camera, `None` when
    /// all are.
    fn cover(&self, points: &[Vector3<f64>]) -> Option<[usize; 4]> {
        let (w, h) = (self.intr.width as f64, self.intr.height as f64);
        let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut behind = 0;
        for p in points {
            match self.intr.project(&(self.cam_from_world * Point3::from(*p))) {
                Some([u, v]) => {
                    u0 = u0.min(u);
                    u1 = u1.max(u);
                    v0 = v0.min(v);
                    v1 = v1.max(v);
                }
                None => behind += 1,
            }
        }
        if behind == points.len() {
            return None;
        }
        if behind > 0 {
            return Some([0, self.intr.width as usize, 0, self.intr.height as usize]);
        }
        let clamp = |x: f64, hi: f64| x.clamp(0.0, hi) as usize;
        let r = [clamp(u0.floor(), w), clamp(u1.ceil() + 1.0, w), clamp(v0.floor(), h), clamp(v1.ceil() + 1.0, h)];
        (r[0] < r[1] && r[2] < r[3]).then_some(r)
    }
}

struct RowRays {
    first: Vector3<f64>,
    step: Vector3<f64>,
}

impl RowRays {
    fn at(&self, u: usize) -> Vector3<f64> {
        self.first + self.step * u as f64
    }
}

/// The picture camera `cam_from_world` takes of the world and its people
/// (RGB, row-major, `intr.width x intr.height`). People farther than
/// `max_range_m` are not drawn (nor reported as boxes).
pub fn paint(cam_from_world: &Isometry3<f64>, intr: &CameraIntrinsics, world: &World, peds: &[Pedestrian], sprites: &PersonSprites, max_range_m: f64) -> Vec<u8> {
    let world_from_cam = cam_from_world.inverse();
    let view = View { intr, cam_from_world: *cam_from_world, eye: world_from_cam.translation.vector, world_from_cam: world_from_cam.rotation.to_rotation_matrix() };
    let (width, height) = (intr.width as usize, intr.height as usize);
    let mut canvas = Canvas { width, height, rgb: vec![[0; 3]; width * height], depth: vec![f64::INFINITY; width * height] };
    paint_sky_and_ground(&view, &mut canvas);
    for o in &world.obstacles {
        paint_obstacle(&view, o, &mut canvas);
    }
    for p in peds.iter().filter(|p| p.active) {
        paint_person(&view, p, sprites, max_range_m, &mut canvas);
    }
    canvas.rgb.into_iter().flatten().collect()
}

/// A hash of integer coordinates to [0, 1): texture variation that is the
/// same from every camera and every frame.
fn hash01(a: i64, b: i64, salt: u64) -> f64 {
    let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt;
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn hazed(c: [f64; 3], distance: f64) -> [u8; 3] {
    // A rational stand-in for 1 - 2^(-d / half): equal at 0 and at the half
    // distance, and a tenth of the cost per pixel.
    let k = distance / (distance + HAZE_HALF_M);
    [0, 1, 2].map(|i| (c[i] * (1.0 - k) + HAZE[i] * k).clamp(0.0, 255.0) as u8)
}

/// Sky above the horizon (bluer upwards), paving below: 0.5 m slabs of
/// slightly varying shade with darker joints, on a large-scale mottle.
fn paint_sky_and_ground(view: &View<'_>, canvas: &mut Canvas) {
    for v in 0..canvas.height {
        let row = view.row(v);
        for u in 0..canvas.width {
            let raw = row.at(u);
            let i = v * canvas.width + u;
            let d = raw / raw.norm();
            if d.z >= -1e-4 {
                let up = d.z.clamp(0.0, 1.0);
                canvas.rgb[i] = [0, 1, 2].map(|c| ([205.0, 214.0, 222.0][c] * (1.0 - up) + [110.0, 150.0, 205.0][c] * up) as u8);
                continue;
            }
            let t = -view.eye.z / d.z;
            let (x, y) = (view.eye.x + t * d.x, view.eye.y + t * d.y);
            let slab = 0.5;
            let (sx, sy) = ((x / slab).floor(), (y / slab).floor());
            let joint = (x / slab - sx).min(y / slab - sy) < 0.06;
            let mottle = hash01((x / 6.0).floor() as i64, (y / 6.0).floor() as i64, 7);
            let shade = if joint { 0.72 } else { 0.92 + 0.12 * hash01(sx as i64, sy as i64, 3) } * (0.94 + 0.1 * mottle);
            canvas.rgb[i] = hazed([158.0 * shade, 152.0 * shade, 142.0 * shade], t);
            canvas.depth[i] = t;
        }
    }
}

/// First hit of the ray with the obstacle, and the surface normal there.
fn hit_obstacle(o: &Obstacle, pose: &Isometry3<f64>, eye: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    match &o.shape {
        ObstacleShape::Cuboid(c) => {
            // Slabs in the box's own frame.
            let (lo, ld) = (pose.inverse_transform_point(&Point3::from(*eye)), pose.inverse_transform_vector(d));
            let half = [c.half_extents.x as f64, c.half_extents.y as f64, c.half_extents.z as f64];
            let (mut t_near, mut t_far, mut axis) = (0.0f64, f64::INFINITY, None);
            for k in 0..3 {
                if ld[k].abs() < 1e-12 {
                    if lo[k].abs() > half[k] {
                        return None;
                    }
                    continue;
                }
                let (t0, t1) = ((-half[k] - lo[k]) / ld[k], (half[k] - lo[k]) / ld[k]);
                let (a, b) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                if a > t_near {
                    t_near = a;
                    axis = Some(k);
                }
                t_far = t_far.min(b);
                if t_near > t_far {
                    return None;
                }
            }
            let k = axis?;
            let mut n = Vector3::zeros();
            n[k] = -ld[k].signum();
            Some((t_near, pose.transform_vector(&n)))
        }
        ObstacleShape::Cylinder(_) => {
            let r = o.bound_radius;
            let t = super::world::ray_upright_cylinder([eye.x, eye.y, eye.z], [d.x, d.y, d.z], o.center, r, 0.0, o.height)?;
            let p = eye + d * t;
            let n = if (p.z - o.height).abs() < 1e-6 { Vector3::z() } else { Vector3::new(p.x - o.center[0], p.y - o.center[1], 0.0) / r };
            Some((t, n))
        }
    }
}

/// An obstacle's colour at a surface point: buildings with rows of
/// windows, walls in brick courses, trees' bark below the canopy.
fn surface_colour(o: &Obstacle, p: &Vector3<f64>, n: &Vector3<f64>) -> [f64; 3] {
    // Along the surface: the horizontal coordinate across a vertical face.
    let along = if n.x.abs() > n.y.abs() { p.y } else { p.x };
    match o.kind {
        ObstacleKind::Building => {
            let (fx, fz) = ((along / 3.2).rem_euclid(1.0), (p.z / 3.0).rem_euclid(1.0));
            let window = n.z.abs() < 0.5 && p.z > 1.0 && (0.25..0.75).contains(&fx) && (0.3..0.8).contains(&fz);
            if window {
                [70.0, 82.0, 96.0]
            } else {
                [168.0, 156.0, 140.0]
            }
        }
        ObstacleKind::Wall => {
            let course = (p.z / 0.075).floor();
            let joint = (p.z / 0.075).rem_euclid(1.0) < 0.15 || ((along / 0.22) + 0.5 * course).rem_euclid(1.0) < 0.08;
            if joint {
                [150.0, 140.0, 130.0]
            } else {
                [150.0, 82.0, 62.0].map(|c| c * (0.9 + 0.2 * hash01(course as i64, (along / 0.22) as i64, 11)))
            }
        }
        ObstacleKind::Bench => [120.0, 84.0, 52.0],
        ObstacleKind::LampPost => [58.0, 60.0, 64.0],
        ObstacleKind::Tree if p.z < 2.4 => [92.0, 70.0, 48.0],
        ObstacleKind::Tree => [52.0, 108.0, 50.0].map(|c| c * (0.8 + 0.4 * hash01((p.z * 4.0) as i64, (along * 4.0) as i64, 5))),
    }
}

fn paint_obstacle(view: &View<'_>, o: &Obstacle, canvas: &mut Canvas) {
    // A cylinder's 12-gon lies inside its circle: pad to cover it.
    let pad = if matches!(o.shape, ObstacleShape::Cylinder(_)) { 1.05 } else { 1.0 };
    let corners: Vec<Vector3<f64>> = o
        .footprint
        .iter()
        .flat_map(|c| {
            let (x, y) = (o.center[0] + (c[0] - o.center[0]) * pad, o.center[1] + (c[1] - o.center[1]) * pad);
            [Vector3::new(x, y, 0.0), Vector3::new(x, y, o.height)]
        })
        .collect();
    let Some([u0, u1, v0, v1]) = view.cover(&corners) else { return };
    let pose: Isometry3<f64> = o.pose.cast();
    let sun = Vector3::from(SUN);
    for v in v0..v1 {
        let row = view.row(v);
        for u in u0..u1 {
            let d = row.at(u).normalize();
            let i = v * canvas.width + u;
            let Some((t, n)) = hit_obstacle(o, &pose, &view.eye, &d) else { continue };
            if t >= canvas.depth[i] || t <= 0.0 {
                continue;
            }
            let p = view.eye + d * t;
            let light = 0.55 + 0.45 * n.dot(&sun).max(0.0);
            canvas.rgb[i] = hazed(surface_colour(o, &p, &n).map(|c| c * light), t);
            canvas.depth[i] = t;
        }
    }
}

/// A person as an upright billboard facing the camera, their cut-out
/// stretched from the ground to their height and as wide as the cut-out's
/// proportions make it; the mask decides which pixels are the person.
fn paint_person(view: &View<'_>, p: &Pedestrian, sprites: &PersonSprites, max_range_m: f64, canvas: &mut Canvas) {
    let to = Vector3::new(p.pos[0] - view.eye.x, p.pos[1] - view.eye.y, 0.0);
    let dist = to.norm();
    if dist > max_range_m || dist < 0.3 {
        return;
    }
    let normal = to / dist;
    let lateral = Vector3::new(-normal.y, normal.x, 0.0);
    let sprite = sprites.for_person(p.id);
    let (h, w) = (p.height_m, p.height_m * sprite.aspect());
    let base = Vector3::new(p.pos[0], p.pos[1], 0.0);
    let corners = [base - lateral * (w / 2.0), base + lateral * (w / 2.0), base - lateral * (w / 2.0) + Vector3::z() * h, base + lateral * (w / 2.0) + Vector3::z() * h];
    let Some([u0, u1, v0, v1]) = view.cover(&corners) else { return };
    if u1 - u0 >= canvas.width && v1 - v0 >= canvas.height {
        return; // straddles the camera's plane: too close to draw
    }
    let image = sprite.level_for((v1 - v0) as f64);
    let (iw, ih) = (image.width() as f64, image.height() as f64);
    let plane = (base - view.eye).dot(&normal);
    for v in v0..v1 {
        let row = view.row(v);
        for u in u0..u1 {
            let d = row.at(u).normalize();
            let facing = d.dot(&normal);
            if facing <= 1e-6 {
                continue;
            }
            let t = plane / facing;
            let i = v * canvas.width + u;
            if t >= canvas.depth[i] {
                continue;
            }
            let hit = view.eye + d * t;
            // Image left is the billboard's +lateral side seen from the camera.
            let (s, z) = (0.5 - (hit - base).dot(&lateral) / w, hit.z / h);
            if !(0.0..1.0).contains(&s) || !(0.0..1.0).contains(&z) {
                continue;
            }
            let Some(colour) = sample(image, s * iw, (1.0 - z) * ih) else { continue };
            canvas.rgb[i] = hazed(colour, t);
            canvas.depth[i] = t;
        }
    }
}

/// The cut-out's colour at image point (x, y), bilinear over the masked
/// pixels (a person drawn larger than their cut-out stays smooth, not
/// blocky); `None` where the mask says background.
fn sample(image: &image::RgbaImage, x: f64, y: f64) -> Option<[f64; 3]> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let (fx, fy) = ((x - 0.5).max(0.0), (y - 0.5).max(0.0));
    let (x0, y0) = (fx.floor() as i64, fy.floor() as i64);
    let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
    let (mut colour, mut weight, mut alpha) = ([0.0; 3], 0.0, 0.0);
    for (dx, dy, k) in [(0, 0, (1.0 - ax) * (1.0 - ay)), (1, 0, ax * (1.0 - ay)), (0, 1, (1.0 - ax) * ay), (1, 1, ax * ay)] {
        let p = image.get_pixel((x0 + dx).min(w - 1) as u32, (y0 + dy).min(h - 1) as u32);
        if p[3] >= 128 {
            for c in 0..3 {
                colour[c] += k * p[c] as f64;
            }
            weight += k;
            alpha += k;
        }
    }
    (alpha >= 0.5).then(|| colour.map(|c| c / weight))
}
