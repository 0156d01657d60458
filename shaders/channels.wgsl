// Channel moves: `copy` places `count` channels of the source (from channel
// `src_c0`) at channel `dst_c0` of the destination (concat and split are
// sequences of these); `shuffle` is ShuffleNet's channel shuffle.

struct Params {
    n: u32, hw: u32, src_c: u32, src_c0: u32,
    dst_c: u32, dst_c0: u32, count: u32, groups: u32,
}

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

@compute @workgroup_size(64)
fn copy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.n * p.count * p.hw {
        return;
    }
    let px = i % p.hw;
    let c = (i / p.hw) % p.count;
    let n = i / (p.hw * p.count);
    output[(n * p.dst_c + p.dst_c0 + c) * p.hw + px] = input[(n * p.src_c + p.src_c0 + c) * p.hw + px];
}

@compute @workgroup_size(64)
fn shuffle(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.n * p.src_c * p.hw {
        return;
    }
    let px = i % p.hw;
    let co = (i / p.hw) % p.src_c;
    let n = i / (p.hw * p.src_c);
    let per = p.src_c / p.groups;
    let ci = (co % p.groups) * per + co / p.groups;
    output[i] = input[(n * p.src_c + ci) * p.hw + px];
}
