// Depthwise 2-D convolution (groups = input channels = output channels)
// with its zero padding, bias and activation fused. Mirrors the depthwise
// path of engine::cpu::ops::conv2d.
//
// Why its own kernel: through the general kernels a depthwise layer uses
// one lane of each vec4 weight (4x the FMAs) and needs a separate pad pass
// (a copy of the whole tensor and one more dispatch). Here each invocation
// computes 8 consecutive output columns of one row of one channel; padding
// is a bounds test per row (skipped when the row is outside) and a select
// per column, cheap beside the dispatch and copy it replaces.

struct Params {
    c: u32, ih: u32, iw: u32, oh: u32,
    ow: u32, pt: u32, pl: u32, tiles_x: u32,
    act: u32, alpha: u32, planes: u32, _pad: u32,
}

// Kernel size, strides and dilations fixed per pipeline so the tap loops unroll.
override KH: u32 = 3u;
override KW: u32 = 3u;
override SH: u32 = 1u;
override SW: u32 = 1u;
override DH: u32 = 1u;
override DW: u32 = 1u;
// Widest input window kept in registers (8 outputs of a 5x5 stride-2
// dilation-2 kernel need 23); wider windows load per tap.
const WMAX: u32 = 24u;

@group(0) @binding(0) var<storage, read> input: array<f32>;
// [channel][ky][kx]
@group(0) @binding(1) var<storage, read> weight: array<f32>;
@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let tile = gid.x;
    // gid.y enumerates (batch, channel) planes.
    let plane = gid.y;
    if tile >= p.oh * p.tiles_x || plane >= p.planes {
        return;
    }
    let oy = tile / p.tiles_x;
    let ox0 = (tile % p.tiles_x) * 8u;
    let ch = plane % p.c;
    let src = plane * p.ih * p.iw;
    let iw = i32(p.iw);
    var acc = array<f32, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    // The input columns one row of the 8 outputs reads, over all kx taps.
    let win = 7u * SW + (KW - 1u) * DW + 1u;
    let ix0 = i32(ox0 * SW) - i32(p.pl);
    for (var ky = 0u; ky < KH; ky++) {
        let iy = i32(oy * SH + ky * DH) - i32(p.pt);
        if iy < 0 || iy >= i32(p.ih) {
            continue;
        }
        let row = src + u32(iy) * p.iw;
        if win <= WMAX {
            // Each input column loaded once per row and reused by every
            // tap that reads it (for 3x3 stride 1: 10 loads instead of 24;
            // loads, gathers on llvmpipe, are what this kernel spends on).
            var xs: array<f32, WMAX>;
            for (var t = 0u; t < win; t++) {
                let ix = ix0 + i32(t);
                xs[t] = select(0.0, input[row + u32(clamp(ix, 0, iw - 1))], ix >= 0 && ix < iw);
            }
            for (var kx = 0u; kx < KW; kx++) {
                let w = weight[(ch * KH + ky) * KW + kx];
                for (var j = 0u; j < 8u; j++) {
                    acc[j] += w * xs[j * SW + kx * DW];
                }
            }
        } else {
            for (var kx = 0u; kx < KW; kx++) {
                let w = weight[(ch * KH + ky) * KW + kx];
                for (var j = 0u; j < 8u; j++) {
                    let ix = ix0 + i32(j * SW + kx * DW);
                    let inside = ix >= 0 && ix < iw;
                    let v = input[row + u32(clamp(ix, 0, iw - 1))];
                    acc[j] += w * select(0.0, v, inside);
                }
            }
        }
    }
    let b = bias[ch];
    let alpha = bitcast<f32>(p.alpha);
    let dst = plane * p.oh * p.ow + oy * p.ow + ox0;
    for (var j = 0u; j < 8u; j++) {
        if ox0 + j < p.ow {
            output[dst + j] = activate(acc[j] + b, p.act, alpha);
        }
    }
}
