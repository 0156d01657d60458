//! The point cloud as the maps and scans carry it, and the two filters every
//! matcher runs first: voxel-grid downsampling (a centroid per voxel, as
//! PCL's `VoxelGrid`) and cropping by range and height.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::ops::Range;

use crate::error::{LocalizationError, Result};

/// Points (metres, in whatever frame the owner names) with the optional
/// per-point fields a PCD may carry. `intensity` and `ring`, when present,
/// have one entry per point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    pub points: Vec<[f32; 3]>,
    pub intensity: Option<Vec<f32>>,
    pub ring: Option<Vec<u16>>,
}

impl PointCloud {
    pub fn from_points(points: Vec<[f32; 3]>) -> Self {
        Self { points, intensity: None, ring: None }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points at `indices`, with their fields, in that order.
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        PointCloud {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            intensity: self.intensity.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect()),
            ring: self.ring.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect()),
        }
    }

    /// Checks that the optional fields have one entry per point.
    pub fn check(&self) -> Result<()> {
        let n = self.points.len();
        if self.intensity.as_ref().is_some_and(|v| v.len() != n) || self.ring.as_ref().is_some_and(|v| v.len() != n) {
            return Err(LocalizationError::Input(format!("cloud of {n} points has a field of another length")));
        }
        Ok(())
    }
}

/// A multiply-rotate hash (FxHash's) for integer voxel keys: the std
/// SipHash, built against hash flooding, took a third of a sweep's voxel
/// filter; the keys here are coordinates, never chosen by an adversary.
#[derive(Default, Clone, Copy)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(*b as u64);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn write_i32(&mut self, v: i32) {
        self.write_u64(v as u32 as u64);
    }

    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// The [`KeyHasher`] for std's `HashMap`.
pub type VoxelHash = BuildHasherDefault<KeyHasher>;

/// Downsamples to one point per occupied cube of edge `leaf_m`: the
/// centroid of the points inside (intensity averaged too; a voxel keeps the
/// ring of its first point). Voxels are the floor of `p / leaf_m` and come
/// out in PCL's order (z-major, then y, then x). Non-finite points are skipped.
pub fn voxel_grid(cloud: &PointCloud, leaf_m: f32) -> Result<PointCloud> {
    cloud.check()?;
    if !(leaf_m.is_finite() && leaf_m > 0.0) {
        return Err(LocalizationError::Input(format!("voxel leaf {leaf_m} m must be finite and > 0")));
    }
    struct Acc {
        sum: [f64; 3],
        intensity: f64,
        n: u32,
        first: usize,
    }
    let inv = 1.0 / leaf_m as f64;
    let mut voxels: HashMap<[i64; 3], Acc, VoxelHash> = HashMap::with_capacity_and_hasher(cloud.points.len() / 4, VoxelHash::default());
    for (i, p) in cloud.points.iter().enumerate().filter(|(_, p)| p.iter().all(|v| v.is_finite())) {
        let key = p.map(|v| (v as f64 * inv).floor() as i64);
        let acc = voxels.entry(key).or_insert(Acc { sum: [0.0; 3], intensity: 0.0, n: 0, first: i });
        for (s, v) in acc.sum.iter_mut().zip(p) {
            *s += *v as f64;
        }
        acc.intensity += cloud.intensity.as_ref().map_or(0.0, |v| v[i] as f64);
        acc.n += 1;
    }
    let mut keys: Vec<[i64; 3]> = voxels.keys().copied().collect();
    keys.sort_unstable_by_key(|k| (k[2], k[1], k[0]));
    let mut out = PointCloud {
        points: Vec::with_capacity(keys.len()),
        intensity: cloud.intensity.as_ref().map(|_| Vec::with_capacity(keys.len())),
        ring: cloud.ring.as_ref().map(|_| Vec::with_capacity(keys.len())),
    };
    for k in &keys {
        let acc = &voxels[k];
        let n = acc.n as f64;
        out.points.push(acc.sum.map(|s| (s / n) as f32));
        if let Some(v) = out.intensity.as_mut() {
            v.push((acc.intensity / n) as f32);
        }
        if let (Some(v), Some(r)) = (out.ring.as_mut(), cloud.ring.as_ref()) {
            v.push(r[acc.first]);
        }
    }
    Ok(out)
}

/// The points whose distance from the origin (3D) lies in `range_m` and
/// whose z lies in `z_m` (both half-open, metres, in the cloud's frame).
pub fn crop(cloud: &PointCloud, range_m: Range<f32>, z_m: Range<f32>) -> PointCloud {
    let keep: Vec<usize> = cloud
        .points
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            range_m.contains(&r) && z_m.contains(&p[2])
        })
        .map(|(i, _)| i)
        .collect();
    cloud.select(&keep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_grid_gives_the_centroid_per_voxel_in_pcl_order() {
        let cloud = PointCloud {
            points: vec![[0.1, 0.1, 0.1], [0.3, 0.5, 0.2], [1.2, 0.1, 0.1], [-0.2, 0.0, 0.0], [0.1, 0.2, 1.5], [0.9, 0.9, 0.9]],
            intensity: Some(vec![1.0, 3.0, 5.0, 7.0, 9.0, 11.0]),
            ring: Some(vec![0, 1, 2, 3, 4, 5]),
        };
        let out = voxel_grid(&cloud, 1.0).unwrap();
        // Voxels: (0,0,0) <- points 0, 1, 5; (1,0,0) <- 2; (-1,0,0) <- 3; (0,0,1) <- 4.
        // PCL order: z, then y, then x: (-1,0,0), (0,0,0), (1,0,0), (0,0,1).
        let want = [[-0.2, 0.0, 0.0], [(0.1 + 0.3 + 0.9) / 3.0, (0.1 + 0.5 + 0.9) / 3.0, (0.1 + 0.2 + 0.9) / 3.0], [1.2, 0.1, 0.1], [0.1, 0.2, 1.5]];
        assert_eq!(out.len(), 4);
        for (got, want) in out.points.iter().zip(want) {
            for a in 0..3 {
                assert!((got[a] - want[a] as f32).abs() < 1e-6, "{got:?} vs {want:?}");
            }
        }
        assert_eq!(out.intensity.unwrap(), vec![7.0, 5.0, 5.0, 9.0]);
        assert_eq!(out.ring.unwrap(), vec![3, 0, 2, 4]);
    }

    #[test]
    fn voxel_grid_skips_non_finite_points_and_rejects_a_bad_leaf() {
        let cloud = PointCloud::from_points(vec![[0.1, 0.1, 0.1], [f32::NAN, 0.0, 0.0], [0.2, 0.3, 0.4]]);
        let out = voxel_grid(&cloud, 0.5).unwrap();
        assert_eq!(out.points.len(), 1);
        assert!((out.points[0][0] - 0.15).abs() < 1e-6 && (out.points[0][1] - 0.2).abs() < 1e-6 && (out.points[0][2] - 0.25).abs() < 1e-6);
        assert!(voxel_grid(&cloud, 0.0).is_err());
        assert!(voxel_grid(&cloud, f32::NAN).is_err());
    }

    #[test]
    fn crop_keeps_the_range_and_height_band() {
        let cloud = PointCloud {
            points: vec![[0.5, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 2.5], [10.0, 0.0, 0.0], [0.0, 2.0, -0.5]],
            intensity: Some(vec![0.0, 1.0, 2.0, 3.0, 4.0]),
            ring: None,
        };
        let out = crop(&cloud, 1.0..10.0, -1.0..2.0);
        // Kept: (3,4,0) at 5 m and (0,2,-0.5) at 2.06 m; (0.5,0,0) too near,
        // (3,4,2.5) too high, (10,0,0) at the open end of the range.
        assert_eq!(out.points, vec![[3.0, 4.0, 0.0], [0.0, 2.0, -0.5]]);
        assert_eq!(out.intensity.unwrap(), vec![1.0, 4.0]);
    }
}
