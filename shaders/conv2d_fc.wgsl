// 1x1 convolution on 1x1 planes (one group): a fully connected layer,
// out[n][oc] = act(bias[oc] + sum_ic in[n][ic] * w[oc][ic]). OSNet's channel
// gates (16-128 channels) and its final Gemm are such layers.
//
// Why its own kernel: the general kernels tile output columns (4 or 8 per
// invocation), so on a 1x1 plane all but one column of every tile is
// wasted work (7/8 in conv2d_wide). Here each invocation computes 4
// consecutive output channels of one image: per input channel one scalar
// input load (the same address for neighbouring invocations) and one vec4
// weight load feed 4 FMAs, and every invocation does useful work.
//
// Weights are [ic][oc block of 4], output channels zero-padded to a
// multiple of 4; bias likewise.

struct Params {
    n: u32, ic: u32, oc: u32, ocb: u32, // ocb = padded oc / 4
    act: u32, alpha: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read> weight: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // gid.x enumerates (image, oc block).
    let i = gid.x;
    if i >= p.n * p.ocb {
        return;
    }
    let n = i / p.ocb;
    let ob = i % p.ocb;
    var xi = n * p.ic;
    var wi = ob;
    var acc = vec4<f32>(0.0);
    for (var k = 0u; k < p.ic; k++) {
        acc += input[xi] * weight[wi];
        xi += 1u;
        wi += p.ocb;
    }
    let r = activate4(acc + bias[ob], p.act, bitcast<f32>(p.alpha));
    let dst = n * p.oc + ob * 4u;
    for (var j = 0u; j < 4u; j++) {
        if ob * 4u + j < p.oc {
            output[dst + j] = r[j];
        }
    }
}
