//! An NDT map kept up to date as clouds come and go: per resolution the
//! running sums of every voxel (point sum, sum of outer products, count),
//! to which a cloud is added or from which it is taken away, and the
//! voxels (mean, regularised covariance) recomputed only where the sums
//! changed. The mapper's local map is the keyframes near the robot: a new
//! keyframe adds its points, one left behind takes them away, instead of
//! rebuilding every voxel of a few million points at every keyframe (the
//! cost grew with the map: quadratic over a long patrol).
//!
//! The result is [`NdtMap::build`]'s over the same points, up to the order
//! of the floating-point sums (tested).

use std::collections::{HashMap, HashSet};

use nalgebra::{Matrix3, Vector3};

use crate::cloud::VoxelHash;
use crate::error::{LocalizationError, Result};
use crate::ndt_map::{voxel_from_sums, voxel_key, NdtLayer, NdtMap, NdtMapConfig, NdtVoxel};

/// One resolution's running sums and the voxels made from them.
#[derive(Debug, Clone)]
struct LayerSums {
    resolution_m: f64,
    sums: HashMap<[i32; 3], (Vector3<f64>, Matrix3<f64>, u32), VoxelHash>,
    voxels: HashMap<[i32; 3], NdtVoxel>,
    /// Keys whose sums changed since the voxels were last made.
    dirty: HashSet<[i32; 3], VoxelHash>,
}

#[derive(Debug, Clone)]
pub struct IncrementalNdtMap {
    config: NdtMapConfig,
    layers: Vec<LayerSums>,
}

impl IncrementalNdtMap {
    pub fn new(config: &NdtMapConfig) -> Result<Self> {
        if config.resolutions_m.is_empty() {
            return Err(LocalizationError::Input("an NDT map needs at least one resolution".into()));
        }
        if let Some(r) = config.resolutions_m.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            return Err(LocalizationError::Input(format!("NDT resolution {r} m must be finite and > 0")));
        }
        let layers = config.resolutions_m.iter().map(|&r| LayerSums { resolution_m: r, sums: HashMap::default(), voxels: HashMap::new(), dirty: HashSet::default() }).collect();
        Ok(Self { config: config.clone(), layers })
    }

    /// Adds a cloud's (finite) points to every layer.
    pub fn add(&mut self, points: &[[f32; 3]]) {
        self.apply(points, true);
    }

    /// Takes away a cloud added before (the same points).
    pub fn remove(&mut self, points: &[[f32; 3]]) {
        self.apply(points, false);
    }

    /// Forgets every point.
    pub fn clear(&mut self) {
        for l in &mut self.layers {
            l.sums.clear();
            l.voxels.clear();
            l.dirty.clear();
        }
    }

    fn apply(&mut self, points: &[[f32; 3]], add: bool) {
        for layer in &mut self.layers {
            for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
                let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                let key = voxel_key(v.into(), layer.resolution_m);
                layer.dirty.insert(key);
                if add {
                    let e = layer.sums.entry(key).or_insert((Vector3::zeros(), Matrix3::zeros(), 0));
                    e.0 += v;
                    e.1 += v * v.transpose();
                    e.2 += 1;
                } else if let Some(e) = layer.sums.get_mut(&key) {
                    e.0 -= v;
                    e.1 -= v * v.transpose();
                    e.2 = e.2.saturating_sub(1);
                    if e.2 == 0 {
                        layer.sums.remove(&key);
                    }
                }
            }
        }
    }

    /// The map of the points held now (the changed voxels recomputed).
    pub fn map(&mut self) -> NdtMap {
        let min_points = self.config.min_points_per_voxel.max(2);
        let ratio = self.config.min_eigenvalue_ratio;
        for layer in &mut self.layers {
            for key in layer.dirty.drain() {
                let voxel = layer.sums.get(&key).filter(|s| s.2 >= min_points).and_then(|&(sum, outer, n)| voxel_from_sums(sum, outer, n, ratio));
                match voxel {
                    Some(v) => layer.voxels.insert(key, v),
                    None => layer.voxels.remove(&key),
                };
            }
        }
        NdtMap { config: self.config.clone(), layers: self.layers.iter().map(|l| NdtLayer { resolution_m: l.resolution_m, voxels: l.voxels.clone() }).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ndt_score::tests::scene;

    /// Added in pieces, some taken away again: the voxels of a map built at
    /// once from what is left (to 1e-9 relative: only the sums' order differs).
    #[test]
    fn adding_and_removing_clouds_gives_the_map_built_at_once() {
        let config = NdtMapConfig::default();
        let (a, b, c) = (scene(1, 20_000), scene(2, 15_000), scene(3, 10_000));
        let mut inc = IncrementalNdtMap::new(&config).unwrap();
        inc.add(&a);
        inc.add(&b);
        let _ = inc.map();
        inc.add(&c);
        inc.remove(&a);
        let got = inc.map();
        let left: Vec<[f32; 3]> = b.iter().chain(&c).copied().collect();
        let want = NdtMap::build(&left, &config).unwrap();
        assert_eq!(got.layers.len(), want.layers.len());
        for (g, w) in got.layers.iter().zip(&want.layers) {
            assert_eq!(g.resolution_m, w.resolution_m);
            assert_eq!(g.voxels.len(), w.voxels.len(), "at {} m", g.resolution_m);
            assert!(g.voxels.len() > 100);
            for (k, wv) in &w.voxels {
                let gv = g.voxels.get(k).unwrap_or_else(|| panic!("voxel {k:?} missing at {} m", g.resolution_m));
                assert_eq!(gv.count, wv.count);
                for i in 0..3 {
                    assert!((gv.mean[i] - wv.mean[i]).abs() < 1e-9, "{k:?}");
                    for j in 0..3 {
                        let scale = wv.inv_covariance[i][i].abs().max(wv.inv_covariance[j][j].abs());
                        assert!((gv.inv_covariance[i][j] - wv.inv_covariance[i][j]).abs() <= 1e-6 * scale, "{k:?} {i}{j}: {} vs {}", gv.inv_covariance[i][j], wv.inv_covariance[i][j]);
                    }
                }
            }
        }
        // Everything taken away: no voxel left.
        inc.remove(&b);
        inc.remove(&c);
        assert!(inc.map().layers.iter().all(|l| l.voxels.is_empty()));
        assert!(IncrementalNdtMap::new(&NdtMapConfig { resolutions_m: vec![], ..config }).is_err());
    }
}
