// C[M x N] = A[M x K] * B[K x N], A given transposed (K x M) so that four rows
// of a column of A are one vec4 load. The engine's best GEMM on software
// adapters: every invocation owns a 4x4 block of C (vec4 along N), no
// workgroup memory, no barriers. It sets the ceiling the benchmark compares
// the convolutions against. M and N must be multiples of 4.

struct Params {
    m: u32, n: u32, k: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read> a_t: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> c: array<vec4<f32>>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n4 = p.n / 4u;
    let col = gid.x;
    let row4 = gid.y;
    if col >= n4 || row4 * 4u >= p.m {
        return;
    }
    let m4 = p.m / 4u;
    var c0 = vec4<f32>(0.0);
    var c1 = vec4<f32>(0.0);
    var c2 = vec4<f32>(0.0);
    var c3 = vec4<f32>(0.0);
    for (var k = 0u; k < p.k; k++) {
        let a = a_t[k * m4 + row4];
        let bv = b[k * n4 + col];
        c0 += a.x * bv;
        c1 += a.y * bv;
        c2 += a.z * bv;
        c3 += a.w * bv;
    }
    let r = row4 * 4u;
    c[(r + 0u) * n4 + col] = c0;
    c[(r + 1u) * n4 + col] = c1;
    c[(r + 2u) * n4 + col] = c2;
    c[(r + 3u) * n4 + col] = c3;
}
