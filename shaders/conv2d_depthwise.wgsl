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
    act: u32, alpha: u32, planes: u32, tiles: u32, // tiles = ceil(oh / 2) * tiles_x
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

// Adds the taps of kernel row ky of one input row (`xs`, or loaded per tap
// for windows wider than WMAX) into the 8 accumulators `acc`.
fn taps(acc: ptr<function, array<f32, 8>>, xs: ptr<function, array<f32, WMAX>>, ch: u32, ky: u32, row: u32, ix0: i32) {
    let win = 7u * SW + (KW - 1u) * DW + 1u;
    let iw = i32(p.iw);
    for (var kx = 0u; kx < KW; kx++) {
        let w = weight[(ch * KH + ky) * KW + kx];
        for (var j = 0u; j < 8u; j++) {
            if win <= WMAX {
                (*acc)[j] += w * (*xs)[j * SW + kx * DW];
            } else {
                let ix = ix0 + i32(j * SW + kx * DW);
                let v = input[row + u32(clamp(ix, 0, iw - 1))];
                (*acc)[j] += w * select(0.0, v, ix >= 0 && ix < iw);
            }
        }
    }
}

fn store(acc: ptr<function, array<f32, 8>>, plane: u32, ch: u32, oy: u32, ox0: u32) {
    let b = bias[ch];
    let alpha = bitcast<f32>(p.alpha);
    let dst = plane * p.oh * p.ow + oy * p.ow + ox0;
    for (var j = 0u; j < 8u; j++) {
        if ox0 + j < p.ow {
            output[dst + j] = activate((*acc)[j] + b, p.act, alpha);
        }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let tile = gid.x;
    // gid.y enumerates (batch, channel) planes.
    let plane = gid.y;
    if tile >= p.tiles || plane >= p.planes {
        return;
    }
    let oy0 = (tile / p.tiles_x) * 2u;
    let ox0 = (tile % p.tiles_x) * 8u;
    let ch = plane % p.c;
    let src = plane * p.ih * p.iw;
    let iw = i32(p.iw);
    var acc0 = array<f32, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    var acc1 = array<f32, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    // The input columns one row of the 8 outputs reads, over all kx taps,
    // and the input rows the two output rows read, over all ky taps.
    let win = 7u * SW + (KW - 1u) * DW + 1u;
    let nrows = SH + (KH - 1u) * DH + 1u;
    let ix0 = i32(ox0 * SW) - i32(p.pl);
    for (var t = 0u; t < nrows; t++) {
        let iy = i32(oy0 * SH + t) - i32(p.pt);
        if iy < 0 || iy >= i32(p.ih) {
            continue;
        }
        let row = src + u32(iy) * p.iw;
        // Each input column loaded once per row and reused by every tap
        // of both output rows that reads it.
        var xs: array<f32, WMAX>;
        if win <= WMAX {
            for (var c = 0u; c < win; c++) {
                let ix = ix0 + i32(c);
                xs[c] = select(0.0, input[row + u32(clamp(ix, 0, iw - 1))], ix >= 0 && ix < iw);
            }
        }
        // Output row 0 reads input row t with tap t / DH, row 1 with (t - SH) / DH.
        if t % DH == 0u && t / DH < KH {
            taps(&acc0, &xs, ch, t / DH, row, ix0);
        }
        if t >= SH && (t - SH) % DH == 0u && (t - SH) / DH < KH {
            taps(&acc1, &xs, ch, (t - SH) / DH, row, ix0);
        }
    }
    store(&acc0, plane, ch, oy0, ox0);
    if oy0 + 1u < p.oh {
        store(&acc1, plane, ch, oy0 + 1u, ox0);
    }
}
