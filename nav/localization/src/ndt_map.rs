//! The NDT map as data: per resolution a hash map from integer voxel
//! coordinates (`floor(p / resolution)`) to the voxel's mean, covariance
//! (regularised as PCL's `VoxelGridCovariance` after Magnusson 2009, eq.
//! 6.11, so flat voxels stay invertible), inverse and point count. Built
//! from a PCD once and cached beside it (`MAP.pcd.ndt`), keyed by the PCD's
//! size and modification time.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{LocalizationError, Result};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NdtMapConfig {
    /// Coarse to fine.
    pub resolutions_m: Vec<f64>,
    /// Voxels with fewer points are dropped (PCL's default: 6).
    pub min_points_per_voxel: u32,
    /// Eigenvalues are floored at this fraction of the largest (PCL: 0.01).
    pub min_eigenvalue_ratio: f64,
}

impl Default for NdtMapConfig {
    fn default() -> Self {
        Self { resolutions_m: vec![2.0, 1.0, 0.5], min_points_per_voxel: 6, min_eigenvalue_ratio: 0.01 }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct NdtVoxel {
    pub mean: [f64; 3],
    /// Regularised sample covariance (divided by n - 1).
    pub covariance: [[f64; 3]; 3],
    pub inv_covariance: [[f64; 3]; 3],
    pub count: u32,
}

/// One resolution of the map.
#[derive(Debug, Clone, PartialEq)]
pub struct NdtLayer {
    pub resolution_m: f64,
    pub voxels: HashMap<[i32; 3], NdtVoxel>,
}

impl NdtLayer {
    /// Voxels of `resolution_m` over `points` (non-finite points skipped).
    pub fn build(points: &[[f32; 3]], resolution_m: f64, config: &NdtMapConfig) -> Result<Self> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(LocalizationError::Input(format!("NDT resolution {resolution_m} m must be finite and > 0")));
        }
        // Per voxel: point sum, sum of outer products, count.
        let mut acc: HashMap<[i32; 3], (Vector3<f64>, Matrix3<f64>, u32)> = HashMap::new();
        for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
            let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let e = acc.entry(voxel_key(v.into(), resolution_m)).or_insert((Vector3::zeros(), Matrix3::zeros(), 0));
            e.0 += v;
            e.1 += v * v.transpose();
            e.2 += 1;
        }
        let voxels = acc
            .into_iter()
            .filter(|(_, (_, _, n))| *n >= config.min_points_per_voxel.max(2))
            .filter_map(|(k, (sum, outer, n))| voxel_from_sums(sum, outer, n, config.min_eigenvalue_ratio).map(|v| (k, v)))
            .collect();
        Ok(Self { resolution_m, voxels })
    }

    pub fn key_of(&self, p: [f64; 3]) -> [i32; 3] {
        voxel_key(p, self.resolution_m)
    }

    pub fn get(&self, key: [i32; 3]) -> Option<&NdtVoxel> {
        self.voxels.get(&key)
    }

    /// The layer as the engine's scorer takes it: plain arrays (keys,
    /// means, inverse covariances as xx xy xz yy yz zz), in key order so
    /// the arrays are the same on every build.
    pub fn engine_grid(&self) -> Result<sheepdog_engine::ndt::NdtGrid> {
        let mut keys: Vec<[i32; 3]> = self.voxels.keys().copied().collect();
        keys.sort_unstable();
        let means = keys.iter().map(|k| self.voxels[k].mean).collect();
        let inv = keys
            .iter()
            .map(|k| {
                let c = &self.voxels[k].inv_covariance;
                [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]]
            })
            .collect();
        Ok(sheepdog_engine::ndt::NdtGrid::new(self.resolution_m, keys, means, inv)?)
    }
}

/// The voxel holding a point.
pub fn voxel_key(p: [f64; 3], resolution_m: f64) -> [i32; 3] {
    p.map(|v| (v / resolution_m).floor().clamp(i32::MIN as f64, i32::MAX as f64) as i32)
}

/// Mean and regularised covariance from the running sums, as PCL does; a
/// voxel whose covariance has a negative or zero spectrum is dropped.
pub(crate) fn voxel_from_sums(sum: Vector3<f64>, outer: Matrix3<f64>, n: u32, min_ratio: f64) -> Option<NdtVoxel> {
    let nf = n as f64;
    let mean = sum / nf;
    let cov = (outer - sum * mean.transpose()) / (nf - 1.0);
    let cov = 0.5 * (cov + cov.transpose());
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (l0, l1, l2) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]], eig.eigenvalues[order[2]]);
    let eps = 1e-12;
    if l0 < -eps || l1 < -eps || l2 <= 0.0 {
        return None;
    }
    let floor = min_ratio * l2;
    let mut vals = eig.eigenvalues;
    if l0 < floor {
        vals[order[0]] = floor;
        if l1 < floor {
            vals[order[1]] = floor;
        }
    }
    let cov = eig.eigenvectors * Matrix3::from_diagonal(&vals) * eig.eigenvectors.transpose();
    let cov = 0.5 * (cov + cov.transpose());
    let inv = cov.try_inverse()?;
    if inv.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let rows = |m: &Matrix3<f64>| [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]];
    Some(NdtVoxel { mean: mean.into(), covariance: rows(&cov), inv_covariance: rows(&inv), count: n })
}

/// All resolutions of a map, coarse to fine.
#[derive(Debug, Clone, PartialEq)]
pub struct NdtMap {
    pub config: NdtMapConfig,
    pub layers: Vec<NdtLayer>,
}

/// What the cache records of the PCD it was built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceStamp {
    pub size_bytes: u64,
    pub mtime_ns: u128,
}

impl SourceStamp {
    pub fn of(path: &Path) -> Result<Self> {
        let io = |source| LocalizationError::Io { path: path.to_path_buf(), source };
        let meta = std::fs::metadata(path).map_err(io)?;
        let mtime = meta.modified().map_err(io)?;
        let mtime_ns = mtime.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        Ok(Self { size_bytes: meta.len(), mtime_ns })
    }
}

const CACHE_MAGIC: &[u8; 8] = b"SDOGNDT\0";
const CACHE_VERSION: u32 = 1;

impl NdtMap {
    pub fn build(points: &[[f32; 3]], config: &NdtMapConfig) -> Result<Self> {
        if config.resolutions_m.is_empty() {
            return Err(LocalizationError::Input("an NDT map needs at least one resolution".into()));
        }
        let layers = config.resolutions_m.iter().map(|&r| NdtLayer::build(points, r, config)).collect::<Result<_>>()?;
        Ok(Self { config: config.clone(), layers })
    }

    /// The layer of a resolution (within 1 mm).
    pub fn layer(&self, resolution_m: f64) -> Option<&NdtLayer> {
        self.layers.iter().find(|l| (l.resolution_m - resolution_m).abs() < 1e-3)
    }

    /// Where the cache of a map PCD lives: beside it, `.ndt` appended.
    pub fn cache_path(pcd: &Path) -> PathBuf {
        let mut s = pcd.as_os_str().to_owned();
        s.push(".ndt");
        PathBuf::from(s)
    }

    /// The map of a PCD: from its cache when the cache matches the PCD's
    /// size and mtime and the config, else built and the cache (re)written.
    pub fn load_or_build(pcd: &Path, config: &NdtMapConfig) -> Result<Self> {
        let stamp = SourceStamp::of(pcd)?;
        let cache = Self::cache_path(pcd);
        match Self::load_cache(&cache, stamp) {
            Ok(map) if map.config == *config => return Ok(map),
            Ok(_) => tracing::info!(cache = %cache.display(), "NDT map cache built with another config; rebuilding"),
            Err(e) if cache.exists() => tracing::warn!("{e}; rebuilding the NDT map"),
            Err(_) => {}
        }
        let cloud = crate::pcd::read_pcd(pcd)?;
        let map = Self::build(&cloud.points, config)?;
        if let Err(e) = map.save_cache(&cache, stamp) {
            tracing::warn!("could not write the NDT map cache: {e}");
        }
        Ok(map)
    }

    /// Writes the cache: magic, version, the source stamp, the config, then
    /// per layer its voxels (key, count, mean, regularised covariance),
    /// little-endian.
    pub fn save_cache(&self, path: &Path, stamp: SourceStamp) -> Result<()> {
        let mut b = Vec::new();
        b.extend_from_slice(CACHE_MAGIC);
        b.extend_from_slice(&CACHE_VERSION.to_le_bytes());
        b.extend_from_slice(&stamp.size_bytes.to_le_bytes());
        b.extend_from_slice(&stamp.mtime_ns.to_le_bytes());
        b.extend_from_slice(&self.config.min_points_per_voxel.to_le_bytes());
        b.extend_from_slice(&self.config.min_eigenvalue_ratio.to_le_bytes());
        b.extend_from_slice(&(self.layers.len() as u32).to_le_bytes());
        for layer in &self.layers {
            b.extend_from_slice(&layer.resolution_m.to_le_bytes());
            b.extend_from_slice(&(layer.voxels.len() as u64).to_le_bytes());
            let mut keys: Vec<&[i32; 3]> = layer.voxels.keys().collect();
            keys.sort_unstable();
            for k in keys {
                let v = &layer.voxels[k];
                k.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
                b.extend_from_slice(&v.count.to_le_bytes());
                v.mean.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
                let c = &v.covariance;
                [c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]].iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
            }
        }
        let io = |source| LocalizationError::Io { path: path.to_path_buf(), source };
        let tmp = path.with_extension("ndt.tmp");
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&b).map_err(io)?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Reads a cache written by [`NdtMap::save_cache`] for a PCD of `stamp`.
    pub fn load_cache(path: &Path, stamp: SourceStamp) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| LocalizationError::Io { path: path.to_path_buf(), source })?;
        let bad = |reason: String| LocalizationError::MapCache { path: path.to_path_buf(), reason };
        let mut r = Reader { b: &bytes, pos: 0 };
        if r.take(8).map_err(&bad)? != CACHE_MAGIC {
            return Err(bad("not an NDT map cache (bad magic)".into()));
        }
        let version = r.u32().map_err(&bad)?;
        if version != CACHE_VERSION {
            return Err(bad(format!("cache version {version}, this build reads {CACHE_VERSION}")));
        }
        let got = SourceStamp { size_bytes: r.u64().map_err(&bad)?, mtime_ns: u128::from_le_bytes(r.array().map_err(&bad)?) };
        if got != stamp {
            return Err(bad(format!("stale: built from a PCD of {} bytes / mtime {} ns, the PCD now has {} / {}", got.size_bytes, got.mtime_ns, stamp.size_bytes, stamp.mtime_ns)));
        }
        let min_points_per_voxel = r.u32().map_err(&bad)?;
        let min_eigenvalue_ratio = r.f64().map_err(&bad)?;
        let n_layers = r.u32().map_err(&bad)? as usize;
        let mut layers = Vec::with_capacity(n_layers.min(16));
        for _ in 0..n_layers {
            layers.push(read_layer(&mut r).map_err(&bad)?);
        }
        if r.pos != bytes.len() {
            return Err(bad(format!("{} bytes after the last layer", bytes.len() - r.pos)));
        }
        let config = NdtMapConfig { resolutions_m: layers.iter().map(|l| l.resolution_m).collect(), min_points_per_voxel, min_eigenvalue_ratio };
        Ok(Self { config, layers })
    }
}

fn read_layer(r: &mut Reader) -> std::result::Result<NdtLayer, String> {
    let resolution_m = r.f64()?;
    let n = r.u64()? as usize;
    // 88 bytes a voxel: refuse a count the file cannot hold before allocating.
    if n > (r.b.len() - r.pos) / 88 {
        return Err(format!("truncated: a layer of {n} voxels at byte {} is longer than the file", r.pos));
    }
    let mut voxels = HashMap::with_capacity(n);
    for _ in 0..n {
        let at = r.pos;
        let key = [r.i32()?, r.i32()?, r.i32()?];
        let count = r.u32()?;
        let mean = [r.f64()?, r.f64()?, r.f64()?];
        let c: Vec<f64> = (0..6).map(|_| r.f64()).collect::<std::result::Result<_, _>>()?;
        let cov = Matrix3::new(c[0], c[1], c[2], c[1], c[3], c[4], c[2], c[4], c[5]);
        let inv = cov.try_inverse().filter(|m| m.iter().all(|v| v.is_finite())).ok_or(format!("voxel at byte {at} has a singular covariance"))?;
        let rows = |m: &Matrix3<f64>| [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]];
        voxels.insert(key, NdtVoxel { mean, covariance: rows(&cov), inv_covariance: rows(&inv), count });
    }
    Ok(NdtLayer { resolution_m, voxels })
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> std::result::Result<&[u8], String> {
        let s = self.b.get(self.pos..self.pos + n).ok_or(format!("truncated at byte {}", self.pos))?;
        self.pos += n;
        Ok(s)
    }
    fn array<const N: usize>(&mut self) -> std::result::Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u32(&mut self) -> std::result::Result<u32, String> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    fn i32(&mut self) -> std::result::Result<i32, String> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    fn u64(&mut self) -> std::result::Result<u64, String> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    fn f64(&mut self) -> std::result::Result<f64, String> {
        Ok(f64::from_le_bytes(self.array()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| m[r][c])
    }

    /// A regular n x n grid of points on the plane z = 0.3 inside voxel (0, 0, 0).
    fn plane(n: usize) -> Vec<[f32; 3]> {
        (0..n).flat_map(|i| (0..n).map(move |j| [(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32, 0.3])).collect()
    }

    #[test]
    fn a_plane_voxel_has_the_uniform_grid_covariance_with_the_normal_floored() {
        let n = 10;
        let layer = NdtLayer::build(&plane(n), 1.0, &NdtMapConfig::default()).unwrap();
        assert_eq!(layer.voxels.len(), 1);
        let v = layer.get([0, 0, 0]).unwrap();
        assert_eq!(v.count, 100);
        for (a, want) in v.mean.iter().zip([0.5, 0.5, 0.3]) {
            assert!((a - want).abs() < 1e-6);
        }
        // Sample variance of x over the grid: each of 10 values (i + 0.5)/10
        // appears 10 times; sum of squared deviations / (N - 1).
        let dev: f64 = (0..n).map(|i| ((i as f64 + 0.5) / n as f64 - 0.5).powi(2)).sum::<f64>() * n as f64;
        let var = dev / (n * n - 1) as f64;
        let c = &v.covariance;
        assert!((c[0][0] - var).abs() < 1e-6 && (c[1][1] - var).abs() < 1e-6, "{c:?} vs {var}");
        assert!(c[0][1].abs() < 1e-6 && c[0][2].abs() < 1e-6 && c[1][2].abs() < 1e-6);
        // The flat direction is floored at 0.01 x the largest eigenvalue.
        assert!((c[2][2] - 0.01 * var).abs() < 1e-9, "{} vs {}", c[2][2], 0.01 * var);
        let prod = mat(&v.covariance) * mat(&v.inv_covariance);
        assert!((prod - Matrix3::identity()).abs().max() < 1e-9);
    }

    #[test]
    fn a_line_voxel_floors_both_small_eigenvalues_along_its_own_axes() {
        // 20 points along the direction (1, 1, 0) / sqrt 2 through (1.5, 1.5, 1.5).
        let d = std::f64::consts::FRAC_1_SQRT_2;
        let pts: Vec<[f32; 3]> = (0..20).map(|i| (i as f64 - 9.5) * 0.04).map(|s| [(1.5 + s * d) as f32, (1.5 + s * d) as f32, 1.5]).collect();
        let layer = NdtLayer::build(&pts, 1.0, &NdtMapConfig::default()).unwrap();
        let v = layer.get([1, 1, 1]).unwrap();
        // Variance along the line: sum of s^2 / 19.
        let var: f64 = (0..20).map(|i| ((i as f64 - 9.5) * 0.04).powi(2)).sum::<f64>() / 19.0;
        let c = mat(&v.covariance);
        let u = Vector3::new(d, d, 0.0);
        let w = Vector3::new(d, -d, 0.0);
        let z: Vector3<f64> = Vector3::z();
        assert!(((u.transpose() * c * u)[0] - var).abs() < 1e-6);
        assert!(((w.transpose() * c * w)[0] - 0.01 * var).abs() < 1e-6);
        assert!(((z.transpose() * c * z)[0] - 0.01 * var).abs() < 1e-6);
    }

    #[test]
    fn voxels_with_fewer_than_six_points_are_dropped() {
        let mut pts = plane(10);
        // Five points in voxel (3, 0, 0): dropped; six in (5, 0, 0): kept.
        pts.extend((0..5).map(|i| [3.1 + 0.1 * i as f32, 0.2 + 0.05 * (i * i) as f32, 0.5]));
        pts.extend((0..6).map(|i| [5.1 + 0.1 * i as f32, 0.2 + 0.05 * (i * i % 7) as f32, 0.1 * i as f32]));
        let layer = NdtLayer::build(&pts, 1.0, &NdtMapConfig::default()).unwrap();
        assert!(layer.get([3, 0, 0]).is_none());
        assert_eq!(layer.get([5, 0, 0]).map(|v| v.count), Some(6));
        assert_eq!(layer.voxels.len(), 2);
        // Negative coordinates floor downwards.
        assert_eq!(layer.key_of([-0.01, 0.0, -2.5]), [-1, 0, -3]);
    }

    #[test]
    fn the_map_cache_round_trips_and_refuses_a_stale_pcd() {
        let dir = std::env::temp_dir().join(format!("sheepdog-ndt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pcd = dir.join("map.pcd");
        let mut pts = plane(10);
        pts.extend(plane(10).iter().map(|p| [p[0] + 1.0, p[1], p[2] + 0.1 * p[0]]));
        crate::pcd::write_pcd(&pcd, &crate::cloud::PointCloud::from_points(pts.clone()), crate::pcd::PcdEncoding::Binary).unwrap();
        let config = NdtMapConfig::default();
        let built = NdtMap::load_or_build(&pcd, &config).unwrap();
        let cache = NdtMap::cache_path(&pcd);
        assert!(cache.exists());
        let loaded = NdtMap::load_cache(&cache, SourceStamp::of(&pcd).unwrap()).unwrap();
        assert_eq!(loaded.config, config);
        for (a, b) in built.layers.iter().zip(&loaded.layers) {
            assert_eq!(a.voxels.len(), b.voxels.len());
            for (k, v) in &a.voxels {
                let w = &b.voxels[k];
                assert_eq!((v.mean, v.covariance, v.count), (w.mean, w.covariance, w.count));
                assert!((mat(&v.inv_covariance) - mat(&w.inv_covariance)).abs().max() < 1e-6 * mat(&v.inv_covariance).abs().max());
            }
        }
        let stale = SourceStamp { size_bytes: 1, mtime_ns: 2 };
        assert!(NdtMap::load_cache(&cache, stale).unwrap_err().to_string().contains("stale"));
        let bytes = std::fs::read(&cache).unwrap();
        std::fs::write(&cache, &bytes[..bytes.len() - 10]).unwrap();
        assert!(NdtMap::load_cache(&cache, SourceStamp::of(&pcd).unwrap()).unwrap_err().to_string().contains("truncated"));
        // A corrupt cache is rebuilt, not fatal.
        assert_eq!(NdtMap::load_or_build(&pcd, &config).unwrap().layers.len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }
}
