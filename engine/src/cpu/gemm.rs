//! The CPU backend's packed GEMM for convolutions, at the machine's SIMD
//! width chosen at run time (AVX-512: 12 x 32 tiles; AVX2 + FMA: 6 x 16;
//! else a portable 6 x 16 loop): weights packed once when a graph is
//! compiled into panels of `mr` rows (k-major, so each step broadcasts
//! consecutive values), the right-hand block packed per task into panels of
//! `nr` columns, the depth cut into blocks of [`KC`] so that one B panel
//! (KC x nr) stays in L1 while every A panel streams past it from L2, and
//! the epilogue (bias, residual, activation) applied as each tile's last
//! depth block is written out.

use std::sync::OnceLock;

use crate::graph::Activation;

/// Depth of one block: a B panel of KC x 16 floats is 16 KiB (half of L1d),
/// an A panel of KC x 6 is 6 KiB.
pub const KC: usize = 256;

/// The micro-kernel in use, picked once from the CPU's features.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    Avx512,
    Avx2,
    Portable,
}

impl Isa {
    /// Rows of a weight panel and columns of a right-hand panel. AVX-512:
    /// 12 rows x 2 vectors = 24 of the 32 registers; AVX2: 6 x 2 = 12 of 16,
    /// leaving room for the two B vectors and a broadcast.
    pub fn tile(self) -> (usize, usize) {
        match self {
            Isa::Avx512 => (12, 32),
            Isa::Avx2 | Isa::Portable => (6, 16),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }
}

/// The widest micro-kernel this CPU runs (checked once).
pub fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    })
}

/// Whether the packed kernel runs at a SIMD width on this CPU.
pub fn available() -> bool {
    isa() != Isa::Portable
}

/// Whether convolutions use this kernel (read once): only when
/// `SHEEPDOG_CPU_GEMM=packed` asks for it. Measured on a 2-core AVX2 EPYC
/// it is not yet faster than matrixmultiply's kernel in the convolution
/// path (eight YOLOv8n-shaped layers, one thread, best of five rounds:
/// 102.7 against 89.7 ms), so matrixmultiply stays the default.
pub fn requested() -> bool {
    static REQUESTED: OnceLock<bool> = OnceLock::new();
    *REQUESTED.get_or_init(|| std::env::var("SHEEPDOG_CPU_GEMM").is_ok_and(|v| v.eq_ignore_ascii_case("packed")))
}

/// Largest tile of any kernel (the scratch tile for ragged edges).
const MAX_TILE: usize = 12 * 32;

/// A row-major `m x k` matrix in panels of `mr` rows, each `[k][mr]`,
/// the last panel zero-padded.
#[derive(Clone, Debug)]
pub struct PackedA {
    pub m: usize,
    pub k: usize,
    isa: Isa,
    data: Vec<f32>,
}

impl PackedA {
    /// Packs for this CPU's kernel.
    pub fn new(a: &[f32], m: usize, k: usize) -> Self {
        Self::for_isa(a, m, k, isa())
    }

    /// Packs for the kernel of `isa` (tests pack for the portable one too).
    pub fn for_isa(a: &[f32], m: usize, k: usize, isa: Isa) -> Self {
        let (mr, _) = isa.tile();
        let panels = m.div_ceil(mr);
        let mut data = vec![0.0f32; panels * k * mr];
        for r in 0..m {
            let (p, rr) = (r / mr, r % mr);
            let panel = &mut data[p * k * mr..(p + 1) * k * mr];
            for (kk, &v) in a[r * k..(r + 1) * k].iter().enumerate() {
                panel[kk * mr + rr] = v;
            }
        }
        Self { m, k, isa, data }
    }

    pub fn isa(&self) -> Isa {
        self.isa
    }

    fn mr(&self) -> usize {
        self.isa.tile().0
    }

    pub fn panels(&self) -> usize {
        self.m.div_ceil(self.mr())
    }

    fn panel(&self, p: usize) -> &[f32] {
        let n = self.k * self.mr();
        &self.data[p * n..(p + 1) * n]
    }
}

/// Packs `cols` columns of the `k`-row matrix at `b` (row stride `rsb`)
/// into panels `[k][nr]` for `a`'s kernel, zero-padding the last panel's
/// missing columns.
///
/// # Safety
/// `b` must be valid for reads of rows `0..k` of `cols` values at stride `rsb`.
pub unsafe fn pack_b(a: &PackedA, b: *const f32, rsb: usize, k: usize, cols: usize, dst: &mut Vec<f32>) {
    let (_, nr) = a.isa.tile();
    let panels = cols.div_ceil(nr);
    // Every value is overwritten below: no need to clear what was there.
    dst.resize(panels * k * nr, 0.0);
    for p in 0..panels {
        let j0 = p * nr;
        let w = nr.min(cols - j0);
        let panel = &mut dst[p * k * nr..(p + 1) * k * nr];
        for kk in 0..k {
            // SAFETY: row kk, columns j0..j0+w lie inside the caller's matrix.
            let src = unsafe { std::slice::from_raw_parts(b.add(kk * rsb + j0), w) };
            panel[kk * nr..kk * nr + w].copy_from_slice(src);
            panel[kk * nr + w..(kk + 1) * nr].fill(0.0);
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
    // SAFETY: the caller's contract, over every panel.
    unsafe { gemm_packed_panels(a, 0..a.panels(), b_packed, cols, c, ldc, epi) }
}

/// As [`gemm_packed`] for the rows of A's panels `panels` alone (rows
/// `panels.start * mr ..`), so that a layer with few output pixels can
/// still be split between threads by its output channels.
///
/// # Safety
/// As [`gemm_packed`], for those rows.
pub unsafe fn gemm_packed_panels(a: &PackedA, panels: std::ops::Range<usize>, b_packed: &[f32], cols: usize, c: *mut f32, ldc: usize, epi: Epilogue<'_>) {
    let (k, (mr, nr)) = (a.k, a.isa.tile());
    let mut tile = [0.0f32; MAX_TILE];
    let mut k0 = 0;
    while k0 < k.max(1) {
        let kc = KC.min(k - k0);
        let (first, last) = (k0 == 0, k0 + kc >= k);
        for jp in 0..cols.div_ceil(nr) {
            let j0 = jp * nr;
            let w = nr.min(cols - j0);
            let b = &b_packed[jp * k * nr + k0 * nr..];
            for p in panels.clone() {
                let r0 = p * mr;
                let h = mr.min(a.m - r0);
                let ap = &a.panel(p)[k0 * mr..];
                // SAFETY: rows r0..r0+h, columns j0..j0+w lie in the caller's block.
                let cp = unsafe { c.add(r0 * ldc + j0) };
                if h == mr && w == nr {
                    // SAFETY: a full tile of C at stride ldc; panels hold kc steps.
                    unsafe { kernel(a.isa, kc, ap.as_ptr(), b.as_ptr(), cp, ldc, !first) };
                } else {
                    // A ragged edge goes through the scratch tile.
                    if !first {
                        for r in 0..h {
                            // SAFETY: inside the caller's block, as above.
                            let src = unsafe { std::slice::from_raw_parts(cp.add(r * ldc), w) };
                            tile[r * nr..r * nr + w].copy_from_slice(src);
                        }
                    }
                    // SAFETY: the scratch tile holds mr x nr values at stride nr.
                    unsafe { kernel(a.isa, kc, ap.as_ptr(), b.as_ptr(), tile.as_mut_ptr(), nr, !first) };
                    for r in 0..h {
                        // SAFETY: inside the caller's block, as above.
                        let dst = unsafe { std::slice::from_raw_parts_mut(cp.add(r * ldc), w) };
                        dst.copy_from_slice(&tile[r * nr..r * nr + w]);
                    }
                }
                if last {
                    for r in 0..h {
                        let row = r0 + r;
                        let bias = epi.bias.map_or(0.0, |b| b[row]);
                        // SAFETY: inside the caller's block; the residual has the output's layout.
                        let out = unsafe { std::slice::from_raw_parts_mut(cp.add(r * ldc), w) };
                        let res = epi.residual.map(|res| unsafe { std::slice::from_raw_parts(res.add(row * ldc + j0), w) });
                        epilogue(out, bias, res, epi.activation);
                    }
                }
            }
        }
        if k == 0 {
            break;
        }
        k0 += kc;
    }
}

/// `v = act(v + bias + r)` over one tile row.
#[inline]
fn epilogue(row: &mut [f32], bias: f32, residual: Option<&[f32]>, act: Activation) {
    match residual {
        Some(r) => {
            for (v, r) in row.iter_mut().zip(r) {
                *v = *v + bias + r;
            }
        }
        None => {
            for v in row.iter_mut() {
                *v += bias;
            }
        }
    }
    crate::cpu::simd::activate(row, act);
}

/// One tile: `C (+)= A_panel (kc x mr, k-major) * B_panel (kc x nr)`, with
/// C at stride `ldc`, loaded first when `accumulate`.
unsafe fn kernel(isa: Isa, kc: usize, a: *const f32, b: *const f32, c: *mut f32, ldc: usize, accumulate: bool) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the feature was detected when `isa` was chosen; the caller's panels are sized.
        Isa::Avx512 => unsafe { kernel_avx512(kc, a, b, c, ldc, accumulate) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { kernel_avx2(kc, a, b, c, ldc, accumulate) },
        // SAFETY: as above.
        _ => unsafe { kernel_portable(isa.tile(), kc, a, b, c, ldc, accumulate) },
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn kernel_avx512(kc: usize, a: *const f32, b: *const f32, c: *mut f32, ldc: usize, accumulate: bool) {
    use std::arch::x86_64::*;
    const MR: usize = 12;
    const NR: usize = 32;
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    if accumulate {
        for (r, acc) in acc.iter_mut().enumerate() {
            // SAFETY: the caller's tile is MR rows of NR values at stride ldc.
            unsafe { *acc = [_mm512_loadu_ps(c.add(r * ldc)), _mm512_loadu_ps(c.add(r * ldc + 16))] };
        }
    }
    for kk in 0..kc {
        // SAFETY: kk < kc, panels hold kc * NR and kc * MR values.
        let (b0, b1) = unsafe { (_mm512_loadu_ps(b.add(kk * NR)), _mm512_loadu_ps(b.add(kk * NR + 16))) };
        for (r, acc) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(unsafe { *a.add(kk * MR + r) });
            acc[0] = _mm512_fmadd_ps(av, b0, acc[0]);
            acc[1] = _mm512_fmadd_ps(av, b1, acc[1]);
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        // SAFETY: as above.
        unsafe {
            _mm512_storeu_ps(c.add(r * ldc), acc[0]);
            _mm512_storeu_ps(c.add(r * ldc + 16), acc[1]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel_avx2(kc: usize, a: *const f32, b: *const f32, c: *mut f32, ldc: usize, accumulate: bool) {
    use std::arch::x86_64::*;
    const MR: usize = 6;
    const NR: usize = 16;
    let mut acc = [[_mm256_setzero_ps(); 2]; MR];
    if accumulate {
        for (r, acc) in acc.iter_mut().enumerate() {
            // SAFETY: the caller's tile is MR rows of NR values at stride ldc.
            unsafe { *acc = [_mm256_loadu_ps(c.add(r * ldc)), _mm256_loadu_ps(c.add(r * ldc + 8))] };
        }
    }
    for kk in 0..kc {
        // SAFETY: kk < kc, panels hold kc * NR and kc * MR values.
        let (b0, b1) = unsafe { (_mm256_loadu_ps(b.add(kk * NR)), _mm256_loadu_ps(b.add(kk * NR + 8))) };
        for (r, acc) in acc.iter_mut().enumerate() {
            let av = _mm256_set1_ps(unsafe { *a.add(kk * MR + r) });
            acc[0] = _mm256_fmadd_ps(av, b0, acc[0]);
            acc[1] = _mm256_fmadd_ps(av, b1, acc[1]);
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        // SAFETY: as above.
        unsafe {
            _mm256_storeu_ps(c.add(r * ldc), acc[0]);
            _mm256_storeu_ps(c.add(r * ldc + 8), acc[1]);
        }
    }
}

/// The same tile in plain Rust (any CPU; the tests run it everywhere).
unsafe fn kernel_portable((mr, nr): (usize, usize), kc: usize, a: *const f32, b: *const f32, c: *mut f32, ldc: usize, accumulate: bool) {
    let mut tile = [0.0f32; MAX_TILE];
    if accumulate {
        for r in 0..mr {
            // SAFETY: the caller's tile is mr rows of nr values at stride ldc.
            tile[r * nr..(r + 1) * nr].copy_from_slice(unsafe { std::slice::from_raw_parts(c.add(r * ldc), nr) });
        }
    }
    for kk in 0..kc {
        // SAFETY: kk < kc, panels hold kc * nr and kc * mr values.
        let (ak, bk) = unsafe { (std::slice::from_raw_parts(a.add(kk * mr), mr), std::slice::from_raw_parts(b.add(kk * nr), nr)) };
        for (r, &av) in ak.iter().enumerate() {
            for (t, &bv) in tile[r * nr..(r + 1) * nr].iter_mut().zip(bk) {
                *t += av * bv;
            }
        }
    }
    for r in 0..mr {
        // SAFETY: as above.
        unsafe { std::slice::from_raw_parts_mut(c.add(r * ldc), nr) }.copy_from_slice(&tile[r * nr..(r + 1) * nr]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SIMD tile and the portable one agree to rounding (k past one
    /// depth block, accumulation included).
    #[test]
    fn simd_and_portable_tiles_agree() {
        let isa = isa();
        let (mr, nr) = isa.tile();
        let k = 37;
        let a: Vec<f32> = (0..k * mr).map(|i| (i % 13) as f32 * 0.25 - 1.5).collect();
        let b: Vec<f32> = (0..k * nr).map(|i| (i % 7) as f32 * 0.5 - 1.0).collect();
        let (mut t1, mut t2) = (vec![0.5f32; mr * nr], vec![0.5f32; mr * nr]);
        unsafe {
            kernel(isa, k, a.as_ptr(), b.as_ptr(), t1.as_mut_ptr(), nr, true);
            kernel_portable((mr, nr), k, a.as_ptr(), b.as_ptr(), t2.as_mut_ptr(), nr, true);
        }
        for (x, y) in t1.iter().zip(&t2) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    /// Against a float64 triple loop, on shapes with ragged panels in both
    /// directions, depths of several [`KC`] blocks, a strided B and every
    /// epilogue part; for this CPU's kernel and the portable one.
    #[test]
    fn packed_gemm_matches_float64_reference() {
        for isa in [isa(), Isa::Portable] {
            for &(m, k, n) in &[(1, 1, 1), (12, 8, 32), (13, 27, 45), (64, 144, 100), (5, 300, 7), (19, 600, 50)] {
                let a: Vec<f32> = (0..m * k).map(|i| ((i * 37 % 19) as f32 - 9.0) / 7.0).collect();
                let rsb = n + 3;
                let b: Vec<f32> = (0..k * rsb).map(|i| ((i * 11 % 23) as f32 - 11.0) / 5.0).collect();
                let bias: Vec<f32> = (0..m).map(|i| i as f32 * 0.5 - 1.0).collect();
                let res: Vec<f32> = (0..m * n).map(|i| (i % 5) as f32 - 2.0).collect();
                let packed = PackedA::for_isa(&a, m, k, isa);
                let mut bp = Vec::new();
                unsafe { pack_b(&packed, b.as_ptr(), rsb, k, n, &mut bp) };
                let mut c = vec![f32::NAN; m * n];
                let epi = Epilogue { bias: Some(&bias), residual: Some(res.as_ptr()), activation: Activation::Relu };
                unsafe { gemm_packed(&packed, &bp, n, c.as_mut_ptr(), n, epi) };
                for i in 0..m {
                    for j in 0..n {
                        let dot: f64 = (0..k).map(|p| a[i * k + p] as f64 * b[p * rsb + j] as f64).sum();
                        let want = (dot + bias[i] as f64 + res[i * n + j] as f64).max(0.0);
                        let got = c[i * n + j] as f64;
                        assert!((got - want).abs() <= 1e-4 * (1.0 + want.abs()), "{isa:?} {m}x{k}x{n} at ({i},{j}): {got} vs {want}");
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    /// Single-threaded GFLOP/s of the packed kernel (B packing included) and
    /// of matrixmultiply on YOLOv8n's layer shapes (M x K x N of one im2col
    /// task), best of 20 runs each, alternated (the best run is the one
    /// least disturbed on a shared machine). A measurement, not a check:
    /// `cargo test --workspace --release --lib -- cpu::gemm::timing --ignored --nocapture`.
    #[test]
    #[ignore]
    fn packed_against_matrixmultiply() {
        for &(m, k, n) in &[(16, 27, 2048), (32, 144, 2048), (16, 144, 2048), (64, 576, 1024), (64, 576, 2048), (128, 1152, 400), (256, 2304, 100), (64, 64, 1024), (80, 720, 1024)] {
            let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
            let mut c = vec![0.0f32; m * n];
            let packed = PackedA::new(&a, m, k);
            let mut bp = Vec::new();
            let flop = 2.0 * (m * k * n) as f64;
            let epi = Epilogue { bias: None, residual: None, activation: Activation::None };
            let (mut ours, mut theirs) = (f64::INFINITY, f64::INFINITY);
            for _ in 0..20 {
                let t = std::time::Instant::now();
                unsafe {
                    pack_b(&packed, b.as_ptr(), n, k, n, &mut bp);
                    gemm_packed(&packed, &bp, n, c.as_mut_ptr(), n, epi);
                }
                ours = ours.min(t.elapsed().as_secs_f64());
                let t = std::time::Instant::now();
                unsafe {
                    matrixmultiply::sgemm(m, k, n, 1.0, a.as_ptr(), k as isize, 1, b.as_ptr(), n as isize, 1, 0.0, c.as_mut_ptr(), n as isize, 1);
                }
                theirs = theirs.min(t.elapsed().as_secs_f64());
            }
            eprintln!("{m:>4} x {k:>5} x {n:>5}: packed {} {:6.1} GFLOP/s; matrixmultiply {:6.1} GFLOP/s", isa().name(), flop / ours / 1e9, flop / theirs / 1e9);
        }
    }
}
