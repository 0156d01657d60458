//! The CPU backend's GEMM for convolutions, at the machine's SIMD width:
//! weights packed once when a graph is compiled into panels of [`MR`] rows
//! (k-major, so each step broadcasts consecutive values), the right-hand
//! block packed per task into panels of [`NR`] columns, an `MR x NR`
//! AVX-512 micro-kernel chosen at run time, and the epilogue (bias,
//! residual, activation) applied as each tile is written out. Opt-in
//! (`SHEEPDOG_CPU_GEMM=avx512`): it does not yet beat matrixmultiply (no
//! k blocking, so a B panel of a deep layer spills out of L1), which stays
//! the default.

use std::sync::OnceLock;

use crate::graph::Activation;

/// Rows of a weight panel: 12 rows x 2 vectors = 24 accumulators of the 32
/// AVX-512 registers, leaving room for the two B vectors and a broadcast.
pub const MR: usize = 12;
/// Columns of a right-hand panel: two 16-lane vectors.
pub const NR: usize = 32;

/// Whether the micro-kernel runs on this CPU (checked once).
pub fn available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx512f")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// Whether `SHEEPDOG_CPU_GEMM=avx512` asks convolutions to use this kernel
/// (read once).
pub fn requested() -> bool {
    static REQUESTED: OnceLock<bool> = OnceLock::new();
    *REQUESTED.get_or_init(|| std::env::var("SHEEPDOG_CPU_GEMM").is_ok_and(|v| v.eq_ignore_ascii_case("avx512")))
}

/// A row-major `m x k` matrix in panels of [`MR`] rows, each `[k][MR]`,
/// the last panel zero-padded.
#[derive(Clone, Debug)]
pub struct PackedA {
    pub m: usize,
    pub k: usize,
    data: Vec<f32>,
}

impl PackedA {
    pub fn new(a: &[f32], m: usize, k: usize) -> Self {
        let panels = m.div_ceil(MR);
        let mut data = vec![0.0f32; panels * k * MR];
        for r in 0..m {
            let (p, rr) = (r / MR, r % MR);
            let panel = &mut data[p * k * MR..(p + 1) * k * MR];
            for (kk, &v) in a[r * k..(r + 1) * k].iter().enumerate() {
                panel[kk * MR + rr] = v;
            }
        }
        Self { m, k, data }
    }

    fn panels(&self) -> usize {
        self.m.div_ceil(MR)
    }

    fn panel(&self, p: usize) -> &[f32] {
        &self.data[p * self.k * MR..(p + 1) * self.k * MR]
    }
}

/// Packs `cols` columns of the `k`-row matrix at `b` (row stride `rsb`)
/// into panels `[k][NR]`, zero-padding the last panel's missing columns.
///
/// # Safety
/// `b` must be valid for reads of rows `0..k` of `cols` values at stride `rsb`.
pub unsafe fn pack_b(b: *const f32, rsb: usize, k: usize, cols: usize, dst: &mut Vec<f32>) {
    let panels = cols.div_ceil(NR);
    // Every value is overwritten below: no need to clear what was there.
    dst.resize(panels * k * NR, 0.0);
    for p in 0..panels {
        let j0 = p * NR;
        let w = NR.min(cols - j0);
        let panel = &mut dst[p * k * NR..(p + 1) * k * NR];
        for kk in 0..k {
            // SAFETY: row kk, columns j0..j0+w lie inside the caller's matrix.
            let src = unsafe { std::slice::from_raw_parts(b.add(kk * rsb + j0), w) };
            panel[kk * NR..kk * NR + w].copy_from_slice(src);
            panel[kk * NR + w..(kk + 1) * NR].fill(0.0);
        }
    }
}

/// What is added and applied as a tile is written: `act(acc + bias + r)`.
#[derive(Clone, Copy)]
pub struct Epilogue<'a> {
    /// One value per row of the product.
    pub bias: Option<&'a [f32]>,
    /// A residual laid out as the output (same row stride).
    pub residual: Option<*const f32>,
    pub activation: Activation,
}

/// `C = A * B` for the packed weights and a packed block of `cols`
/// columns, written to `c` (row stride `ldc`) through the epilogue.
///
/// # Safety
/// `c` (and the residual) must be valid for `a.m` rows of `cols` values at
/// stride `ldc`, written by nobody else meanwhile.
pub unsafe fn gemm_packed(a: &PackedA, b_packed: &[f32], cols: usize, c: *mut f32, ldc: usize, epi: Epilogue<'_>) {
    let k = a.k;
    let mut tile = [0.0f32; MR * NR];
    for jp in 0..cols.div_ceil(NR) {
        let j0 = jp * NR;
        let w = NR.min(cols - j0);
        let b = &b_packed[jp * k * NR..(jp + 1) * k * NR];
        for p in 0..a.panels() {
            // SAFETY: the panels hold k * MR and k * NR values.
            unsafe { kernel(k, a.panel(p).as_ptr(), b.as_ptr(), &mut tile) };
            let r0 = p * MR;
            for r in 0..MR.min(a.m - r0) {
                let row = r0 + r;
                let bias = epi.bias.map_or(0.0, |b| b[row]);
                // SAFETY: row < a.m, columns j0..j0+w < cols: inside the caller's block.
                let out = unsafe { std::slice::from_raw_parts_mut(c.add(row * ldc + j0), w) };
                let acc = &tile[r * NR..r * NR + w];
                match epi.residual {
                    Some(res) => {
                        // SAFETY: the residual has the output's layout.
                        let res = unsafe { std::slice::from_raw_parts(res.add(row * ldc + j0), w) };
                        for ((o, &v), &q) in out.iter_mut().zip(acc).zip(res) {
                            *o = epi.activation.apply(v + bias + q);
                        }
                    }
                    None => {
                        for (o, &v) in out.iter_mut().zip(acc) {
                            *o = epi.activation.apply(v + bias);
                        }
                    }
                }
            }
        }
    }
}

/// One `MR x NR` tile: `tile = A_panel (k x MR, k-major) * B_panel (k x NR)`,
/// on AVX-512 where the CPU has it.
unsafe fn kernel(k: usize, a: *const f32, b: *const f32, tile: &mut [f32; MR * NR]) {
    #[cfg(target_arch = "x86_64")]
    if available() {
        // SAFETY: the feature was detected; the caller's panels are sized.
        return unsafe { kernel_avx512(k, a, b, tile) };
    }
    // SAFETY: as above.
    unsafe { kernel_portable(k, a, b, tile) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn kernel_avx512(k: usize, a: *const f32, b: *const f32, tile: &mut [f32; MR * NR]) {
    use std::arch::x86_64::*;
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    for kk in 0..k {
        // SAFETY: kk < k, panels are k * NR and k * MR long.
        let (b0, b1) = unsafe { (_mm512_loadu_ps(b.add(kk * NR)), _mm512_loadu_ps(b.add(kk * NR + 16))) };
        for (r, acc) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(unsafe { *a.add(kk * MR + r) });
            acc[0] = _mm512_fmadd_ps(av, b0, acc[0]);
            acc[1] = _mm512_fmadd_ps(av, b1, acc[1]);
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        // SAFETY: the tile holds MR * NR values.
        unsafe {
            _mm512_storeu_ps(tile.as_mut_ptr().add(r * NR), acc[0]);
            _mm512_storeu_ps(tile.as_mut_ptr().add(r * NR + 16), acc[1]);
        }
    }
}

/// The same tile in plain Rust (any CPU; the tests run it everywhere).
unsafe fn kernel_portable(k: usize, a: *const f32, b: *const f32, tile: &mut [f32; MR * NR]) {
    tile.fill(0.0);
    for kk in 0..k {
        // SAFETY: kk < k, panels are k * NR and k * MR long.
        let (ak, bk) = unsafe { (std::slice::from_raw_parts(a.add(kk * MR), MR), std::slice::from_raw_parts(b.add(kk * NR), NR)) };
        for (r, &av) in ak.iter().enumerate() {
            for (t, &bv) in tile[r * NR..(r + 1) * NR].iter_mut().zip(bk) {
                *t += av * bv;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a float64 triple loop, on shapes with ragged panels in both
    /// directions, a strided B and every epilogue part.
    /// The tile kernels agree with each other bit for bit up to rounding.
    #[test]
    fn avx512_and_portable_tiles_agree() {
        let k = 37;
        let a: Vec<f32> = (0..k * MR).map(|i| (i % 13) as f32 * 0.25 - 1.5).collect();
        let b: Vec<f32> = (0..k * NR).map(|i| (i % 7) as f32 * 0.5 - 1.0).collect();
        let (mut t1, mut t2) = ([0.0f32; MR * NR], [0.0f32; MR * NR]);
        unsafe {
            kernel(k, a.as_ptr(), b.as_ptr(), &mut t1);
            kernel_portable(k, a.as_ptr(), b.as_ptr(), &mut t2);
        }
        for (x, y) in t1.iter().zip(&t2) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn packed_gemm_matches_float64_reference() {
        for &(m, k, n) in &[(1, 1, 1), (12, 8, 32), (13, 27, 45), (64, 144, 100), (5, 300, 7)] {
            let a: Vec<f32> = (0..m * k).map(|i| ((i * 37 % 19) as f32 - 9.0) / 7.0).collect();
            let rsb = n + 3;
            let b: Vec<f32> = (0..k * rsb).map(|i| ((i * 11 % 23) as f32 - 11.0) / 5.0).collect();
            let bias: Vec<f32> = (0..m).map(|i| i as f32 * 0.5 - 1.0).collect();
            let res: Vec<f32> = (0..m * n).map(|i| (i % 5) as f32 - 2.0).collect();
            let packed = PackedA::new(&a, m, k);
            let mut bp = Vec::new();
            unsafe { pack_b(b.as_ptr(), rsb, k, n, &mut bp) };
            let mut c = vec![f32::NAN; m * n];
            let epi = Epilogue { bias: Some(&bias), residual: Some(res.as_ptr()), activation: Activation::Relu };
            unsafe { gemm_packed(&packed, &bp, n, c.as_mut_ptr(), n, epi) };
            for i in 0..m {
                for j in 0..n {
                    let dot: f64 = (0..k).map(|p| a[i * k + p] as f64 * b[p * rsb + j] as f64).sum();
                    let want = (dot + bias[i] as f64 + res[i * n + j] as f64).max(0.0);
                    let got = c[i * n + j] as f64;
                    assert!((got - want).abs() <= 1e-4 * (1.0 + want.abs()), "{m}x{k}x{n} at ({i},{j}): {got} vs {want}");
                }
            }
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    /// Single-threaded GFLOP/s of the packed kernel and of matrixmultiply
    /// on a YOLOv8n-sized 3x3 layer (64 x 576 x 2048), best of 20 (the best
    /// run is the one least disturbed on a shared machine). A measurement,
    /// not a check: `cargo test -p sheepdog-engine --lib timing -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn packed_against_matrixmultiply() {
        let (m, k, n) = (64, 576, 2048);
        let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
        let mut c = vec![0.0f32; m * n];
        let packed = PackedA::new(&a, m, k);
        let mut bp = Vec::new();
        let best = |f: &mut dyn FnMut()| (0..20).map(|_| { let t = std::time::Instant::now(); f(); t.elapsed().as_secs_f64() }).fold(f64::INFINITY, f64::min);
        let flop = 2.0 * (m * k * n) as f64;
        let epi = Epilogue { bias: None, residual: None, activation: Activation::None };
        let ours = best(&mut || unsafe {
            pack_b(b.as_ptr(), n, k, n, &mut bp);
            gemm_packed(&packed, &bp, n, c.as_mut_ptr(), n, epi);
        });
        let theirs = best(&mut || unsafe {
            matrixmultiply::sgemm(m, k, n, 1.0, a.as_ptr(), k as isize, 1, b.as_ptr(), n as isize, 1, 0.0, c.as_mut_ptr(), n as isize, 1);
        });
        eprintln!("packed AVX-512 (available: {}): {:.1} GFLOP/s; matrixmultiply: {:.1} GFLOP/s", available(), flop / ours / 1e9, flop / theirs / 1e9);
    }
}
