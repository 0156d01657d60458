// Constant padding of every (n, c) plane: out[h + top + bottom][w + left + right].
// One invocation per output element; 2-D dispatch to stay under 65535 groups.

struct Params {
    h: u32, w: u32, oh: u32, ow: u32,
    top: u32, left: u32, total: u32, value: u32,
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i >= p.total {
        return;
    }
    let plane = i / (p.oh * p.ow);
    let rem = i % (p.oh * p.ow);
    let y = rem / p.ow;
    let x = rem % p.ow;
    var v = bitcast<f32>(p.value);
    if y >= p.top && y < p.top + p.h && x >= p.left && x < p.left + p.w {
        v = input[(plane * p.h + (y - p.top)) * p.w + (x - p.left)];
    }
    output[i] = v;
}
