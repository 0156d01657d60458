// Elementwise `a op b` (add, sub, mul, div) with numpy broadcasting over
// 4-D NCHW shapes: an operand axis of size 1 is read with stride 0. The
// common case (equal shapes) is the same loop with all strides live.

struct Params {
    total: u32, op: u32, c: u32, h: u32,
    w: u32, _p0: u32, _p1: u32, _p2: u32,
    // element strides of a and b per axis (n, c, h, w), 0 where broadcast
    a_n: u32, a_c: u32, a_h: u32, a_w: u32,
    b_n: u32, b_c: u32, b_h: u32, b_w: u32,
}

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> output: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.total {
        return;
    }
    let x = i % p.w;
    let y = (i / p.w) % p.h;
    let c = (i / (p.w * p.h)) % p.c;
    let n = i / (p.w * p.h * p.c);
    let av = a[n * p.a_n + c * p.a_c + y * p.a_h + x * p.a_w];
    let bv = b[n * p.b_n + c * p.b_c + y * p.b_h + x * p.b_w];
    var r: f32;
    switch p.op {
        case 0u: { r = av + bv; }
        case 1u: { r = av - bv; }
        case 2u: { r = av * bv; }
        default: { r = av / bv; }
    }
    output[i] = r;
}
