//! NDT voxel scoring: for a rigid transform of a scan, the NDT score, its
//! 6-gradient and 6x6 Hessian (Magnusson 2009, eqs. 6.12-6.13, as PCL's
//! `NormalDistributionsTransform::computeDerivatives`), summed over every
//! transformed point and the voxels around it. WGSL
//! (`shaders/ndt_score.wgsl`) with this file's CPU reference in f64.
//!
//! The engine knows nothing of maps or pose parametrisations: it takes the
//! voxels as plain arrays ([`NdtGrid`]) and the pose as its rotation, its
//! translation and the first and second derivatives of the rotation by the
//! three angle parameters ([`NdtPoseDerivatives`]); the caller builds both.
//! The point Jacobian is then `[I | dR_a x]` and the point Hessian
//! `d2R_ab x`, which is exactly what Magnusson's closed forms expand.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use crate::device::Device;
use crate::error::{EngineError, Result};
use crate::gpu::context::GpuContext;
use crate::gpu::readback::Readback;
use crate::shaders;

/// Which voxels a point is scored against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NdtNeighbours {
    /// The point's voxel only.
    Direct1,
    /// The point's voxel and its six face neighbours (ndt_omp's DIRECT7).
    #[default]
    Direct7,
}

impl NdtNeighbours {
    pub fn offsets(self) -> &'static [[i32; 3]] {
        const OFFSETS: [[i32; 3]; 7] = [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
        match self {
            NdtNeighbours::Direct1 => &OFFSETS[..1],
            NdtNeighbours::Direct7 => &OFFSETS,
        }
    }
}

/// One resolution of an NDT map as plain arrays: voxel `i` has integer
/// coordinates `keys[i]` (`floor(p / resolution)`), mean `means[i]` and
/// inverse covariance `inv_covs[i]` as (xx, xy, xz, yy, yz, zz).
#[derive(Clone, Debug)]
pub struct NdtGrid {
    pub resolution_m: f64,
    pub keys: Vec<[i32; 3]>,
    pub means: Vec<[f64; 3]>,
    pub inv_covs: Vec<[f64; 6]>,
    /// The same open-addressing table the GPU scorer holds (there relative
    /// to an origin voxel): entries (kx, ky, kz, voxel), voxel -1 empty.
    table: Vec<[i32; 4]>,
    mask: u32,
    longest_probe: u32,
}

impl NdtGrid {
    pub fn new(resolution_m: f64, keys: Vec<[i32; 3]>, means: Vec<[f64; 3]>, inv_covs: Vec<[f64; 6]>) -> Result<Self> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(EngineError::Input(format!("NDT grid resolution {resolution_m} must be finite and > 0")));
        }
        if keys.len() != means.len() || keys.len() != inv_covs.len() || keys.len() >= (1 << 30) {
            return Err(EngineError::Input(format!("NDT grid: {} keys, {} means, {} inverse covariances", keys.len(), means.len(), inv_covs.len())));
        }
        let (table, mask, longest_probe) = hash_table(&keys)?;
        Ok(Self { resolution_m, keys, means, inv_covs, table, mask, longest_probe })
    }

    pub fn len(&self) -> usize {
        self.keys.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    pub fn lookup(&self, key: [i32; 3]) -> Option<usize> {
        let mut h = ndt_hash(key) & self.mask;
        for _ in 0..=self.longest_probe {
            let e = self.table[h as usize];
            if e[3] < 0 {
                return None;
            }
            if e[0] == key[0] && e[1] == key[1] && e[2] == key[2] {
                return Some(e[3] as usize);
            }
            h = (h + 1) & self.mask;
        }
        None
    }

    pub fn key_of(&self, p: [f64; 3]) -> [i32; 3] {
        p.map(|v| (v / self.resolution_m).floor().clamp(i32::MIN as f64, i32::MAX as f64) as i32)
    }
}

/// A pose as the scorer needs it: `y = R x + t` and the derivatives of `R`
/// by the three angle parameters (`d_rotation[a]`) and their second
/// derivatives (`d2_rotation` in the order aa, ab, ac, bb, bc, cc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NdtPoseDerivatives {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub d_rotation: [[[f64; 3]; 3]; 3],
    pub d2_rotation: [[[f64; 3]; 3]; 6],
}

/// The Gaussian fit of the score (Magnusson's d1, d2) and the neighbourhood.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NdtScoreConfig {
    pub d1: f64,
    pub d2: f64,
    pub neighbours: NdtNeighbours,
    /// Only x, y and yaw are solved (a robot on the ground): the CPU
    /// reference sums only their gradient and Hessian entries (6 of the 21
    /// Hessian terms, one of the three rotation derivatives) and leaves the
    /// others zero; the GPU kernel fills all of them (an optimiser solving
    /// planar ignores the rest either way).
    pub planar: bool,
}

/// Score, gradient and Hessian by the six pose parameters (x, y, z, then
/// the three angles), summed over the scan.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct NdtSums {
    pub score: f64,
    pub gradient: [f64; 6],
    pub hessian: [[f64; 6]; 6],
}

impl NdtSums {
    /// From the 28 floats the device reduces to: score, gradient, then the
    /// upper triangle of the Hessian row by row.
    pub fn from_packed(v: &[f64; 28]) -> Self {
        let mut s = NdtSums { score: v[0], ..Default::default() };
        s.gradient.copy_from_slice(&v[1..7]);
        let mut k = 7;
        for i in 0..6 {
            for j in i..6 {
                s.hessian[i][j] = v[k];
                s.hessian[j][i] = v[k];
                k += 1;
            }
        }
        s
    }
}

/// Index of the pair (a, b), a <= b, of the three angles in `d2_rotation`.
fn pair(a: usize, b: usize) -> usize {
    const P: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];
    P[a][b]
}

fn mat_vec(m: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * x[0] + m[r][1] * x[1] + m[r][2] * x[2])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sym_vec(c: &[f64; 6], x: [f64; 3]) -> [f64; 3] {
    [c[0] * x[0] + c[1] * x[1] + c[2] * x[2], c[1] * x[0] + c[3] * x[1] + c[4] * x[2], c[2] * x[0] + c[4] * x[1] + c[5] * x[2]]
}

/// The CPU reference: sums over `points` (scan frame) of every neighbour
/// voxel's term, in f64.
pub fn ndt_score_cpu(grid: &NdtGrid, points: &[[f32; 3]], pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> NdtSums {
    use rayon::prelude::*;
    // Chunks summed in a fixed order, so the result does not depend on the
    // thread count.
    let parts: Vec<NdtSums> = points.par_chunks(CPU_CHUNK).map(|c| score_chunk(grid, c, None, pose, config, with_hessian)).collect();
    add_chunks(&parts)
}

/// Points per chunk of the CPU reference (the unit of its fixed summation order).
const CPU_CHUNK: usize = 512;

/// The chunks' sums in order, the Hessian's lower triangle mirrored.
fn add_chunks(parts: &[NdtSums]) -> NdtSums {
    let mut s = NdtSums::default();
    for p in parts {
        s.score += p.score;
        for k in 0..6 {
            s.gradient[k] += p.gradient[k];
            for l in k..6 {
                s.hessian[k][l] += p.hessian[k][l];
            }
        }
    }
    for k in 0..6 {
        for l in 0..k {
            s.hessian[k][l] = s.hessian[l][k];
        }
    }
    s
}

/// A scan point's neighbour voxels as last looked up: the voxel key it fell
/// in and the voxels found around that key, in the neighbourhood's order.
/// Between Newton iterations a pose moves by centimetres and most points
/// stay in their voxel, so the hash probes (random reads over a table of
/// megabytes) are made again only for the points that moved to another one.
#[derive(Clone, Copy, Debug, PartialEq)]
struct NeighbourSlot {
    key: [i32; 3],
    n: u8,
    voxels: [u32; 7],
}

impl NeighbourSlot {
    /// No key yet (every real key is looked up).
    const EMPTY: Self = Self { key: [i32::MIN; 3], n: u8::MAX, voxels: [0; 7] };

    fn voxels(&self) -> &[u32] {
        &self.voxels[..self.n as usize]
    }
}

/// The voxels around `key` in the neighbourhood's order: from `slot` when
/// it holds that key, else looked up (and `slot` updated).
fn neighbours_of(grid: &NdtGrid, key: [i32; 3], neighbours: NdtNeighbours, slot: Option<&mut NeighbourSlot>) -> NeighbourSlot {
    if let Some(s) = &slot {
        if s.key == key && s.n != u8::MAX {
            return **s;
        }
    }
    let mut found = NeighbourSlot { key, n: 0, voxels: [0; 7] };
    for off in neighbours.offsets() {
        if let Some(v) = grid.lookup([key[0] + off[0], key[1] + off[1], key[2] + off[2]]) {
            found.voxels[found.n as usize] = v as u32;
            found.n += 1;
        }
    }
    if let Some(s) = slot {
        *s = found;
    }
    found
}

/// The CPU backend's scorer: [`ndt_score_cpu`]'s sums (bit for bit: the same
/// chunks, terms and order) over the thread pool or on the calling thread,
/// with each point's neighbour voxels kept from the last evaluation.
#[derive(Clone, Debug)]
pub struct CpuNdtScorer {
    grid: Arc<NdtGrid>,
    points: Vec<[f32; 3]>,
    cache: Vec<NeighbourSlot>,
    /// The neighbourhood the cache was filled with.
    cached_for: Option<NdtNeighbours>,
    /// Over the thread pool (the default) or on the calling thread alone:
    /// for a scan of a few thousand points (a localiser's sweep, about a
    /// millisecond a pass) the pool's hand-off and its idle workers'
    /// spinning cost more CPU than a second core saves on a shared
    /// machine, and the caller's thread CPU time is then the whole cost.
    /// The sums are the same either way (fixed chunks, fixed order).
    pub parallel: bool,
}

impl CpuNdtScorer {
    pub fn new(grid: Arc<NdtGrid>) -> Self {
        Self { grid, points: Vec::new(), cache: Vec::new(), cached_for: None, parallel: true }
    }

    pub fn set_points(&mut self, points: &[[f32; 3]]) {
        self.points.clear();
        self.points.extend_from_slice(points);
        self.cache.clear();
        self.cache.resize(points.len(), NeighbourSlot::EMPTY);
    }

    /// The cache emptied when the neighbourhood changed.
    fn cache_for(&mut self, neighbours: NdtNeighbours) {
        if self.cached_for != Some(neighbours) {
            self.cache.iter_mut().for_each(|s| *s = NeighbourSlot::EMPTY);
            self.cached_for = Some(neighbours);
        }
    }

    pub fn score(&mut self, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> NdtSums {
        use rayon::prelude::*;
        self.cache_for(config.neighbours);
        let grid = &*self.grid;
        let parts: Vec<NdtSums> = if self.parallel {
            self.points.par_chunks(CPU_CHUNK).zip(self.cache.par_chunks_mut(CPU_CHUNK)).map(|(p, c)| score_chunk(grid, p, Some(c), pose, config, with_hessian)).collect()
        } else {
            self.points.chunks(CPU_CHUNK).zip(self.cache.chunks_mut(CPU_CHUNK)).map(|(p, c)| score_chunk(grid, p, Some(c), pose, config, with_hessian)).collect()
        };
        add_chunks(&parts)
    }

    /// Per point (in the order given to `set_points`) the best neighbour
    /// voxel's score term `-d1 exp(-d2 q / 2)` at `pose`, None where the
    /// point has no neighbour voxel: the terms of Autoware's NVTL, through
    /// the same neighbour cache (after a Newton run at its last pose, no
    /// probe at all).
    pub fn best_terms(&mut self, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, out: &mut Vec<Option<f64>>) {
        self.cache_for(config.neighbours);
        let grid = &*self.grid;
        out.clear();
        out.extend(self.points.iter().zip(self.cache.iter_mut()).map(|(p, slot)| {
            let x = p.map(|v| v as f64);
            let r = mat_vec(&pose.rotation, x);
            let y = [r[0] + pose.translation[0], r[1] + pose.translation[1], r[2] + pose.translation[2]];
            let found = neighbours_of(grid, grid.key_of(y), config.neighbours, Some(slot));
            found.voxels().iter().map(|&v| {
                let (m, ic) = (grid.means[v as usize], &grid.inv_covs[v as usize]);
                let d = [y[0] - m[0], y[1] - m[1], y[2] - m[2]];
                -config.d1 * (-config.d2 * dot(d, sym_vec(ic, d)) / 2.0).exp()
            }).reduce(f64::max)
        }));
    }
}

/// The upper triangle of the Hessian only.
/// `cache`, when given, holds one slot per point of `points`.
fn score_chunk(grid: &NdtGrid, points: &[[f32; 3]], mut cache: Option<&mut [NeighbourSlot]>, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> NdtSums {
    if config.planar {
        return score_chunk_planar(grid, points, cache, pose, config, with_hessian);
    }
    let mut s = NdtSums::default();
    for (i, p) in points.iter().enumerate().filter(|(_, p)| p.iter().all(|v| v.is_finite())) {
        let x = p.map(|v| v as f64);
        let r = mat_vec(&pose.rotation, x);
        let y = [r[0] + pose.translation[0], r[1] + pose.translation[1], r[2] + pose.translation[2]];
        // Point Jacobian columns 3..6 ([I | ja]); the point Hessian blocks
        // are made when a Hessian term first needs them.
        let ja: [[f64; 3]; 3] = [0, 1, 2].map(|a| mat_vec(&pose.d_rotation[a], x));
        let mut hab: Option<[[f64; 3]; 6]> = None;
        let found = neighbours_of(grid, grid.key_of(y), config.neighbours, cache.as_deref_mut().map(|c| &mut c[i]));
        for &v in found.voxels() {
            let Some(VoxelTerm { ic, cd, score, f }) = voxel_term(grid, v as usize, y, config) else { continue };
            s.score += score;
            // a_k = (C d) . j_k; for the translation columns j_k = e_k.
            let a = [cd[0], cd[1], cd[2], dot(cd, ja[0]), dot(cd, ja[1]), dot(cd, ja[2])];
            for (g, ak) in s.gradient.iter_mut().zip(a) {
                *g += f * ak;
            }
            if !with_hessian {
                continue;
            }
            let h = hab.get_or_insert_with(|| [0, 1, 2, 3, 4, 5].map(|k| mat_vec(&pose.d2_rotation[k], x)));
            let cj = [sym_vec(ic, ja[0]), sym_vec(ic, ja[1]), sym_vec(ic, ja[2])];
            let c = [[ic[0], ic[1], ic[2]], [ic[1], ic[3], ic[4]], [ic[2], ic[4], ic[5]]];
            for k in 0..6 {
                for l in k..6 {
                    // j_l . C j_k
                    let jcj = if l < 3 {
                        c[k][l]
                    } else if k < 3 {
                        cj[l - 3][k]
                    } else {
                        dot(ja[l - 3], cj[k - 3])
                    };
                    let point_h = if k >= 3 { dot(cd, h[pair(k - 3, l - 3)]) } else { 0.0 };
                    s.hessian[k][l] += f * (-config.d2 * a[k] * a[l] + point_h + jcj);
                }
            }
        }
    }
    s
}

/// One voxel's Gaussian at a transformed point, shared by the full and the
/// planar scorers: the voxel's inverse covariance, `C d`, the score term
/// and the derivative factor `d1 d2 exp(-d2 d.C d / 2)`; `None` where
/// PCL's guard drops a numerically broken term.
struct VoxelTerm<'a> {
    ic: &'a [f64; 6],
    cd: [f64; 3],
    score: f64,
    f: f64,
}

#[inline]
fn voxel_term<'a>(grid: &'a NdtGrid, v: usize, y: [f64; 3], config: &NdtScoreConfig) -> Option<VoxelTerm<'a>> {
    let m = grid.means[v];
    let ic = &grid.inv_covs[v];
    let d = [y[0] - m[0], y[1] - m[1], y[2] - m[2]];
    let cd = sym_vec(ic, d);
    let e = (-config.d2 * dot(d, cd) / 2.0).exp();
    let e2 = config.d2 * e;
    (0.0..=1.0).contains(&e2).then(|| VoxelTerm { ic, cd, score: -config.d1 * e, f: config.d1 * e2 })
}

/// [`score_chunk`]'s terms for x, y and yaw alone (indices 0, 1, 5): the
/// same closed forms with the yaw column of the point Jacobian and its
/// second derivative only (`d_rotation[2]`, `d2_rotation[5]`); the other
/// entries stay zero.
fn score_chunk_planar(grid: &NdtGrid, points: &[[f32; 3]], mut cache: Option<&mut [NeighbourSlot]>, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> NdtSums {
    let mut s = NdtSums::default();
    let (mut g, mut h) = ([0.0f64; 3], [0.0f64; 6]);
    for (i, p) in points.iter().enumerate().filter(|(_, p)| p.iter().all(|v| v.is_finite())) {
        let x = p.map(|v| v as f64);
        let r = mat_vec(&pose.rotation, x);
        let y = [r[0] + pose.translation[0], r[1] + pose.translation[1], r[2] + pose.translation[2]];
        let jy = mat_vec(&pose.d_rotation[2], x);
        let mut hyy: Option<[f64; 3]> = None;
        let found = neighbours_of(grid, grid.key_of(y), config.neighbours, cache.as_deref_mut().map(|c| &mut c[i]));
        for &v in found.voxels() {
            let Some(VoxelTerm { ic, cd, score, f }) = voxel_term(grid, v as usize, y, config) else { continue };
            s.score += score;
            let a = [cd[0], cd[1], dot(cd, jy)];
            g[0] += f * a[0];
            g[1] += f * a[1];
            g[2] += f * a[2];
            if !with_hessian {
                continue;
            }
            let hy = *hyy.get_or_insert_with(|| mat_vec(&pose.d2_rotation[5], x));
            let cj = sym_vec(ic, jy);
            let d2 = config.d2;
            // (x,x) (x,y) (y,y) (x,yaw) (y,yaw) (yaw,yaw)
            h[0] += f * (-d2 * a[0] * a[0] + ic[0]);
            h[1] += f * (-d2 * a[0] * a[1] + ic[1]);
            h[2] += f * (-d2 * a[1] * a[1] + ic[3]);
            h[3] += f * (-d2 * a[0] * a[2] + cj[0]);
            h[4] += f * (-d2 * a[1] * a[2] + cj[1]);
            h[5] += f * (-d2 * a[2] * a[2] + dot(cd, hy) + dot(jy, cj));
        }
    }
    (s.gradient[0], s.gradient[1], s.gradient[5]) = (g[0], g[1], g[2]);
    (s.hessian[0][0], s.hessian[0][1], s.hessian[1][1], s.hessian[0][5], s.hessian[1][5], s.hessian[5][5]) = (h[0], h[1], h[2], h[3], h[4], h[5]);
    s
}

/// The kernel's parameters, mirrored field for field by `Params` in
/// `shaders/ndt_score.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct NdtParams {
    /// Rows of [R | t] (t relative to the grid's origin voxel).
    pub pose: [[f32; 4]; 3],
    /// dR/da rows, three matrices.
    pub d_rot: [[f32; 4]; 9],
    /// d2R/dadb rows, six matrices (aa, ab, ac, bb, bc, cc).
    pub d2_rot: [[f32; 4]; 18],
    /// d1, d2, 1 / resolution, unused.
    pub gauss: [f32; 4],
    /// points, neighbours (1 or 7), hash mask, longest probe.
    pub counts: [u32; 4],
    /// threads of the accumulate pass, with_hessian, unused, unused.
    pub run: [u32; 4],
}

/// A voxel on the device, mirrored by `Voxel` in the shader.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct NdtGpuVoxel {
    /// Mean relative to the origin voxel's corner; w unused.
    pub mean: [f32; 4],
    /// Inverse covariance xx, xy, xz, yy.
    pub icov_a: [f32; 4],
    /// Inverse covariance yz, zz; unused.
    pub icov_b: [f32; 4],
}

/// Threads of the accumulate pass's grid-stride loop; each writes its 28
/// partial sums, the reduce pass adds them (no workgroup barriers, which
/// are very expensive on software adapters).
pub const NDT_THREADS: u32 = 64 * 32;

/// The hash of a voxel key, as the shader computes it.
pub fn ndt_hash(k: [i32; 3]) -> u32 {
    (k[0] as u32).wrapping_mul(73_856_093) ^ (k[1] as u32).wrapping_mul(19_349_663) ^ (k[2] as u32).wrapping_mul(83_492_791)
}

/// Open-addressing table: entries (kx, ky, kz, voxel) with voxel -1 empty,
/// linear probing; returns the table, its mask and the longest probe run.
fn hash_table(keys: &[[i32; 3]]) -> Result<(Vec<[i32; 4]>, u32, u32)> {
    let size = (keys.len() * 2).next_power_of_two().max(16);
    let mask = (size - 1) as u32;
    let mut table = vec![[0, 0, 0, -1]; size];
    let mut longest = 0u32;
    for (i, k) in keys.iter().enumerate() {
        let mut h = ndt_hash(*k) & mask;
        let mut probe = 0u32;
        while table[h as usize][3] >= 0 {
            if table[h as usize][..3] == k[..] {
                return Err(EngineError::Input(format!("NDT grid: voxel {k:?} appears twice")));
            }
            h = (h + 1) & mask;
            probe += 1;
        }
        table[h as usize] = [k[0], k[1], k[2], i as i32];
        longest = longest.max(probe);
    }
    Ok((table, mask, longest))
}

/// NDT scoring on the GPU: the grid lives on the device as a hash table
/// and voxel array (uploaded once); [`GpuNdtScorer::set_points`] uploads a
/// scan; each [`GpuNdtScorer::score`] is one submission of two dispatches
/// (accumulate per point, reduce the partial sums) and a 28-float readback.
pub struct GpuNdtScorer {
    ctx: Arc<GpuContext>,
    resolution_m: f64,
    /// The grid's origin voxel: keys and means are stored relative to it so
    /// f32 keeps millimetres far from the world origin.
    origin_key: [i32; 3],
    mask: u32,
    longest_probe: u32,
    max_points: usize,
    n_points: usize,
    points: wgpu::Buffer,
    params: wgpu::Buffer,
    out: wgpu::Buffer,
    accumulate: Arc<wgpu::ComputePipeline>,
    reduce: Arc<wgpu::ComputePipeline>,
    accumulate_bg: wgpu::BindGroup,
    reduce_bg: wgpu::BindGroup,
    readback: Readback,
    _buffers: [wgpu::Buffer; 3],
}

impl GpuNdtScorer {
    pub fn new(ctx: Arc<GpuContext>, grid: &NdtGrid, max_points: usize) -> Result<Self> {
        let origin_key = grid.keys.first().copied().unwrap_or([0; 3]);
        let rel: Vec<[i32; 3]> = grid.keys.iter().map(|k| [k[0] - origin_key[0], k[1] - origin_key[1], k[2] - origin_key[2]]).collect();
        let (table, mask, longest_probe) = hash_table(&rel)?;
        let corner = origin_key.map(|k| k as f64 * grid.resolution_m);
        let mut voxels: Vec<NdtGpuVoxel> = grid
            .means
            .iter()
            .zip(&grid.inv_covs)
            .map(|(m, c)| NdtGpuVoxel {
                mean: [(m[0] - corner[0]) as f32, (m[1] - corner[1]) as f32, (m[2] - corner[2]) as f32, 0.0],
                icov_a: [c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32],
                icov_b: [c[4] as f32, c[5] as f32, 0.0, 0.0],
            })
            .collect();
        if voxels.is_empty() {
            voxels.push(NdtGpuVoxel::zeroed());
        }
        let max_points = max_points.max(1);
        let table_buf = ctx.storage_buffer_init("ndt.table", bytemuck::cast_slice(&table));
        let voxel_buf = ctx.storage_buffer_init("ndt.voxels", bytemuck::cast_slice(&voxels));
        let points = ctx.storage_buffer("ndt.points", (max_points * 16) as u64);
        let partial = ctx.storage_buffer("ndt.partial", (NDT_THREADS as usize * 28 * 4) as u64);
        let out = ctx.storage_buffer("ndt.out", 28 * 4);
        let params = ctx.uniform_buffer("ndt.params", bytemuck::cast_slice(&[NdtParams::zeroed()]));
        let accumulate = ctx.pipeline(shaders::NDT_ACCUMULATE)?;
        let reduce = ctx.pipeline(shaders::NDT_REDUCE)?;
        let buffers = [&table_buf, &voxel_buf, &points, &partial, &out, &params];
        let accumulate_bg = ctx.bind_group_partial(&accumulate, "ndt.accumulate", &buffers, &[0, 1, 2, 3, 5]);
        let reduce_bg = ctx.bind_group_partial(&reduce, "ndt.reduce", &buffers, &[3, 4, 5]);
        let readback = Readback::new(&ctx, "ndt.readback", 28 * 4);
        Ok(Self {
            ctx, resolution_m: grid.resolution_m, origin_key, mask, longest_probe, max_points, n_points: 0, points, params, out, accumulate, reduce,
            accumulate_bg, reduce_bg, readback, _buffers: [table_buf, voxel_buf, partial],
        })
    }

    /// Uploads the scan (scan frame); non-finite points are dropped, as the
    /// CPU reference skips them.
    pub fn set_points(&mut self, points: &[[f32; 3]]) -> Result<()> {
        if points.len() > self.max_points {
            return Err(EngineError::Input(format!("{} points exceed the NDT scorer's {}", points.len(), self.max_points)));
        }
        let staged: Vec<[f32; 4]> = points.iter().filter(|p| p.iter().all(|v| v.is_finite())).map(|p| [p[0], p[1], p[2], 1.0]).collect();
        self.n_points = staged.len();
        if !staged.is_empty() {
            self.ctx.queue.write_buffer(&self.points, 0, bytemuck::cast_slice(&staged));
        }
        Ok(())
    }

    fn params(&self, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> NdtParams {
        let corner = self.origin_key.map(|k| k as f64 * self.resolution_m);
        let row = |m: &[[f64; 3]; 3], r: usize, w: f64| [m[r][0] as f32, m[r][1] as f32, m[r][2] as f32, w as f32];
        let mut p = NdtParams::zeroed();
        for (r, (t, c)) in pose.translation.iter().zip(corner).enumerate() {
            p.pose[r] = row(&pose.rotation, r, t - c);
        }
        for a in 0..3 {
            for r in 0..3 {
                p.d_rot[a * 3 + r] = row(&pose.d_rotation[a], r, 0.0);
            }
        }
        for k in 0..6 {
            for r in 0..3 {
                p.d2_rot[k * 3 + r] = row(&pose.d2_rotation[k], r, 0.0);
            }
        }
        p.gauss = [config.d1 as f32, config.d2 as f32, (1.0 / self.resolution_m) as f32, 0.0];
        p.counts = [self.n_points as u32, config.neighbours.offsets().len() as u32, self.mask, self.longest_probe];
        p.run = [NDT_THREADS, u32::from(with_hessian), 0, 0];
        p
    }

    /// Score, gradient and Hessian of the uploaded scan at `pose`.
    pub fn score(&mut self, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> Result<NdtSums> {
        let params = self.params(pose, config, with_hessian);
        self.ctx.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.accumulate);
            pass.set_bind_group(0, &self.accumulate_bg, &[]);
            pass.dispatch_workgroups(NDT_THREADS / 64, 1, 1);
            pass.set_pipeline(&self.reduce);
            pass.set_bind_group(0, &self.reduce_bg, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        self.readback.submit_and_read(&self.ctx, encoder, &[(&self.out, 28 * 4)], |regions| {
            let v: &[f32] = bytemuck::cast_slice(regions[0]);
            let mut packed = [0f64; 28];
            for (d, s) in packed.iter_mut().zip(v) {
                *d = *s as f64;
            }
            NdtSums::from_packed(&packed)
        })
    }
}

/// NDT scoring on whatever backend a [`Device`] is.
pub enum NdtScorerEngine {
    Gpu(Box<GpuNdtScorer>),
    Cpu(CpuNdtScorer),
}

impl NdtScorerEngine {
    pub fn new(device: &Device, grid: Arc<NdtGrid>, max_points: usize) -> Result<Self> {
        Ok(match device {
            Device::Gpu(ctx) => NdtScorerEngine::Gpu(Box::new(GpuNdtScorer::new(ctx.clone(), &grid, max_points)?)),
            Device::Cpu => NdtScorerEngine::Cpu(CpuNdtScorer::new(grid)),
        })
    }

    /// On the CPU backend: score over the thread pool (the default) or on
    /// the calling thread alone (see [`CpuNdtScorer::parallel`]); the
    /// GPU adapter ignores it.
    pub fn set_parallel(&mut self, on: bool) {
        if let NdtScorerEngine::Cpu(c) = self {
            c.parallel = on;
        }
    }

    pub fn set_points(&mut self, points: &[[f32; 3]]) -> Result<()> {
        match self {
            NdtScorerEngine::Gpu(g) => g.set_points(points),
            NdtScorerEngine::Cpu(c) => {
                c.set_points(points);
                Ok(())
            }
        }
    }

    pub fn score(&mut self, pose: &NdtPoseDerivatives, config: &NdtScoreConfig, with_hessian: bool) -> Result<NdtSums> {
        match self {
            NdtScorerEngine::Gpu(g) => g.score(pose, config, with_hessian),
            NdtScorerEngine::Cpu(c) => Ok(c.score(pose, config, with_hessian)),
        }
    }

    /// The CPU scorer, when this is one (the GPU adapter keeps no scan on the host).
    pub fn cpu(&mut self) -> Option<&mut CpuNdtScorer> {
        match self {
            NdtScorerEngine::Cpu(c) => Some(c),
            NdtScorerEngine::Gpu(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hash_table_finds_every_key_within_the_longest_probe() {
        let keys: Vec<[i32; 3]> = (-5..5).flat_map(|x| (-5..5).flat_map(move |y| (0..3).map(move |z| [x, y, z]))).collect();
        let (table, mask, longest) = hash_table(&keys).unwrap();
        assert_eq!(table.len(), 1024);
        for (i, k) in keys.iter().enumerate() {
            let mut h = ndt_hash(*k) & mask;
            let mut found = None;
            for _ in 0..=longest {
                if table[h as usize][..3] == k[..] {
                    found = Some(table[h as usize][3]);
                    break;
                }
                h = (h + 1) & mask;
            }
            assert_eq!(found, Some(i as i32), "{k:?}");
        }
        assert_eq!(table.iter().filter(|e| e[3] >= 0).count(), keys.len());
        assert!(hash_table(&[[1, 2, 3], [4, 5, 6], [1, 2, 3]]).is_err());
        let grid = NdtGrid::new(1.0, keys.clone(), vec![[0.0; 3]; keys.len()], vec![[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]; keys.len()]).unwrap();
        for (i, k) in keys.iter().enumerate() {
            assert_eq!(grid.lookup(*k), Some(i));
        }
        assert_eq!(grid.lookup([100, 0, 0]), None);
    }

    #[test]
    fn packed_sums_unpack_to_a_symmetric_hessian() {
        let v: [f64; 28] = std::array::from_fn(|i| i as f64);
        let s = NdtSums::from_packed(&v);
        assert_eq!(s.score, 0.0);
        assert_eq!(s.gradient, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(s.hessian[0], [7.0, 8.0, 9.0, 10.0, 11.0, 12.0]);
        assert_eq!(s.hessian[1][1], 13.0);
        assert_eq!(s.hessian[5][5], 27.0);
        assert_eq!(s.hessian[4][2], s.hessian[2][4]);
    }
}
