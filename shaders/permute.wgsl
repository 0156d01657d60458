// Transpose of row-major data of up to 6 axes: output axis i is input axis
// perm[i]. The host passes the output's dims and, per output axis, the
// input stride of the axis it comes from.
//
// Each invocation writes 8 consecutive output elements: it splits the
// first one's index into coordinates (integer divisions, scalarised on
// llvmpipe and the dominant cost when done per element), then steps the
// coordinates like an odometer for the other seven.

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
    let i0 = (gid.x + gid.y * nwg.x * 64u) * 8u;
    if i0 >= p.total {
        return;
    }
    let dims = array<u32, 6>(p.d0, p.d1, p.d2, p.d3, p.d4, p.d5);
    let strides = array<u32, 6>(p.s0, p.s1, p.s2, p.s3, p.s4, p.s5);
    var coord = array<u32, 6>(0u, 0u, 0u, 0u, 0u, 0u);
    var rem = i0;
    var src = 0u;
    for (var k = 0u; k < p.rank; k++) {
        let ax = p.rank - 1u - k;
        coord[ax] = rem % dims[ax];
        src += coord[ax] * strides[ax];
        rem /= dims[ax];
    }
    let end = min(i0 + 8u, p.total);
    for (var i = i0; i < end; i++) {
        output[i] = input[src];
        // Next output element: bump the last axis, carrying leftwards.
        var ax = p.rank - 1u;
        loop {
            coord[ax] += 1u;
            src += strides[ax];
            if coord[ax] < dims[ax] || ax == 0u {
                break;
            }
            src -= coord[ax] * strides[ax];
            coord[ax] = 0u;
            ax -= 1u;
        }
    }
}
