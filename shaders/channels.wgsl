// Channel moves: `copy` places `count` channels of the source (from channel
// `src_c0`) at channel `dst_c0` of the destination (concat and split are
// sequences of these); `shuffle` is ShuffleNet's channel shuffle.
//
// Each invocation moves 4 consecutive pixels of one destination plane and
// splits its index into plane, batch and channel once for all 4: on
// llvmpipe a per-element integer division (scalarised there) cost more
// than the move itself. (A plane of fewer pixels still gets a whole
// invocation, so tiny planes cost what a per-element kernel would.)

struct Params {
    n: u32, hw: u32, src_c: u32, src_c0: u32,
    dst_c: u32, dst_c0: u32, count: u32, groups: u32,
    // invocations per plane: ceil(hw / 4)
    quads: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

fn move4(src: u32, dst: u32, px0: u32) {
    for (var j = 0u; j < 4u; j++) {
        let px = px0 + j;
        if px >= p.hw {
            return;
        }
        output[dst + px] = input[src + px];
    }
}

@compute @workgroup_size(64)
fn copy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = i / p.quads;
    if plane >= p.n * p.count {
        return;
    }
    let c = plane % p.count;
    let n = plane / p.count;
    move4((n * p.src_c + p.src_c0 + c) * p.hw, (n * p.dst_c + p.dst_c0 + c) * p.hw, (i % p.quads) * 4u);
}

@compute @workgroup_size(64)
fn shuffle(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = i / p.quads;
    if plane >= p.n * p.src_c {
        return;
    }
    let co = plane % p.src_c;
    let n = plane / p.src_c;
    let per = p.src_c / p.groups;
    let ci = (co % p.groups) * per + co / p.groups;
    move4((n * p.src_c + ci) * p.hw, plane * p.hw, (i % p.quads) * 4u);
}
