// YOLOv8 Detect-head decode for up to three levels, one invocation per
// (batch, anchor): DFL (softmax expectation over reg_max bins, weighted by
// the checkpoint's projection `dfl` (0..reg_max-1 up to quantisation), for each of
// left, top, right, bottom), dist2bbox to centre/size in input pixels, and
// class sigmoid. Output [N, 4 + nc, anchors].

struct Params {
    n: u32, levels: u32, reg_max: u32, nc: u32,
    w0: u32, h0: u32, s0: u32, w1: u32,
    h1: u32, s1: u32, w2: u32, h2: u32,
    s2: u32, anchors: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read> l0: array<f32>;
@group(0) @binding(1) var<storage, read> l1: array<f32>;
@group(0) @binding(2) var<storage, read> l2: array<f32>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<storage, read> dfl: array<f32>;
@group(0) @binding(5) var<uniform> p: Params;

fn level_value(level: u32, idx: u32) -> f32 {
    switch level {
        case 0u: { return l0[idx]; }
        case 1u: { return l1[idx]; }
        default: { return l2[idx]; }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.n * p.anchors {
        return;
    }
    let n = i / p.anchors;
    let a = i % p.anchors;
    var level = 0u;
    var local = a;
    var w = p.w0;
    var hw = p.w0 * p.h0;
    var stride = f32(p.s0);
    if local >= hw && p.levels > 1u {
        local -= hw;
        level = 1u;
        w = p.w1;
        hw = p.w1 * p.h1;
        stride = f32(p.s1);
        if local >= hw && p.levels > 2u {
            local -= hw;
            level = 2u;
            w = p.w2;
            hw = p.w2 * p.h2;
            stride = f32(p.s2);
        }
    }
    let ch = 4u * p.reg_max + p.nc;
    let base = n * ch * hw + local;
    var dist = vec4<f32>(0.0);
    for (var side = 0u; side < 4u; side++) {
        var m = -3.4028235e38;
        for (var b = 0u; b < p.reg_max; b++) {
            m = max(m, level_value(level, base + (side * p.reg_max + b) * hw));
        }
        var sum = 0.0;
        var expect = 0.0;
        for (var b = 0u; b < p.reg_max; b++) {
            let e = exp(level_value(level, base + (side * p.reg_max + b) * hw) - m);
            sum += e;
            expect += e * dfl[b];
        }
        dist[side] = expect / sum;
    }
    let ax = f32(local % w) + 0.5;
    let ay = f32(local / w) + 0.5;
    let x1 = ax - dist.x;
    let y1 = ay - dist.y;
    let x2 = ax + dist.z;
    let y2 = ay + dist.w;
    let oc = 4u + p.nc;
    let o = n * oc * p.anchors + a;
    output[o] = (x1 + x2) * 0.5 * stride;
    output[o + p.anchors] = (y1 + y2) * 0.5 * stride;
    output[o + 2u * p.anchors] = (x2 - x1) * stride;
    output[o + 3u * p.anchors] = (y2 - y1) * stride;
    for (var k = 0u; k < p.nc; k++) {
        let z = level_value(level, base + (4u * p.reg_max + k) * hw);
        output[o + (4u + k) * p.anchors] = 1.0 / (1.0 + exp(-z));
    }
}
