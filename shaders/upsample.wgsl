// Nearest-neighbour upsampling by integer factors.

struct Params {
    h: u32, w: u32, sh: u32, sw: u32,
    total: u32, _p0: u32, _p1: u32, _p2: u32,
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i >= p.total {
        return;
    }
    let ow = p.w * p.sw;
    let oh = p.h * p.sh;
    let plane = i / (oh * ow);
    let rem = i % (oh * ow);
    let y = rem / ow / p.sh;
    let x = rem % ow / p.sw;
    output[i] = input[(plane * p.h + y) * p.w + x];
}
