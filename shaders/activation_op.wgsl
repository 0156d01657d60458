// A standalone activation (sigmoid, ReLU, ...) over a tensor; the code comes
// from activation.wgsl, which the engine prepends.

struct Params {
    total: u32, act: u32, alpha: u32, _pad: u32,
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i < p.total {
        output[i] = activate(input[i], p.act, bitcast<f32>(p.alpha));
    }
}
