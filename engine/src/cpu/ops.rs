//! CPU reference kernels over NCHW f32 slices. Each function mirrors one
//! WGSL kernel in `shaders/`; the GPU tests compare against these.

use rayon::prelude::*;

use crate::graph::{Activation, BinaryOp, Conv2d, ImageSize, LetterboxPlacement, Shape};
use crate::cpu::gemm::{gemm_packed_panels, pack_b, Epilogue, PackedA};
use crate::kernel::{choose_cpu, ConvKernel};

/// Output pixels per im2col + GEMM task: the column block (K x chunk
/// floats) stays around 256 KiB so it lives in L2, and never under 192
/// columns so the GEMM's packing is amortised. Thin layers (small K, as in
/// re-id networks) get wide chunks: a call per 192 columns would be all
/// overhead there.
fn conv_chunk(k: usize) -> usize {
    (65536 / k.max(1)).clamp(192, 4096) / 16 * 16
}

pub fn pad(x: &[f32], s: Shape, (top, left, bottom, right): (usize, usize, usize, usize), value: f32, out: &mut [f32]) {
    let (oh, ow) = (s.h + top + bottom, s.w + left + right);
    out.par_chunks_mut(oh * ow).enumerate().for_each(|(plane, o)| {
        o.fill(value);
        let src = &x[plane * s.hw()..(plane + 1) * s.hw()];
        for y in 0..s.h {
            o[(y + top) * ow + left..(y + top) * ow + left + s.w].copy_from_slice(&src[y * s.w..(y + 1) * s.w]);
        }
    });
}

/// A convolution ready to run: its kernel and, for the packed kernels, the
/// weights of every group packed once.
#[derive(Clone, Debug)]
pub struct ConvPlan {
    pub kernel: ConvKernel,
    packed: Vec<PackedA>,
}

impl ConvPlan {
    pub fn new(c: &Conv2d, s: Shape) -> Self {
        Self::with_kernel(c, s, choose_cpu(c, s))
    }

    /// The plan of `kernel` whatever [`choose_cpu`] would pick (the tests
    /// run the packed kernels on any CPU, and on the portable tile where
    /// there is no SIMD one).
    pub fn with_kernel(c: &Conv2d, s: Shape, kernel: ConvKernel) -> Self {
        let packed = if matches!(kernel, ConvKernel::PointwisePacked | ConvKernel::Im2colPacked) {
            let (g, ocpg) = (c.groups, c.out_channels / c.groups);
            let k = s.c / g * c.kernel.0 * c.kernel.1;
            (0..g).map(|gi| PackedA::new(&c.weight[gi * ocpg * k..(gi + 1) * ocpg * k], ocpg, k)).collect()
        } else {
            Vec::new()
        };
        Self { kernel, packed }
    }
}

/// 2-D convolution with fused bias and activation, the kernel chosen from its shape.
pub fn conv2d(x: &[f32], s: Shape, c: &Conv2d, os: Shape, out: &mut [f32]) {
    conv2d_with(&ConvPlan::new(c, s), x, s, c, None, os, out);
}

/// `act(conv(x) + bias + residual)`: the convolution with a residual add
/// fused before its activation.
pub fn conv2d_residual(x: &[f32], s: Shape, c: &Conv2d, residual: &[f32], os: Shape, out: &mut [f32]) {
    conv2d_with(&ConvPlan::new(c, s), x, s, c, Some(residual), os, out);
}

/// The convolution on its planned kernel; bias, residual and activation are
/// applied in one epilogue while the output block is still in cache.
pub fn conv2d_with(plan: &ConvPlan, x: &[f32], s: Shape, c: &Conv2d, residual: Option<&[f32]>, os: Shape, out: &mut [f32]) {
    match plan.kernel {
        ConvKernel::Depthwise => depthwise(x, s, c, residual, os, out),
        _ => conv_gemm(plan, x, s, c, residual, os, out),
    }
}

thread_local! {
    /// Per-thread scratch (an im2col block, a packed right-hand block),
    /// grown to the largest layer once and reused by every later call.
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> = const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// Convolution as GEMM per (batch, group, block of output pixels): the
/// weights `[oc, k]` times the block's columns (the input planes as they lie
/// for a pointwise conv, else an im2col block).
fn conv_gemm(plan: &ConvPlan, x: &[f32], s: Shape, c: &Conv2d, residual: Option<&[f32]>, os: Shape, out: &mut [f32]) {
    let g = c.groups;
    let icpg = s.c / g;
    let ocpg = c.out_channels / g;
    let (kh, kw) = c.kernel;
    let k = icpg * kh * kw;
    let ohw = os.hw();
    let pointwise = matches!(plan.kernel, ConvKernel::PointwiseGemm | ConvKernel::FullyConnected | ConvKernel::PointwisePacked);
    // Tasks: (batch, group, pixel chunk, block of output-channel panels).
    // Each writes a disjoint block of one group's output; the raw pointer
    // makes that expressible. A layer with fewer pixel chunks than twice the
    // threads (the deep 20x20 layers) is also split by its output channels,
    // or one core would do it alone.
    let chunk_len = conv_chunk(k);
    let chunks = ohw.div_ceil(chunk_len);
    let pixel_tasks = s.n * g * chunks;
    let want = 2 * rayon::current_num_threads();
    let panels = plan.packed.first().map_or(1, PackedA::panels);
    let m_split = if pixel_tasks < want { want.div_ceil(pixel_tasks).min(panels) } else { 1 };
    let panels_per = panels.div_ceil(m_split);
    let out_ptr = SendPtr(out.as_mut_ptr());
    (0..pixel_tasks * m_split).into_par_iter().for_each(|task| {
        let (task, ms) = (task / m_split, task % m_split);
        let (ng, chunk) = (task / chunks, task % chunks);
        let (n, gi) = (ng / g, ng % g);
        let p0 = chunk * chunk_len;
        let cols = chunk_len.min(ohw - p0);
        let x_g = &x[(n * s.c + gi * icpg) * s.hw()..(n * s.c + (gi + 1) * icpg) * s.hw()];
        let o = out_ptr.get().wrapping_add((n * os.c + gi * ocpg) * ohw + p0);
        let at = (n * os.c + gi * ocpg) * ohw + p0;
        let bias = c.bias.as_ref().map(|b| &b[gi * ocpg..(gi + 1) * ocpg]);
        SCRATCH.with_borrow_mut(|(col, packed_b)| {
            let (b_ptr, rsb) = if pointwise {
                (x_g[p0..].as_ptr(), s.hw())
            } else {
                col.resize(k * cols, 0.0);
                im2col(x_g, s, c, os, p0, cols, col);
                (col.as_ptr(), cols)
            };
            if let Some(a) = plan.packed.get(gi) {
                let epi = Epilogue { bias, residual: residual.map(|r| r[at..].as_ptr()), activation: c.activation };
                let mine = (ms * panels_per).min(panels)..((ms + 1) * panels_per).min(panels);
                // SAFETY: B is k rows of `cols` values at stride rsb inside x_g
                // or col; this task's output block (its panels' rows of its
                // group, columns p0..p0+cols of batch n) is disjoint from
                // every other task's.
                unsafe {
                    pack_b(a, b_ptr, rsb, k, cols, packed_b);
                    gemm_packed_panels(a, mine, packed_b, cols, o, ohw, epi);
                }
                return;
            }
            let w = &c.weight[gi * ocpg * k..(gi + 1) * ocpg * k];
            // SAFETY: as above, this task's own block.
            unsafe {
                matrixmultiply::sgemm(ocpg, k, cols, 1.0, w.as_ptr(), k as isize, 1, b_ptr, rsb as isize, 1, 0.0, o, ohw as isize, 1);
            }
            for oc in 0..ocpg {
                // SAFETY: as above, this task's own block.
                let row = unsafe { std::slice::from_raw_parts_mut(o.wrapping_add(oc * ohw), cols) };
                let r_at = at + oc * ohw;
                epilogue(row, bias.map_or(0.0, |b| b[oc]), residual.map(|r| &r[r_at..r_at + cols]), c.activation);
            }
        });
    });
}

/// `v = act(v + bias + r)` over one output row segment (the activation at
/// the SIMD width: [`crate::cpu::simd::activate`]).
#[inline]
fn epilogue(row: &mut [f32], bias: f32, residual: Option<&[f32]>, act: Activation) {
    match residual {
        Some(r) => {
            for (v, r) in row.iter_mut().zip(r) {
                *v = *v + bias + r;
            }
        }
        None if bias != 0.0 => {
            for v in row.iter_mut() {
                *v += bias;
            }
        }
        None => {}
    }
    crate::cpu::simd::activate(row, act);
}

#[derive(Clone, Copy)]
struct SendPtr(*mut f32);
unsafe impl Send for SendPtr {}
unsafe impl Sync for SendPtr {}
impl SendPtr {
    fn get(self) -> *mut f32 {
        self.0
    }
}

/// Columns `p0..p0+cols` of the im2col matrix of one group: row
/// `(ic*kh + ky)*kw + kx`, column `p - p0`. Walks the chunk as runs of one
/// output row so that bounds are decided per run, not per element, and
/// stride-1 runs are plain copies.
fn im2col(x_g: &[f32], s: Shape, c: &Conv2d, os: Shape, p0: usize, cols: usize, col: &mut [f32]) {
    let (kh, kw) = c.kernel;
    let (pt, pl, _, _) = c.padding;
    let (sh, sw) = c.stride;
    let icpg = x_g.len() / s.hw();
    for ic in 0..icpg {
        let plane = &x_g[ic * s.hw()..(ic + 1) * s.hw()];
        for ky in 0..kh {
            for kx in 0..kw {
                let row = &mut col[((ic * kh + ky) * kw + kx) * cols..][..cols];
                let mut j = 0;
                while j < cols {
                    let p = p0 + j;
                    let (oy, ox0) = (p / os.w, p % os.w);
                    let run = (os.w - ox0).min(cols - j);
                    let seg = &mut row[j..j + run];
                    j += run;
                    let iy = (oy * sh + ky * c.dilation.0) as isize - pt as isize;
                    if iy < 0 || iy as usize >= s.h {
                        seg.fill(0.0);
                        continue;
                    }
                    let src = &plane[iy as usize * s.w..(iy as usize + 1) * s.w];
                    // Output columns ox whose input column ix = ox*sw + off lies in [0, w).
                    let off = (kx * c.dilation.1) as isize - pl as isize;
                    let first_valid = if off >= 0 { 0 } else { ((-off) as usize).div_ceil(sw) };
                    let end_valid = if (s.w as isize) <= off { 0 } else { ((s.w as isize - off) as usize).div_ceil(sw) };
                    let lo = first_valid.saturating_sub(ox0).min(run);
                    let hi = end_valid.saturating_sub(ox0).clamp(lo, run);
                    seg[..lo].fill(0.0);
                    seg[hi..].fill(0.0);
                    let ix0 = ((ox0 + lo) * sw) as isize + off;
                    if sw == 1 {
                        seg[lo..hi].copy_from_slice(&src[ix0 as usize..ix0 as usize + (hi - lo)]);
                    } else {
                        for (k, v) in seg[lo..hi].iter_mut().enumerate() {
                            *v = src[ix0 as usize + k * sw];
                        }
                    }
                }
            }
        }
    }
}

fn depthwise(x: &[f32], s: Shape, c: &Conv2d, residual: Option<&[f32]>, os: Shape, out: &mut [f32]) {
    let (kh, kw) = c.kernel;
    let (pt, pl, _, _) = c.padding;
    let (sh, sw) = c.stride;
    let (dh, dw) = c.dilation;
    out.par_chunks_mut(os.hw()).enumerate().for_each(|(plane, o)| {
        let ch = plane % s.c;
        let src = &x[plane * s.hw()..(plane + 1) * s.hw()];
        let w = &c.weight[ch * kh * kw..(ch + 1) * kh * kw];
        let bias = c.bias.as_ref().map_or(0.0, |b| b[ch]);
        // Output columns whose every tap is inside the row: no checks there.
        let ox_lo = pl.div_ceil(sw).min(os.w);
        let ox_hi = if s.w + pl > (kw - 1) * dw { ((s.w + pl - (kw - 1) * dw - 1) / sw + 1).clamp(ox_lo, os.w) } else { ox_lo };
        for oy in 0..os.h {
            let row = &mut o[oy * os.w..(oy + 1) * os.w];
            row.fill(bias);
            for ky in 0..kh {
                let iy = (oy * sh + ky * dh) as isize - pt as isize;
                if iy < 0 || iy as usize >= s.h {
                    continue;
                }
                let srow = &src[iy as usize * s.w..(iy as usize + 1) * s.w];
                for kx in 0..kw {
                    let wv = w[ky * kw + kx];
                    let off = (kx * dw) as isize - pl as isize;
                    for ox in (0..ox_lo).chain(ox_hi..os.w) {
                        let ix = (ox * sw) as isize + off;
                        if ix >= 0 && (ix as usize) < s.w {
                            row[ox] += wv * srow[ix as usize];
                        }
                    }
                    let base = (ox_lo * sw) as isize + off;
                    if sw == 1 {
                        let seg = &srow[base as usize..base as usize + (ox_hi - ox_lo)];
                        for (r, v) in row[ox_lo..ox_hi].iter_mut().zip(seg) {
                            *r += wv * v;
                        }
                    } else {
                        for (k, r) in row[ox_lo..ox_hi].iter_mut().enumerate() {
                            *r += wv * srow[base as usize + k * sw];
                        }
                    }
                }
            }
            let at = plane * os.hw() + oy * os.w;
            epilogue(row, 0.0, residual.map(|r| &r[at..at + os.w]), c.activation);
        }
    });
}

pub fn maxpool(x: &[f32], s: Shape, kernel: (usize, usize), stride: (usize, usize), padding: (usize, usize), os: Shape, out: &mut [f32]) {
    out.par_chunks_mut(os.hw()).enumerate().for_each(|(plane, o)| {
        let src = &x[plane * s.hw()..(plane + 1) * s.hw()];
        for oy in 0..os.h {
            for ox in 0..os.w {
                let mut m = f32::NEG_INFINITY;
                for ky in 0..kernel.0 {
                    let iy = (oy * stride.0 + ky) as isize - padding.0 as isize;
                    if iy < 0 || iy as usize >= s.h {
                        continue;
                    }
                    for kx in 0..kernel.1 {
                        let ix = (ox * stride.1 + kx) as isize - padding.1 as isize;
                        if ix >= 0 && (ix as usize) < s.w {
                            m = m.max(src[iy as usize * s.w + ix as usize]);
                        }
                    }
                }
                o[oy * os.w + ox] = m;
            }
        }
    });
}

pub fn upsample(x: &[f32], s: Shape, scale_h: usize, scale_w: usize, os: Shape, out: &mut [f32]) {
    out.par_chunks_mut(os.hw()).enumerate().for_each(|(plane, o)| {
        let src = &x[plane * s.hw()..(plane + 1) * s.hw()];
        for oy in 0..os.h {
            for ox in 0..os.w {
                o[oy * os.w + ox] = src[(oy / scale_h) * s.w + ox / scale_w];
            }
        }
    });
}

/// Copies `count` channels from `x` (starting at `src_c0`) into `out` (at `dst_c0`).
pub fn copy_channels(x: &[f32], s: Shape, src_c0: usize, os: Shape, dst_c0: usize, count: usize, out: &mut [f32]) {
    let hw = s.hw();
    for n in 0..s.n {
        let src = &x[(n * s.c + src_c0) * hw..(n * s.c + src_c0 + count) * hw];
        out[(n * os.c + dst_c0) * hw..(n * os.c + dst_c0 + count) * hw].copy_from_slice(src);
    }
}

/// ShuffleNet shuffle: output channel `i*groups + j` is input channel `j*(c/groups) + i`.
pub fn channel_shuffle(x: &[f32], s: Shape, groups: usize, out: &mut [f32]) {
    let per = s.c / groups;
    let hw = s.hw();
    for n in 0..s.n {
        for co in 0..s.c {
            let ci = (co % groups) * per + co / groups;
            out[(n * s.c + co) * hw..(n * s.c + co + 1) * hw].copy_from_slice(&x[(n * s.c + ci) * hw..(n * s.c + ci + 1) * hw]);
        }
    }
}

/// Batch normalisation as its per-channel affine map (the reference the
/// rewrite pass's folding is tested against).
pub fn batch_norm(x: &[f32], s: Shape, bn: &crate::graph::BatchNorm, out: &mut [f32]) {
    let (scale, shift) = bn.scale_shift();
    let hw = s.hw().max(1);
    out.par_chunks_mut(hw).zip(x.par_chunks(hw)).enumerate().for_each(|(plane, (o, x))| {
        let c = plane % s.c;
        for (o, x) in o.iter_mut().zip(x) {
            *o = x * scale[c] + shift[c];
        }
    });
}

/// `x * g + y`, `g` one value per (n, c) plane (mirrors scale_add.wgsl).
pub fn scale_add(x: &[f32], g: &[f32], y: &[f32], s: Shape, out: &mut [f32]) {
    let hw = s.hw().max(1);
    out.par_chunks_mut(hw).zip(x.par_chunks(hw).zip(y.par_chunks(hw))).enumerate().for_each(|(plane, (o, (x, y)))| {
        let gv = g[plane];
        for ((o, x), y) in o.iter_mut().zip(x).zip(y) {
            *o = x * gv + y;
        }
    });
}

/// `a op b` with numpy broadcasting over the 4-D shapes.
pub fn binary(op: BinaryOp, a: &[f32], sa: Shape, b: &[f32], sb: Shape, os: Shape, out: &mut [f32]) {
    if sa == os && sb == os {
        out.par_iter_mut().zip(a.par_iter().zip(b)).for_each(|(o, (a, b))| *o = op.apply(*a, *b));
        return;
    }
    // A per-channel operand (squeeze-excitation gates, `[N, C, H, W] * [N, C, 1, 1]`):
    // one scalar per plane.
    if sa == os && sb.h == 1 && sb.w == 1 && sb.c == os.c && (sb.n == os.n || sb.n == 1) {
        out.par_chunks_mut(os.hw()).zip(a.par_chunks(os.hw())).enumerate().for_each(|(plane, (o, x))| {
            let s = b[if sb.n == 1 { plane % os.c } else { plane }];
            for (o, x) in o.iter_mut().zip(x) {
                *o = op.apply(*x, s);
            }
        });
        return;
    }
    // Strides with 0 on broadcast axes.
    let strides = |s: Shape| {
        let st = [s.c * s.h * s.w, s.h * s.w, s.w, 1];
        let d = [s.n, s.c, s.h, s.w];
        let od = [os.n, os.c, os.h, os.w];
        let mut r = [0usize; 4];
        for i in 0..4 {
            r[i] = if d[i] == od[i] { st[i] } else { 0 };
        }
        r
    };
    let (ta, tb) = (strides(sa), strides(sb));
    out.par_chunks_mut(os.w).enumerate().for_each(|(row, o)| {
        let (n, c, h) = (row / (os.c * os.h), (row / os.h) % os.c, row % os.h);
        let ra = n * ta[0] + c * ta[1] + h * ta[2];
        let rb = n * tb[0] + c * tb[1] + h * tb[2];
        for (x, v) in o.iter_mut().enumerate() {
            *v = op.apply(a[ra + x * ta[3]], b[rb + x * tb[3]]);
        }
    });
}

#[allow(clippy::too_many_arguments)]
pub fn avgpool(x: &[f32], s: Shape, kernel: (usize, usize), stride: (usize, usize), padding: (usize, usize), count_include_pad: bool, os: Shape, out: &mut [f32]) {
    out.par_chunks_mut(os.hw()).enumerate().for_each(|(plane, o)| {
        let src = &x[plane * s.hw()..(plane + 1) * s.hw()];
        for oy in 0..os.h {
            for ox in 0..os.w {
                let (mut sum, mut count) = (0.0f32, 0usize);
                for ky in 0..kernel.0 {
                    let iy = (oy * stride.0 + ky) as isize - padding.0 as isize;
                    for kx in 0..kernel.1 {
                        let ix = (ox * stride.1 + kx) as isize - padding.1 as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < s.h && (ix as usize) < s.w {
                            sum += src[iy as usize * s.w + ix as usize];
                            count += 1;
                        }
                    }
                }
                let div = if count_include_pad { kernel.0 * kernel.1 } else { count.max(1) };
                o[oy * os.w + ox] = sum / div as f32;
            }
        }
    });
}

pub fn global_avgpool(x: &[f32], s: Shape, out: &mut [f32]) {
    out.par_iter_mut().enumerate().for_each(|(plane, o)| {
        *o = x[plane * s.hw()..(plane + 1) * s.hw()].iter().sum::<f32>() / s.hw() as f32;
    });
}

/// Row-major transpose: output axis i is input axis `perm[i]` of `dims`.
pub fn permute(x: &[f32], dims: &[usize], perm: &[usize], out: &mut [f32]) {
    let rank = dims.len();
    let mut in_strides = vec![1usize; rank];
    for i in (0..rank.saturating_sub(1)).rev() {
        in_strides[i] = in_strides[i + 1] * dims[i + 1];
    }
    let out_dims: Vec<usize> = perm.iter().map(|&p| dims[p]).collect();
    let strides: Vec<usize> = perm.iter().map(|&p| in_strides[p]).collect();
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let (mut rem, mut src) = (i, 0);
        for ax in (0..rank).rev() {
            src += (rem % out_dims[ax]) * strides[ax];
            rem /= out_dims[ax];
        }
        *o = x[src];
    });
}

pub fn activation(x: &[f32], act: Activation, out: &mut [f32]) {
    const CHUNK: usize = 16384;
    out.par_chunks_mut(CHUNK).zip(x.par_chunks(CHUNK)).for_each(|(o, x)| crate::cpu::simd::activate_into(x, act, o));
}

pub fn softmax_channels(x: &[f32], s: Shape, out: &mut [f32]) {
    let hw = s.hw();
    for n in 0..s.n {
        let base = n * s.c * hw;
        for p in 0..hw {
            let m = (0..s.c).map(|c| x[base + c * hw + p]).fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0;
            for c in 0..s.c {
                let e = (x[base + c * hw + p] - m).exp();
                out[base + c * hw + p] = e;
                sum += e;
            }
            for c in 0..s.c {
                out[base + c * hw + p] /= sum;
            }
        }
    }
}

/// Letterbox: resize with Pillow's antialiased bilinear filter (a triangle
/// filter whose support widens with the downscale factor, separable, the
/// horizontal pass rounded to 8 bits as Pillow's is), placed with padding
/// `pad_value`, scaled to [0, 1], planar RGB. Pillow's filter is what the
/// reference pipelines used, and unlike a two-tap bilinear it does not alias
/// when a camera frame is shrunk by 2-4x.
pub fn letterbox(rgba: &[u8], images: &[ImageSize], size: usize, pad_value: f32, stretch: bool, out: &mut [f32]) {
    let mut offset = 0;
    for (i, img) in images.iter().enumerate() {
        let px = &rgba[offset * 4..(offset + img.width * img.height) * 4];
        offset += img.width * img.height;
        let place = LetterboxPlacement::for_mode(*img, size, stretch);
        let o = &mut out[i * 3 * size * size..(i + 1) * 3 * size * size];
        let (r, rest) = o.split_at_mut(size * size);
        let (g, b) = rest.split_at_mut(size * size);
        // Column taps are shared by every row; row taps by every column.
        let cols: Vec<(usize, Vec<f32>)> = (0..place.new_width).map(|u| resample_taps(u, img.width, place.new_width)).collect();
        r.par_chunks_mut(size).zip(g.par_chunks_mut(size)).zip(b.par_chunks_mut(size)).enumerate().for_each(|(y, ((r, g), b))| {
            let inside_y = y >= place.pad_y && y < place.pad_y + place.new_height;
            let ty = inside_y.then(|| resample_taps(y - place.pad_y, img.height, place.new_height));
            for x in 0..size {
                let [vr, vg, vb] = match (&ty, x.checked_sub(place.pad_x).and_then(|u| cols.get(u))) {
                    (Some(ty), Some(tx)) => resample_rgb(px, img.width, tx, ty),
                    _ => [pad_value; 3],
                };
                (r[x], g[x], b[x]) = (vr, vg, vb);
            }
        });
    }
}

/// One output pixel (0..1 RGB) of RGBA8 `px` (rows of `width`) from its
/// taps: separable, the horizontal pass rounded to 8 bits as Pillow does.
fn resample_rgb(px: &[u8], width: usize, (x0, wx): &(usize, Vec<f32>), (y0, wy): &(usize, Vec<f32>)) -> [f32; 3] {
    let mut acc = [0.0f32; 3];
    for (j, wyj) in wy.iter().enumerate() {
        let row = &px[(y0 + j) * width * 4..];
        let mut h = [0.0f32; 3];
        for (k, wxk) in wx.iter().enumerate() {
            for ch in 0..3 {
                h[ch] += wxk * row[(x0 + k) * 4 + ch] as f32;
            }
        }
        for ch in 0..3 {
            acc[ch] += wyj * (h[ch] + 0.5).floor().clamp(0.0, 255.0);
        }
    }
    acc.map(|a| (a + 0.5).floor().clamp(0.0, 255.0) / 255.0)
}

/// Pillow's bilinear taps for output coordinate `d` of a resize `src -> dst`:
/// the first source index and the normalised weights.
pub fn resample_taps(d: usize, src: usize, dst: usize) -> (usize, Vec<f32>) {
    region_taps(d, src, 0.0, src as f32, dst)
}

/// Taps for resizing the source region `[start, start + extent)` of a line
/// of `src` pixels to `dst` pixels (Pillow's `resize(box=...)`).
pub fn region_taps(d: usize, src: usize, start: f32, extent: f32, dst: usize) -> (usize, Vec<f32>) {
    let scale = extent / dst as f32;
    let fscale = scale.max(1.0);
    let center = start + (d as f32 + 0.5) * scale;
    let lo = ((center - fscale + 0.5).floor().max(0.0) as usize).min(src - 1);
    let hi = ((center + fscale + 0.5).floor() as usize).clamp(lo + 1, src);
    let mut w: Vec<f32> = (lo..hi).map(|i| (1.0 - ((i as f32 - center + 0.5) / fscale).abs()).max(0.0)).collect();
    let sum: f32 = w.iter().sum();
    if sum > 0.0 {
        for v in &mut w {
            *v /= sum;
        }
    }
    (lo, w)
}

/// Person crops: each valid box of `boxes` (rows of 8: image, x1, y1, x2,
/// y2, valid, -, -) resized with Pillow's bilinear filter to out_h x out_w
/// and normalised per channel.
#[allow(clippy::too_many_arguments)]
pub fn crop_resize(rgba: &[u8], images: &[ImageSize], boxes: &[f32], out_h: usize, out_w: usize, mean: [f32; 3], std: [f32; 3], out: &mut [f32]) {
    let mut offsets = Vec::with_capacity(images.len());
    let mut off = 0;
    for img in images {
        offsets.push(off);
        off += img.width * img.height;
    }
    let plane = out_h * out_w;
    out.par_chunks_mut(3 * plane).enumerate().for_each(|(n, o)| {
        let b = &boxes[n * 8..n * 8 + 8];
        let img_i = b[0] as usize;
        if b[5] == 0.0 || img_i >= images.len() {
            o.fill(0.0);
            return;
        }
        let img = images[img_i];
        let px = &rgba[offsets[img_i] * 4..(offsets[img_i] + img.width * img.height) * 4];
        // Taps depend on the column alone (or the row alone): compute each once.
        let cols: Vec<(usize, Vec<f32>)> = (0..out_w).map(|x| region_taps(x, img.width, b[1], b[3] - b[1], out_w)).collect();
        for y in 0..out_h {
            let ty = region_taps(y, img.height, b[2], b[4] - b[2], out_h);
            for (x, tx) in cols.iter().enumerate() {
                let rgb = resample_rgb(px, img.width, tx, &ty);
                for ch in 0..3 {
                    o[ch * plane + y * out_w + x] = (rgb[ch] - mean[ch]) / std[ch];
                }
            }
        }
    });
}

/// YOLOv8 Detect decode (DFL softmax expectation over the projection `dfl`,
/// dist2bbox, class sigmoid); anchors in parallel.
#[allow(clippy::too_many_arguments)]
pub fn yolov8_decode(levels: &[(&[f32], Shape)], strides: &[usize], reg_max: usize, nc: usize, dfl: &[f32], os: Shape, out: &mut [f32]) {
    let anchors = os.w;
    let rows = 4 + nc;
    // Anchor-major scratch (one contiguous row of `rows` values per anchor)
    // so parallel tasks write disjoint slices; transposed into NC(A) after.
    let mut scratch = vec![0.0f32; os.n * anchors * rows];
    scratch.par_chunks_mut(rows).enumerate().for_each(|(na, dst)| {
        let (n, mut a) = (na / anchors, na % anchors);
        let mut level = 0;
        while a >= levels[level].1.hw() {
            a -= levels[level].1.hw();
            level += 1;
        }
        let (x, s) = levels[level];
        let hw = s.hw();
        let base = n * s.c * hw + a;
        let mut dist = [0.0f32; 4];
        for (side, d) in dist.iter_mut().enumerate() {
            let bin = |b: usize| x[base + (side * reg_max + b) * hw];
            let m = (0..reg_max).map(bin).fold(f32::NEG_INFINITY, f32::max);
            let (mut sum, mut expect) = (0.0f32, 0.0f32);
            for (b, w) in dfl.iter().enumerate().take(reg_max) {
                let e = (bin(b) - m).exp();
                sum += e;
                expect += e * w;
            }
            *d = expect / sum;
        }
        let (ax, ay) = ((a % s.w) as f32 + 0.5, (a / s.w) as f32 + 0.5);
        let (x1, y1, x2, y2) = (ax - dist[0], ay - dist[1], ax + dist[2], ay + dist[3]);
        let st = strides[level] as f32;
        dst[0] = (x1 + x2) * 0.5 * st;
        dst[1] = (y1 + y2) * 0.5 * st;
        dst[2] = (x2 - x1) * st;
        dst[3] = (y2 - y1) * st;
        for k in 0..nc {
            dst[4 + k] = Activation::Sigmoid.apply(x[base + (4 * reg_max + k) * hw]);
        }
    });
    out.par_chunks_mut(anchors).enumerate().for_each(|(nr, row)| {
        let (n, r) = (nr / rows, nr % rows);
        for (a, v) in row.iter_mut().enumerate() {
            *v = scratch[(n * anchors + a) * rows + r];
        }
    });
}

/// Row-major `C = A (m x k) * B (k x n)`, column blocks in parallel.
pub fn sgemm_parallel(a: &[f32], b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize) {
    const BLOCK: usize = 256;
    let c_ptr = SendPtr(c.as_mut_ptr());
    (0..n.div_ceil(BLOCK)).into_par_iter().for_each(|blk| {
        let j0 = blk * BLOCK;
        let cols = BLOCK.min(n - j0);
        // SAFETY: each task writes the disjoint column block j0..j0+cols of C.
        unsafe {
            matrixmultiply::sgemm(m, k, cols, 1.0, a.as_ptr(), k as isize, 1, b.as_ptr().add(j0), n as isize, 1, 0.0, c_ptr.get().add(j0), n as isize, 1);
        }
    });
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    /// `conv (+ residual)` with SiLU in float64, straight from the definition.
    fn reference(x: &[f32], s: Shape, c: &Conv2d, os: Shape, res: Option<&[f32]>) -> Vec<f64> {
        let (kh, kw) = c.kernel;
        let (pt, pl, _, _) = c.padding;
        let (icpg, ocpg) = (s.c / c.groups, c.out_channels / c.groups);
        let mut out = vec![0.0f64; os.numel()];
        for (at, o) in out.iter_mut().enumerate() {
            let (n, oc, oy, ox) = (at / (os.c * os.hw()), at / os.hw() % os.c, at / os.w % os.h, at % os.w);
            let mut acc = c.bias.as_ref().map_or(0.0, |b| b[oc] as f64) + res.map_or(0.0, |r| r[at] as f64);
            for icl in 0..icpg {
                let ic = oc / ocpg * icpg + icl;
                for ky in 0..kh {
                    for kx in 0..kw {
                        let iy = (oy * c.stride.0 + ky) as isize - pt as isize;
                        let ix = (ox * c.stride.1 + kx) as isize - pl as isize;
                        if iy >= 0 && ix >= 0 && (iy as usize) < s.h && (ix as usize) < s.w {
                            acc += c.weight[((oc * icpg + icl) * kh + ky) * kw + kx] as f64 * x[((n * s.c + ic) * s.h + iy as usize) * s.w + ix as usize] as f64;
                        }
                    }
                }
            }
            *o = acc / (1.0 + (-acc).exp());
        }
        out
    }

    /// The packed kernels (on this CPU's tile) against float64 on shapes
    /// that exercise the output-channel split (few pixels, many channels),
    /// ragged tiles, strides, groups and a depth past one block, with and
    /// without a fused residual.
    #[test]
    fn packed_convolutions_match_float64() {
        // (n, ic, h, w, oc, k, stride, groups)
        let cases = [(1, 64, 5, 5, 128, 3, 1, 1), (1, 128, 4, 4, 130, 1, 1, 1), (2, 16, 13, 11, 23, 3, 2, 1), (1, 24, 9, 7, 24, 3, 1, 2), (1, 300, 3, 3, 7, 1, 1, 1)];
        for (i, &(n, ic, h, w, oc, k, st, g)) in cases.iter().enumerate() {
            let s = Shape { n, c: ic, h, w };
            let p = k / 2;
            let weight = (0..oc * ic / g * k * k).map(|j| ((j * 37 + i) % 19) as f32 / 19.0 - 0.5).collect();
            let bias = (0..oc).map(|j| j as f32 * 0.01 - 0.1).collect();
            let c = Conv2d {
                weight: Arc::new(weight), bias: Some(Arc::new(bias)), out_channels: oc, kernel: (k, k), stride: (st, st),
                padding: (p, p, p, p), dilation: (1, 1), groups: g, activation: Activation::Silu,
            };
            let o = |d: usize| (d + 2 * p - k) / st + 1;
            let os = Shape { n, c: oc, h: o(h), w: o(w) };
            let kernel = if k == 1 { ConvKernel::PointwisePacked } else { ConvKernel::Im2colPacked };
            let plan = ConvPlan::with_kernel(&c, s, kernel);
            let x: Vec<f32> = (0..s.numel()).map(|j| ((j * 11) % 23) as f32 / 23.0 - 0.4).collect();
            let res: Vec<f32> = (0..os.numel()).map(|j| (j % 5) as f32 * 0.1).collect();
            for residual in [None, Some(res.as_slice())] {
                let want = reference(&x, s, &c, os, residual);
                let mut got = vec![f32::NAN; os.numel()];
                conv2d_with(&plan, &x, s, &c, residual, os, &mut got);
                for (j, (&g, &w)) in got.iter().zip(&want).enumerate() {
                    assert!((g as f64 - w).abs() <= 1e-4 * (1.0 + w.abs()), "case {i} at {j}: {g} vs {w}");
                }
            }
        }
    }
}
