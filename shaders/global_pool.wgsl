// Mean over every (n, c) plane: [N, C, H, W] -> [N, C, 1, 1]. One
// invocation per plane; the planes it is used on (squeeze-excitation gates,
// re-id heads) are small.

struct Params {
    planes: u32, hw: u32, _p0: u32, _p1: u32,
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i >= p.planes {
        return;
    }
    var sum = 0.0;
    let base = i * p.hw;
    for (var k = 0u; k < p.hw; k++) {
        sum += input[base + k];
    }
    output[i] = sum / f32(p.hw);
}
