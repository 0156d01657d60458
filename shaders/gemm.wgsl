// C[M x N] = A[M x K] * B[K x N], A given transposed (K x M) so that four
// rows of a column of A are one vec4 load. The engine's best GEMM on
// software adapters and the ceiling the benchmarks compare the network
// against: every invocation owns an 8 x 16 block of C (2 vec4 of A and 4
// vec4 of B per k feed 32 vec4 FMAs), indices advance by addition, no
// workgroup memory and no barriers (on llvmpipe a barrier costs more than
// the loads it would save). Of the blockings measured on lavapipe (4x4,
// 4x8, 8x4, 8x8, 4x16, 16x4, 16x8, 8x16) 8x16 was the fastest.
// M must be a multiple of 8 and N of 16.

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
    let m4 = p.m / 4u;
    let col = gid.x * 4u;
    let rb = gid.y * 2u;
    if col >= n4 || rb >= m4 {
        return;
    }
    var c0_0 = vec4<f32>(0.0); var c0_1 = vec4<f32>(0.0); var c0_2 = vec4<f32>(0.0); var c0_3 = vec4<f32>(0.0);
    var c1_0 = vec4<f32>(0.0); var c1_1 = vec4<f32>(0.0); var c1_2 = vec4<f32>(0.0); var c1_3 = vec4<f32>(0.0);
    var c2_0 = vec4<f32>(0.0); var c2_1 = vec4<f32>(0.0); var c2_2 = vec4<f32>(0.0); var c2_3 = vec4<f32>(0.0);
    var c3_0 = vec4<f32>(0.0); var c3_1 = vec4<f32>(0.0); var c3_2 = vec4<f32>(0.0); var c3_3 = vec4<f32>(0.0);
    var c4_0 = vec4<f32>(0.0); var c4_1 = vec4<f32>(0.0); var c4_2 = vec4<f32>(0.0); var c4_3 = vec4<f32>(0.0);
    var c5_0 = vec4<f32>(0.0); var c5_1 = vec4<f32>(0.0); var c5_2 = vec4<f32>(0.0); var c5_3 = vec4<f32>(0.0);
    var c6_0 = vec4<f32>(0.0); var c6_1 = vec4<f32>(0.0); var c6_2 = vec4<f32>(0.0); var c6_3 = vec4<f32>(0.0);
    var c7_0 = vec4<f32>(0.0); var c7_1 = vec4<f32>(0.0); var c7_2 = vec4<f32>(0.0); var c7_3 = vec4<f32>(0.0);
    var ai = rb;
    var bi = col;
    for (var k = 0u; k < p.k; k++) {
        let a0 = a_t[ai + 0u];
        let a1 = a_t[ai + 1u];
        let b0 = b[bi + 0u];
        let b1 = b[bi + 1u];
        let b2 = b[bi + 2u];
        let b3 = b[bi + 3u];
        c0_0 += a0.x * b0; c0_1 += a0.x * b1; c0_2 += a0.x * b2; c0_3 += a0.x * b3;
        c1_0 += a0.y * b0; c1_1 += a0.y * b1; c1_2 += a0.y * b2; c1_3 += a0.y * b3;
        c2_0 += a0.z * b0; c2_1 += a0.z * b1; c2_2 += a0.z * b2; c2_3 += a0.z * b3;
        c3_0 += a0.w * b0; c3_1 += a0.w * b1; c3_2 += a0.w * b2; c3_3 += a0.w * b3;
        c4_0 += a1.x * b0; c4_1 += a1.x * b1; c4_2 += a1.x * b2; c4_3 += a1.x * b3;
        c5_0 += a1.y * b0; c5_1 += a1.y * b1; c5_2 += a1.y * b2; c5_3 += a1.y * b3;
        c6_0 += a1.z * b0; c6_1 += a1.z * b1; c6_2 += a1.z * b2; c6_3 += a1.z * b3;
        c7_0 += a1.w * b0; c7_1 += a1.w * b1; c7_2 += a1.w * b2; c7_3 += a1.w * b3;
        ai += m4;
        bi += n4;
    }
    let row0 = (rb * 4u + 0u) * n4 + col;
    c[row0 + 0u] = c0_0; c[row0 + 1u] = c0_1; c[row0 + 2u] = c0_2; c[row0 + 3u] = c0_3;
    let row1 = (rb * 4u + 1u) * n4 + col;
    c[row1 + 0u] = c1_0; c[row1 + 1u] = c1_1; c[row1 + 2u] = c1_2; c[row1 + 3u] = c1_3;
    let row2 = (rb * 4u + 2u) * n4 + col;
    c[row2 + 0u] = c2_0; c[row2 + 1u] = c2_1; c[row2 + 2u] = c2_2; c[row2 + 3u] = c2_3;
    let row3 = (rb * 4u + 3u) * n4 + col;
    c[row3 + 0u] = c3_0; c[row3 + 1u] = c3_1; c[row3 + 2u] = c3_2; c[row3 + 3u] = c3_3;
    let row4 = (rb * 4u + 4u) * n4 + col;
    c[row4 + 0u] = c4_0; c[row4 + 1u] = c4_1; c[row4 + 2u] = c4_2; c[row4 + 3u] = c4_3;
    let row5 = (rb * 4u + 5u) * n4 + col;
    c[row5 + 0u] = c5_0; c[row5 + 1u] = c5_1; c[row5 + 2u] = c5_2; c[row5 + 3u] = c5_3;
    let row6 = (rb * 4u + 6u) * n4 + col;
    c[row6 + 0u] = c6_0; c[row6 + 1u] = c6_1; c[row6 + 2u] = c6_2; c[row6 + 3u] = c6_3;
    let row7 = (rb * 4u + 7u) * n4 + col;
    c[row7 + 0u] = c7_0; c[row7 + 1u] = c7_1; c[row7 + 2u] = c7_2; c[row7 + 3u] = c7_3;
}
