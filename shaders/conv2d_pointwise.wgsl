// 1x1 convolution (stride 1, no padding, one group) as a GEMM per image:
// out[n][oc][px] = sum_ic w[oc][ic] * in[n][ic][px], the NCHW planes being
// exactly the rows of the two matrices. Fused bias, optional residual add
// (`RESIDUAL`: out = act(conv + bias + residual), the residual having the
// output's shape) and activation.
//
// Why its own kernel: conv2d_wide.wgsl loads one input pixel per scalar
// load (a gather on llvmpipe, where an invocation is a SIMD lane); a 1x1
// conv's pixels are contiguous, so here every load is a vec4 along the
// pixel axis, the blocking of gemm.wgsl (the engine's fastest on lavapipe):
// each invocation owns 8 output channels x 16 pixels, per input channel 2
// vec4 weight loads and 4 vec4 input loads feed 32 vec4 FMAs. No workgroup
// memory, no barriers (expensive on software adapters).
//
// Requires the plane size hw to be a multiple of 4 (the engine falls back to
// conv2d_wide otherwise). Weights are [ic][oc block of 4] with the output
// channels zero-padded to a multiple of 8; bias likewise.

struct Params {
    ic: u32, oc: u32, hw4: u32, ocb: u32, // hw4 = hw / 4 (vec4 per plane), ocb = padded oc / 4
    blocks: u32, total: u32, act: u32, alpha: u32, // blocks = ceil(hw4 / 4) per image, total = n * blocks
}

// Whether a residual tensor is added before the activation.
override RESIDUAL: bool = false;

@group(0) @binding(0) var<storage, read> input: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> weight: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> residual: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> output: array<vec4<f32>>;
@group(0) @binding(5) var<uniform> p: Params;

// Stores one output channel's 4 quads, adding bias (and residual) first.
fn store_row(n: u32, oc: u32, q0: u32, b: f32, v0: vec4<f32>, v1: vec4<f32>, v2: vec4<f32>, v3: vec4<f32>) {
    if oc >= p.oc {
        return;
    }
    let alpha = bitcast<f32>(p.alpha);
    let row = (n * p.oc + oc) * p.hw4;
    let v = array<vec4<f32>, 4>(v0, v1, v2, v3);
    for (var j = 0u; j < 4u; j++) {
        let q = q0 + j;
        if q < p.hw4 {
            var r = v[j] + b;
            if RESIDUAL {
                r += residual[row + q];
            }
            output[row + q] = activate4(r, p.act, alpha);
        }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= p.total {
        return;
    }
    // gid.x enumerates (image, 16-pixel block), gid.y the 8-channel block.
    let n = i / p.blocks;
    let q0 = (i % p.blocks) * 4u;
    let ob = gid.y * 2u;
    // Quads past the plane's end load its last quad and are not stored.
    let last = p.hw4 - 1u;
    let d1 = min(q0 + 1u, last) - q0;
    let d2 = min(q0 + 2u, last) - q0;
    let d3 = min(q0 + 3u, last) - q0;
    var xi = n * p.ic * p.hw4 + q0;
    var wi = ob;
    // a<channel>_<quad>
    var a0_0 = vec4<f32>(0.0); var a0_1 = vec4<f32>(0.0); var a0_2 = vec4<f32>(0.0); var a0_3 = vec4<f32>(0.0);
    var a1_0 = vec4<f32>(0.0); var a1_1 = vec4<f32>(0.0); var a1_2 = vec4<f32>(0.0); var a1_3 = vec4<f32>(0.0);
    var a2_0 = vec4<f32>(0.0); var a2_1 = vec4<f32>(0.0); var a2_2 = vec4<f32>(0.0); var a2_3 = vec4<f32>(0.0);
    var a3_0 = vec4<f32>(0.0); var a3_1 = vec4<f32>(0.0); var a3_2 = vec4<f32>(0.0); var a3_3 = vec4<f32>(0.0);
    var a4_0 = vec4<f32>(0.0); var a4_1 = vec4<f32>(0.0); var a4_2 = vec4<f32>(0.0); var a4_3 = vec4<f32>(0.0);
    var a5_0 = vec4<f32>(0.0); var a5_1 = vec4<f32>(0.0); var a5_2 = vec4<f32>(0.0); var a5_3 = vec4<f32>(0.0);
    var a6_0 = vec4<f32>(0.0); var a6_1 = vec4<f32>(0.0); var a6_2 = vec4<f32>(0.0); var a6_3 = vec4<f32>(0.0);
    var a7_0 = vec4<f32>(0.0); var a7_1 = vec4<f32>(0.0); var a7_2 = vec4<f32>(0.0); var a7_3 = vec4<f32>(0.0);
    for (var k = 0u; k < p.ic; k++) {
        let w0 = weight[wi];
        let w1 = weight[wi + 1u];
        let x0 = input[xi];
        let x1 = input[xi + d1];
        let x2 = input[xi + d2];
        let x3 = input[xi + d3];
        a0_0 += w0.x * x0; a0_1 += w0.x * x1; a0_2 += w0.x * x2; a0_3 += w0.x * x3;
        a1_0 += w0.y * x0; a1_1 += w0.y * x1; a1_2 += w0.y * x2; a1_3 += w0.y * x3;
        a2_0 += w0.z * x0; a2_1 += w0.z * x1; a2_2 += w0.z * x2; a2_3 += w0.z * x3;
        a3_0 += w0.w * x0; a3_1 += w0.w * x1; a3_2 += w0.w * x2; a3_3 += w0.w * x3;
        a4_0 += w1.x * x0; a4_1 += w1.x * x1; a4_2 += w1.x * x2; a4_3 += w1.x * x3;
        a5_0 += w1.y * x0; a5_1 += w1.y * x1; a5_2 += w1.y * x2; a5_3 += w1.y * x3;
        a6_0 += w1.z * x0; a6_1 += w1.z * x1; a6_2 += w1.z * x2; a6_3 += w1.z * x3;
        a7_0 += w1.w * x0; a7_1 += w1.w * x1; a7_2 += w1.w * x2; a7_3 += w1.w * x3;
        wi += p.ocb;
        xi += p.hw4;
    }
    let b0 = bias[ob];
    let b1 = bias[ob + 1u];
    let oc0 = ob * 4u;
    store_row(n, oc0 + 0u, q0, b0.x, a0_0, a0_1, a0_2, a0_3);
    store_row(n, oc0 + 1u, q0, b0.y, a1_0, a1_1, a1_2, a1_3);
    store_row(n, oc0 + 2u, q0, b0.z, a2_0, a2_1, a2_2, a2_3);
    store_row(n, oc0 + 3u, q0, b0.w, a3_0, a3_1, a3_2, a3_3);
    store_row(n, oc0 + 4u, q0, b1.x, a4_0, a4_1, a4_2, a4_3);
    store_row(n, oc0 + 5u, q0, b1.y, a5_0, a5_1, a5_2, a5_3);
    store_row(n, oc0 + 6u, q0, b1.z, a6_0, a6_1, a6_2, a6_3);
    store_row(n, oc0 + 7u, q0, b1.w, a7_0, a7_1, a7_2, a7_3);
}
