//! Synthetic sweeps for tests and benchmarks: a 16-beam LiDAR sweep
//! ray-cast into the simulator's world (its obstacles and the ground
//! plane), and a map accumulated from such sweeps, as the robot's own
//! mapping run would record it.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use sheepdog_robot_io::sim::world::World;

/// RS-16-like scan pattern: 16 rings from -15 to +15 degrees, `azimuth_steps` per turn.
#[derive(Debug, Clone, Copy)]
pub struct SweepPattern {
    pub rings: usize,
    pub min_elevation_deg: f64,
    pub max_elevation_deg: f64,
    pub azimuth_steps: usize,
    pub max_range_m: f64,
    /// Gaussian range noise (the RS-16's is about 2 cm; noiseless ground
    /// at z = 0 would sit exactly on a voxel face, which no real map does).
    pub range_noise_m: f64,
    /// Seeds the noise (per sweep).
    pub seed: u64,
}

impl Default for SweepPattern {
    fn default() -> Self {
        Self { rings: 16, min_elevation_deg: -15.0, max_elevation_deg: 15.0, azimuth_steps: 1800, max_range_m: 100.0, range_noise_m: 0.01, seed: 0 }
    }
}

/// One sweep in the LiDAR frame from `world_from_lidar`: the nearest hit of
/// every ray among the world's obstacles and the ground (z = 0).
pub fn sweep(world: &World, world_from_lidar: &Isometry3<f64>, pattern: &SweepPattern) -> Vec<[f32; 3]> {
    let origin = world_from_lidar.translation.vector;
    (0..pattern.rings * pattern.azimuth_steps)
        .into_par_iter()
        .filter_map(|k| {
            let (ring, step) = (k / pattern.azimuth_steps, k % pattern.azimuth_steps);
            let el = (pattern.min_elevation_deg + (pattern.max_elevation_deg - pattern.min_elevation_deg) * ring as f64 / (pattern.rings - 1).max(1) as f64).to_radians();
            let az = std::f64::consts::TAU * step as f64 / pattern.azimuth_steps as f64;
            let d_lidar = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let d = world_from_lidar.rotation * d_lidar;
            let mut t = pattern.max_range_m;
            if d.z < -1e-9 {
                t = t.min(-origin.z / d.z);
            }
            if let Some(hit) = world.cast_ray([origin.x, origin.y, origin.z], [d.x, d.y, d.z], t) {
                t = t.min(hit);
            }
            (t < pattern.max_range_m).then(|| {
                let p = d_lidar * (t + pattern.range_noise_m * gaussian(pattern.seed, k as u64));
                [p.x as f32, p.y as f32, p.z as f32]
            })
        })
        .collect()
}

/// A standard normal sample from a hash of (seed, index): the same on any thread count.
fn gaussian(seed: u64, index: u64) -> f64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let a = mix(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ index.wrapping_mul(2).wrapping_add(1));
    let b = mix(a ^ 0x2545_f491_4f6c_dd1d);
    let u1 = ((a >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Sweeps from every pose (each its own noise seed), moved into the world frame and concatenated.
pub fn accumulate(world: &World, poses: &[Isometry3<f64>], pattern: &SweepPattern) -> Vec<[f32; 3]> {
    poses
        .iter()
        .enumerate()
        .flat_map(|(i, pose)| {
            let pattern = SweepPattern { seed: pattern.seed.wrapping_add(1 + i as u64), ..*pattern };
            sweep(world, pose, &pattern).into_iter().map(move |p| {
                let q = pose * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [q.x as f32, q.y as f32, q.z as f32]
            })
        })
        .collect()
}

/// LiDAR poses (0.75 m up, level) every `spacing_m` along a closed polyline, heading along it.
pub fn poses_along(path: &[[f64; 2]], spacing_m: f64) -> Vec<Isometry3<f64>> {
    let mut out = Vec::new();
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
        let n = (len / spacing_m).ceil().max(1.0) as usize;
        for k in 0..n {
            let s = k as f64 / n as f64;
            let p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
            out.push(crate::ndt_score::pose_to_isometry(&[p[0], p[1], sheepdog_robot_io::types::LIDAR_HEIGHT_M, 0.0, 0.0, yaw]));
        }
    }
    out
}
