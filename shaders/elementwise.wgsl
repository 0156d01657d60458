// Elementwise `a op b` (add, sub, mul, div) with numpy broadcasting over
// 4-D NCHW shapes: an operand axis of size 1 is read with stride 0.
//
// Why planes and modes: on llvmpipe an integer division by a runtime value
// is scalarised (no SIMD integer divide), and decomposing every element's
// flat index into n, c, y, x cost more than the arithmetic. So each
// invocation does 4 consecutive pixels of one (n, c) plane, splitting its
// index into plane, n and c once for all 4. An
// operand's pixel offset is the pixel itself (mode 1: the operand has the
// full plane), 0 (mode 2: broadcast over the plane), or, only in mode 0,
// y * stride_h + x * stride_w.

struct Params {
    planes: u32, op: u32, c: u32, w: u32,
    hw: u32, a_mode: u32, b_mode: u32, quads: u32, // quads = ceil(hw / 4)
    // element strides of a and b per axis (n, c, h, w), 0 where broadcast
    a_n: u32, a_c: u32, a_h: u32, a_w: u32,
    b_n: u32, b_c: u32, b_h: u32, b_w: u32,
}

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> output: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

fn pixel_offset(mode: u32, px: u32, sh: u32, sw: u32) -> u32 {
    switch mode {
        case 1u: { return px; }
        case 2u: { return 0u; }
        default: { return (px / p.w) * sh + (px % p.w) * sw; }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = i / p.quads;
    if plane >= p.planes {
        return;
    }
    let n = plane / p.c;
    let c = plane % p.c;
    let base_a = n * p.a_n + c * p.a_c;
    let base_b = n * p.b_n + c * p.b_c;
    let px0 = (i % p.quads) * 4u;
    for (var j = 0u; j < 4u; j++) {
        let px = px0 + j;
        if px >= p.hw {
            return;
        }
        let av = a[base_a + pixel_offset(p.a_mode, px, p.a_h, p.a_w)];
        let bv = b[base_b + pixel_offset(p.b_mode, px, p.b_h, p.b_w)];
        var r: f32;
        switch p.op {
            case 0u: { r = av + bv; }
            case 1u: { r = av - bv; }
            case 2u: { r = av * bv; }
            default: { r = av / bv; }
        }
        output[plane * p.hw + px] = r;
    }
}
