// Transpose of row-major data of up to 6 axes: output axis i is input axis
// perm[i]. The host passes the output's dims and, per output axis, the
// input stride of the axis it comes from.

struct Params {
    total: u32, rank: u32, _p0: u32, _p1: u32,
    d0: u32, d1: u32, d2: u32, d3: u32, d4: u32, d5: u32, _p2: u32, _p3: u32,
    s0: u32, s1: u32, s2: u32, s3: u32, s4: u32, s5: u32, _p4: u32, _p5: u32,
}

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.total {
        return;
    }
    let dims = array<u32, 6>(p.d0, p.d1, p.d2, p.d3, p.d4, p.d5);
    let strides = array<u32, 6>(p.s0, p.s1, p.s2, p.s3, p.s4, p.s5);
    var rem = i;
    var src = 0u;
    for (var k = 0u; k < p.rank; k++) {
        let ax = p.rank - 1u - k;
        src += (rem % dims[ax]) * strides[ax];
        rem /= dims[ax];
    }
    output[i] = input[src];
}
