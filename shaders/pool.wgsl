// Max pooling (positions outside the input never win: -inf padding) and
// average pooling (`count_include_pad` divides by the whole window, else by
// the positions inside the input).

struct Params {
    h: u32, w: u32, oh: u32, ow: u32,
    kh: u32, kw: u32, sh: u32, sw: u32,
    ph: u32, pw: u32, total: u32, count_include_pad: u32,
    // max_pool: output rows (planes x oh) and invocations per row, ceil(ow / 4)
    rows: u32, quads: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

// Each invocation does 4 consecutive outputs of one row, splitting its
// index into plane and row once for all 4 (integer division is scalarised
// on llvmpipe and cost more than the taps when done per output).
@compute @workgroup_size(64)
fn max_pool(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let r = i / p.quads;
    if r >= p.rows {
        return;
    }
    let ox0 = (i % p.quads) * 4u;
    let plane = r / p.oh;
    let oy = r % p.oh;
    var m = vec4<f32>(-3.4028235e38);
    let base = plane * p.h * p.w;
    for (var ky = 0u; ky < p.kh; ky++) {
        let iy = i32(oy * p.sh + ky) - i32(p.ph);
        if iy < 0 || iy >= i32(p.h) {
            continue;
        }
        let row = base + u32(iy) * p.w;
        for (var kx = 0u; kx < p.kw; kx++) {
            for (var j = 0u; j < 4u; j++) {
                let ix = i32((ox0 + j) * p.sw + kx) - i32(p.pw);
                if ix >= 0 && ix < i32(p.w) {
                    m[j] = max(m[j], input[row + u32(ix)]);
                }
            }
        }
    }
    let dst = r * p.ow + ox0;
    for (var j = 0u; j < 4u; j++) {
        if ox0 + j < p.ow {
            output[dst + j] = m[j];
        }
    }
}

@compute @workgroup_size(64)
fn avg_pool(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.total {
        return;
    }
    let plane = i / (p.oh * p.ow);
    let rem = i % (p.oh * p.ow);
    let oy = rem / p.ow;
    let ox = rem % p.ow;
    var sum = 0.0;
    var count = 0u;
    let base = plane * p.h * p.w;
    for (var ky = 0u; ky < p.kh; ky++) {
        let iy = i32(oy * p.sh + ky) - i32(p.ph);
        for (var kx = 0u; kx < p.kw; kx++) {
            let ix = i32(ox * p.sw + kx) - i32(p.pw);
            if iy >= 0 && iy < i32(p.h) && ix >= 0 && ix < i32(p.w) {
                sum += input[base + u32(iy) * p.w + u32(ix)];
                count += 1u;
            }
        }
    }
    let div = select(max(count, 1u), p.kh * p.kw, p.count_include_pad != 0u);
    output[i] = sum / f32(div);
}
