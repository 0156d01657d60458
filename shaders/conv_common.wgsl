// What both convolution kernels share (prepended by the engine): the
// parameter block, the bindings, and the pipeline constants.

struct Params {
    ic: u32, ih: u32, iw: u32, oc: u32,
    oh: u32, ow: u32, groups: u32, icpg: u32,
    ocpg: u32, ocb: u32, kh: u32, kw: u32,
    sh: u32, sw: u32, dh: u32, dw: u32,
    act: u32, alpha: u32, ow4: u32, _pad: u32,
}

// Kernel size, fixed per pipeline so that the tap loops unroll.
override KH: u32 = 3u;
override KW: u32 = 3u;
// Strides and dilations too (the wide kernel): with them constant the
// unrolled taps of a stride-1 row share their input loads (x[j] of tap
// kx+1 is x[j+1] of kx).
override SW: u32 = 1u;
override DW: u32 = 1u;

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read> weight: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> bias: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;
