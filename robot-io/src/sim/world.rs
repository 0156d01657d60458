//! The campus: a ground plane at z = 0 and static obstacles as parry3d
//! shapes (buildings, walls, benches as cuboids; lamp posts and trees as
//! cylinders). Loadable from TOML; a built-in ~100 m x 100 m default.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::{Cuboid, Cylinder};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RobotIoError};

/// What an obstacle is (drives its LiDAR intensity and its colour in the PNG).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    Building,
    Wall,
    Bench,
    LampPost,
    Tree,
}

impl ObstacleKind {
    pub fn intensity(self) -> u8 {
        match self {
            Self::Building => 60,
            Self::Wall => 80,
            Self::Bench => 40,
            Self::LampPost => 150,
            Self::Tree => 30,
        }
    }
}

/// An obstacle as written in a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum ObstacleSpec {
    /// A box standing on the ground: centre (x, y), size (x, y, z), yaw.
    Box { kind: ObstacleKind, center: [f64; 2], size: [f64; 3], #[serde(default)] yaw_deg: f64 },
    /// A vertical cylinder standing on the ground.
    Cylinder { kind: ObstacleKind, center: [f64; 2], radius: f64, height: f64 },
}

/// Smallest world: the bird's-eye picture (10 px/m) must hold the
/// perception's 120 px zoomed inset with its margin, and the pedestrians
/// need room around the robot.
pub const MIN_HALF_EXTENT_M: f64 = 10.0;
/// Largest world: its bird's-eye PNG (10 px/m) stays at 10,000 px square.
pub const MAX_HALF_EXTENT_M: f64 = 500.0;

/// A scene file: extent, obstacles, patrol route, pedestrian spawn zone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WorldSpec {
    /// Half-size of the square campus, metres (the world spans -h..h).
    pub half_extent_m: f64,
    pub obstacles: Vec<ObstacleSpec>,
    /// Points on walkable paths, used as pedestrian goals and meeting points.
    pub path_points: Vec<[f64; 2]>,
    /// The robot's patrol waypoints, visited in a loop.
    pub patrol: Vec<[f64; 2]>,
}

impl Default for WorldSpec {
    fn default() -> Self {
        default_campus()
    }
}

/// The built-in campus: four building blocks around a central plaza, paths
/// along the axes and a ring, benches and lamp posts along them, a few
/// walls making corners.
pub fn default_campus() -> WorldSpec {
    use ObstacleKind::*;
    let mut o = Vec::new();
    // Buildings in the four quadrants, leaving 12 m wide paths on the axes.
    for (cx, cy, sx, sy) in [(-28.0, 28.0, 30.0, 24.0), (28.0, 30.0, 26.0, 20.0), (-30.0, -28.0, 22.0, 28.0), (30.0, -30.0, 24.0, 24.0)] {
        o.push(ObstacleSpec::Box { kind: Building, center: [cx, cy], size: [sx, sy, 12.0], yaw_deg: 0.0 });
    }
    // Walls: a campus boundary with gates at the path ends, and an L corner.
    let h = 49.0;
    for (cx, cy, sx, sy) in [
        (-27.0, h, 44.0, 0.4), (27.0, h, 44.0, 0.4), (-27.0, -h, 44.0, 0.4), (27.0, -h, 44.0, 0.4),
        (h, -27.0, 0.4, 44.0), (h, 27.0, 0.4, 44.0), (-h, -27.0, 0.4, 44.0), (-h, 27.0, 0.4, 44.0),
        (10.0, 12.0, 6.0, 0.3), (12.85, 9.0, 0.3, 6.0),
    ] {
        o.push(ObstacleSpec::Box { kind: Wall, center: [cx, cy], size: [sx, sy, 1.2], yaw_deg: 0.0 });
    }
    // Benches along the paths, facing them.
    for (cx, cy, yaw) in [(-4.5, 20.0, 90.0), (4.5, -20.0, 90.0), (20.0, 4.5, 0.0), (-20.0, -4.5, 0.0), (-7.0, 7.0, 45.0), (7.0, -7.0, 45.0)] {
        o.push(ObstacleSpec::Box { kind: Bench, center: [cx, cy], size: [1.8, 0.5, 0.45], yaw_deg: yaw });
    }
    // Lamp posts every 10 m along both sides of the axis paths.
    for k in [-40.0, -30.0, -20.0, -10.0, 10.0, 20.0, 30.0, 40.0] {
        for side in [-5.5, 5.5] {
            o.push(ObstacleSpec::Cylinder { kind: LampPost, center: [k, side], radius: 0.08, height: 4.0 });
            o.push(ObstacleSpec::Cylinder { kind: LampPost, center: [side, k + 5.0], radius: 0.08, height: 4.0 });
        }
    }
    // Trees on the plaza.
    for (cx, cy) in [(-9.0, -9.0), (9.0, 9.0), (-9.0, 9.0), (9.0, -9.0)] {
        o.push(ObstacleSpec::Cylinder { kind: Tree, center: [cx, cy], radius: 0.3, height: 6.0 });
    }
    let path_points = vec![
        [0.0, 0.0], [0.0, 20.0], [0.0, 40.0], [0.0, -20.0], [0.0, -40.0], [20.0, 0.0], [40.0, 0.0], [-20.0, 0.0], [-40.0, 0.0],
        [3.0, 5.0], [-3.0, -5.0], [5.0, -3.0], [-5.0, 3.0], [14.0, 14.0], [-14.0, -14.0], [14.0, -14.0], [-14.0, 14.0],
    ];
    let patrol = vec![[0.0, 0.0], [0.0, 35.0], [0.0, 0.0], [35.0, 0.0], [0.0, 0.0], [0.0, -35.0], [0.0, 0.0], [-35.0, 0.0]];
    WorldSpec { half_extent_m: 50.0, obstacles: o, path_points, patrol }
}

impl WorldSpec {
    /// Loads a scene from TOML; missing fields take the defaults.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::from_toml(&text, path)
    }

    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let spec: WorldSpec = toml::from_str(text).map_err(|source| RobotIoError::Toml { path: path.to_path_buf(), source })?;
        spec.validate().map_err(|what| RobotIoError::malformed(path, what))?;
        Ok(spec)
    }

    /// The whole scene checked: extent, every obstacle, every point; the
    /// error names the field (`world.patrol[2]: [NaN, 1] must be finite`).
    pub fn validate(&self) -> std::result::Result<(), String> {
        let h = self.half_extent_m;
        if !h.is_finite() {
            return Err(format!("world.half_extent_m: {h} must be finite"));
        }
        if !(MIN_HALF_EXTENT_M..=MAX_HALF_EXTENT_M).contains(&h) {
            return Err(format!("world.half_extent_m: {h} is outside {MIN_HALF_EXTENT_M}..={MAX_HALF_EXTENT_M}"));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let ok = match o {
                ObstacleSpec::Box { center, size, yaw_deg, .. } => {
                    center.iter().all(|v| v.is_finite()) && size.iter().all(|v| v.is_finite() && *v > 0.0 && *v <= 4.0 * h) && yaw_deg.is_finite()
                }
                ObstacleSpec::Cylinder { center, radius, height, .. } => {
                    center.iter().all(|v| v.is_finite()) && *radius > 0.0 && *height > 0.0 && *radius <= 4.0 * h && *height <= 4.0 * h && radius.is_finite() && height.is_finite()
                }
            };
            if !ok {
                return Err(format!("world.obstacles[{i}]: obstacle {i} needs a finite centre and sizes positive, finite and at most 4 x half_extent_m"));
            }
        }
        if self.patrol.is_empty() {
            return Err("world.patrol needs at least one waypoint".into());
        }
        if self.path_points.is_empty() {
            return Err("world.path_points needs at least one point".into());
        }
        for (name, pts) in [("patrol", &self.patrol), ("path_points", &self.path_points)] {
            for (i, p) in pts.iter().enumerate() {
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(format!("world.{name}[{i}]: {p:?} must be finite"));
                }
                if p.iter().any(|v| v.abs() > h) {
                    return Err(format!("world.{name}[{i}]: {p:?} lies outside the world (half_extent_m {h})"));
                }
            }
        }
        Ok(())
    }
}

/// The exact shape of an obstacle.
#[derive(Debug, Clone)]
pub enum ObstacleShape {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

/// A placed obstacle with its parry shape and a 2D bounding circle for
/// broad-phase culling.
#[derive(Debug, Clone)]
pub struct Obstacle {
    pub kind: ObstacleKind,
    pub shape: ObstacleShape,
    pub pose: Isometry3<f32>,
    pub center: [f64; 2],
    pub bound_radius: f64,
    pub height: f64,
    /// 2D footprint polygon (for drawing and pedestrian repulsion).
    pub footprint: Vec<[f64; 2]>,
}

impl Obstacle {
    pub fn cast_ray(&self, ray: &Ray, max_t: f32) -> Option<f32> {
        match &self.shape {
            ObstacleShape::Cuboid(c) => c.cast_ray(&self.pose, ray, max_t, true),
            // parry casts against cylinders by GJK, ten times slower than
            // this closed form for an upright cylinder (tests check both agree).
            ObstacleShape::Cylinder(c) => {
                let o = [ray.origin.x as f64, ray.origin.y as f64, ray.origin.z as f64];
                let d = [ray.dir.x as f64, ray.dir.y as f64, ray.dir.z as f64];
                ray_upright_cylinder(o, d, self.center, c.radius as f64, 0.0, self.height).filter(|t| *t <= max_t as f64).map(|t| t as f32)
            }
        }
    }

    /// parry's own ray cast (reference for the closed forms).
    pub fn cast_ray_parry(&self, ray: &Ray, max_t: f32) -> Option<f32> {
        match &self.shape {
            ObstacleShape::Cuboid(c) => c.cast_ray(&self.pose, ray, max_t, true),
            ObstacleShape::Cylinder(c) => c.cast_ray(&self.pose, ray, max_t, true),
        }
    }

    /// Closest point of the footprint to `p` and the distance (0 inside).
    pub fn closest_point_2d(&self, p: [f64; 2]) -> ([f64; 2], f64) {
        match &self.shape {
            ObstacleShape::Cylinder(c) => {
                let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
                let d = (dx * dx + dy * dy).sqrt().max(1e-9);
                let r = c.radius as f64;
                ([self.center[0] + dx / d * r, self.center[1] + dy / d * r], (d - r).max(0.0))
            }
            ObstacleShape::Cuboid(c) => {
                let inv = self.pose.inverse_transform_point(&Point3::new(p[0] as f32, p[1] as f32, 0.0));
                let hx = c.half_extents.x;
                let hy = c.half_extents.y;
                let q = Point3::new(inv.x.clamp(-hx, hx), inv.y.clamp(-hy, hy), 0.0);
                let w = self.pose.transform_point(&q);
                let (dx, dy) = (p[0] - w.x as f64, p[1] - w.y as f64);
                ([w.x as f64, w.y as f64], (dx * dx + dy * dy).sqrt())
            }
        }
    }
}

/// The world ready for queries.
#[derive(Debug, Clone)]
pub struct World {
    pub spec: WorldSpec,
    pub obstacles: Vec<Obstacle>,
}

impl World {
    pub fn new(spec: WorldSpec) -> Self {
        let obstacles = spec
            .obstacles
            .iter()
            .map(|o| match o {
                ObstacleSpec::Box { kind, center, size, yaw_deg } => {
                    let half = Vector3::new(size[0] as f32 / 2.0, size[1] as f32 / 2.0, size[2] as f32 / 2.0);
                    let yaw = yaw_deg.to_radians();
                    let pose = Isometry3::from_parts(
                        Translation3::new(center[0] as f32, center[1] as f32, half.z),
                        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw as f32),
                    );
                    let (c, s) = (yaw.cos(), yaw.sin());
                    let (hx, hy) = (size[0] / 2.0, size[1] / 2.0);
                    let footprint = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
                        .iter()
                        .map(|(x, y)| [center[0] + c * x - s * y, center[1] + s * x + c * y])
                        .collect();
                    Obstacle {
                        kind: *kind,
                        shape: ObstacleShape::Cuboid(Cuboid::new(half)),
                        pose,
                        center: *center,
                        bound_radius: (hx * hx + hy * hy).sqrt(),
                        height: size[2],
                        footprint,
                    }
                }
                ObstacleSpec::Cylinder { kind, center, radius, height } => {
                    // parry's cylinder axis is y: turn it to z.
                    let pose = Isometry3::from_parts(
                        Translation3::new(center[0] as f32, center[1] as f32, *height as f32 / 2.0),
                        UnitQuaternion::from_euler_angles(std::f32::consts::FRAC_PI_2, 0.0, 0.0),
                    );
                    let footprint = (0..12)
                        .map(|k| {
                            let a = k as f64 / 12.0 * std::f64::consts::TAU;
                            [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
                        })
                        .collect();
                    Obstacle {
                        kind: *kind,
                        shape: ObstacleShape::Cylinder(Cylinder::new(*height as f32 / 2.0, *radius as f32)),
                        pose,
                        center: *center,
                        bound_radius: *radius,
                        height: *height,
                        footprint,
                    }
                }
            })
            .collect();
        Self { spec, obstacles }
    }

    /// Distance from a 2D point to the nearest obstacle footprint.
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        self.obstacles.iter().map(|o| o.closest_point_2d(p).1).fold(f64::INFINITY, f64::min)
    }

    /// Nearest obstacle hit of a 3D ray (no broad phase; for tests and the
    /// cameras' occlusion checks).
    pub fn cast_ray(&self, origin: [f64; 3], dir: [f64; 3], max_t: f64) -> Option<f64> {
        let ray = Ray::new(Point3::new(origin[0] as f32, origin[1] as f32, origin[2] as f32), Vector3::new(dir[0] as f32, dir[1] as f32, dir[2] as f32));
        let mut best = max_t as f32;
        let mut hit = None;
        for o in &self.obstacles {
            if let Some(t) = o.cast_ray(&ray, best) {
                best = t;
                hit = Some(t as f64);
            }
        }
        hit
    }
}

/// First hit of a ray (unit `d`) with an upright cylinder standing on
/// `c` from `z0` to `z1` (side and caps); the origin inside gives 0.
pub fn ray_upright_cylinder(o: [f64; 3], d: [f64; 3], c: [f64; 2], r: f64, z0: f64, z1: f64) -> Option<f64> {
    let (ox, oy) = (o[0] - c[0], o[1] - c[1]);
    let inside_xy = ox * ox + oy * oy <= r * r;
    if inside_xy && o[2] >= z0 && o[2] <= z1 {
        return Some(0.0);
    }
    let mut best: Option<f64> = None;
    let a = d[0] * d[0] + d[1] * d[1];
    if a > 1e-12 {
        let b = ox * d[0] + oy * d[1];
        let cc = ox * ox + oy * oy - r * r;
        let disc = b * b - a * cc;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if t >= 0.0 {
                let z = o[2] + t * d[2];
                if z >= z0 && z <= z1 {
                    best = Some(t);
                }
            }
        }
    }
    if d[2].abs() > 1e-12 {
        for zc in [z0, z1] {
            let t = (zc - o[2]) / d[2];
            if t >= 0.0 {
                let (x, y) = (ox + t * d[0], oy + t * d[1]);
                if x * x + y * y <= r * r && best.is_none_or(|b| t < b) {
                    best = Some(t);
                }
            }
        }
    }
    best
}

/// First hit of a ray (unit `d`) with an upright capsule: a cylinder of
/// radius `r` from `z0 + r` to `z1 - r` capped by two half-spheres.
pub fn ray_upright_capsule(o: [f64; 3], d: [f64; 3], c: [f64; 2], r: f64, z0: f64, z1: f64) -> Option<f64> {
    let (lo, hi) = (z0 + r, z1 - r);
    let (ox, oy) = (o[0] - c[0], o[1] - c[1]);
    let mut best: Option<f64> = None;
    let a = d[0] * d[0] + d[1] * d[1];
    if a > 1e-12 {
        let b = ox * d[0] + oy * d[1];
        let cc = ox * ox + oy * oy - r * r;
        let disc = b * b - a * cc;
        if disc < 0.0 {
            return None; // misses the infinite cylinder, so the capsule too
        }
        let t = (-b - disc.sqrt()) / a;
        let z = o[2] + t * d[2];
        if t >= 0.0 && z >= lo && z <= hi {
            return Some(t);
        }
    }
    for zc in [lo, hi] {
        let (px, py, pz) = (ox, oy, o[2] - zc);
        let b = px * d[0] + py * d[1] + pz * d[2];
        let cc = px * px + py * py + pz * pz - r * r;
        let disc = b * b - cc;
        if disc >= 0.0 {
            let t = -b - disc.sqrt();
            if t >= 0.0 && best.is_none_or(|x| t < x) {
                best = Some(t);
            }
        }
    }
    best
}
