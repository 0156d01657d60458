// `x * g + y` with one gate value g per (n, c) plane (`[N, C, 1, 1]`) and
// x, y of the output's shape: OSNet's gated sum of its four streams. One
// pass instead of a broadcast multiply and an add: on lavapipe these ops
// cost their memory accesses (gathers), and the fused pass skips writing
// and re-reading the product.
//
// Each invocation does 4 consecutive pixels of one plane, splitting its
// index into plane and pixel once (integer division is scalarised on
// llvmpipe), like elementwise.wgsl.

struct Params {
    planes: u32, hw: u32, quads: u32, _pad: u32, // quads = ceil(hw / 4)
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> gate: array<f32>;
@group(0) @binding(2) var<storage, read> y: array<f32>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = i / p.quads;
    if plane >= p.planes {
        return;
    }
    let g = gate[plane];
    let px0 = (i % p.quads) * 4u;
    let base = plane * p.hw;
    for (var j = 0u; j < 4u; j++) {
        let px = px0 + j;
        if px >= p.hw {
            return;
        }
        output[base + px] = x[base + px] * g + y[base + px];
    }
}
