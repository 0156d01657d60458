// What the one-input, one-output element kernels share (prepended by the
// engine): their bindings (the kernel defines its own `Params`), and the
// flat element index of the executor's dispatch, workgroups of 64 laid out
// along x then y so that no axis exceeds 65535 groups (`flat_workgroups`).

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

fn flat_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}
