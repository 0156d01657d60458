// 2-D convolution for layers with >= 16 output channels per group: the same
// contract as conv2d.wgsl (pre-padded input, weights [group][tap][oc, in
// vec4 blocks], fused bias + activation), with a wide register block. Every
// invocation computes 16 output channels x 8 consecutive output columns:
// per tap four vec4 weight loads and eight scalar input loads feed 128 FMAs.
// On llvmpipe (lavapipe) each invocation is one SIMD lane and every load a
// gather, so arithmetic per load decides the speed; 16x8 measured fastest
// of the blockings tried (4x4, 16x4, 8x8, 16x8) on this machine.
// `ocb` counts vec4 blocks per group and is a multiple of 4 here; `ow4`
// holds the number of 8-column tiles per row.

// Params, bindings and the KH/KW/SW/DW constants come from
// conv_common.wgsl, which the engine prepends.

fn store(n: u32, g: u32, ocl0: u32, oy: u32, ox0: u32, b: vec4<f32>, v: array<vec4<f32>, 8>) {
    let opix = p.oh * p.ow;
    let obase = oy * p.ow + ox0;
    let alpha = bitcast<f32>(p.alpha);
    for (var r = 0u; r < 4u; r++) {
        let ocl = ocl0 + r;
        if ocl >= p.ocpg {
            return;
        }
        let dst = (n * p.oc + g * p.ocpg + ocl) * opix + obase;
        for (var j = 0u; j < 8u; j++) {
            if ox0 + j < p.ow {
                output[dst + j] = activate(v[j][r] + b[r], p.act, alpha);
            }
        }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let tile = gid.x;
    if tile >= p.oh * p.ow4 {
        return;
    }
    let oy = tile / p.ow4;
    let ox0 = (tile % p.ow4) * 8u;
    let blocks = p.ocb / 4u;
    let ob = gid.y % blocks;
    let ng = gid.y / blocks;
    let g = ng % p.groups;
    let n = ng / p.groups;

    // Columns past the right edge read on (into the next row, or the
    // buffer's slack) and are not stored.
    let c0 = (ox0 + 0u) * SW;
    let c1 = (ox0 + 1u) * SW;
    let c2 = (ox0 + 2u) * SW;
    let c3 = (ox0 + 3u) * SW;
    let c4 = (ox0 + 4u) * SW;
    let c5 = (ox0 + 5u) * SW;
    let c6 = (ox0 + 6u) * SW;
    let c7 = (ox0 + 7u) * SW;

    let plane = p.ih * p.iw;
    var base = (n * p.ic + g * p.icpg) * plane + oy * p.sh * p.iw;
    let taps = p.icpg * KH * KW;
    var widx = g * taps * p.ocb + ob * 4u;
    // a<channel block>_<column>
    var a0_0 = vec4<f32>(0.0); var a0_1 = vec4<f32>(0.0); var a0_2 = vec4<f32>(0.0); var a0_3 = vec4<f32>(0.0); var a0_4 = vec4<f32>(0.0); var a0_5 = vec4<f32>(0.0); var a0_6 = vec4<f32>(0.0); var a0_7 = vec4<f32>(0.0);
    var a1_0 = vec4<f32>(0.0); var a1_1 = vec4<f32>(0.0); var a1_2 = vec4<f32>(0.0); var a1_3 = vec4<f32>(0.0); var a1_4 = vec4<f32>(0.0); var a1_5 = vec4<f32>(0.0); var a1_6 = vec4<f32>(0.0); var a1_7 = vec4<f32>(0.0);
    var a2_0 = vec4<f32>(0.0); var a2_1 = vec4<f32>(0.0); var a2_2 = vec4<f32>(0.0); var a2_3 = vec4<f32>(0.0); var a2_4 = vec4<f32>(0.0); var a2_5 = vec4<f32>(0.0); var a2_6 = vec4<f32>(0.0); var a2_7 = vec4<f32>(0.0);
    var a3_0 = vec4<f32>(0.0); var a3_1 = vec4<f32>(0.0); var a3_2 = vec4<f32>(0.0); var a3_3 = vec4<f32>(0.0); var a3_4 = vec4<f32>(0.0); var a3_5 = vec4<f32>(0.0); var a3_6 = vec4<f32>(0.0); var a3_7 = vec4<f32>(0.0);
    for (var ic = 0u; ic < p.icpg; ic++) {
        var row = base;
        for (var ky = 0u; ky < KH; ky++) {
            var o = row;
            for (var kx = 0u; kx < KW; kx++) {
                let w0 = weight[widx + 0u];
                let w1 = weight[widx + 1u];
                let w2 = weight[widx + 2u];
                let w3 = weight[widx + 3u];
                widx += p.ocb;
                let x0 = input[o + c0];
                let x1 = input[o + c1];
                let x2 = input[o + c2];
                let x3 = input[o + c3];
                let x4 = input[o + c4];
                let x5 = input[o + c5];
                let x6 = input[o + c6];
                let x7 = input[o + c7];
                a0_0 += w0 * x0; a0_1 += w0 * x1; a0_2 += w0 * x2; a0_3 += w0 * x3; a0_4 += w0 * x4; a0_5 += w0 * x5; a0_6 += w0 * x6; a0_7 += w0 * x7;
                a1_0 += w1 * x0; a1_1 += w1 * x1; a1_2 += w1 * x2; a1_3 += w1 * x3; a1_4 += w1 * x4; a1_5 += w1 * x5; a1_6 += w1 * x6; a1_7 += w1 * x7;
                a2_0 += w2 * x0; a2_1 += w2 * x1; a2_2 += w2 * x2; a2_3 += w2 * x3; a2_4 += w2 * x4; a2_5 += w2 * x5; a2_6 += w2 * x6; a2_7 += w2 * x7;
                a3_0 += w3 * x0; a3_1 += w3 * x1; a3_2 += w3 * x2; a3_3 += w3 * x3; a3_4 += w3 * x4; a3_5 += w3 * x5; a3_6 += w3 * x6; a3_7 += w3 * x7;
                o += DW;
            }
            row += p.dh * p.iw;
        }
        base += plane;
    }

    let bb = g * p.ocb + ob * 4u;
    let ocl0 = ob * 16u;
    store(n, g, ocl0 + 0u, oy, ox0, bias[bb + 0u], array<vec4<f32>, 8>(a0_0, a0_1, a0_2, a0_3, a0_4, a0_5, a0_6, a0_7));
    store(n, g, ocl0 + 4u, oy, ox0, bias[bb + 1u], array<vec4<f32>, 8>(a1_0, a1_1, a1_2, a1_3, a1_4, a1_5, a1_6, a1_7));
    store(n, g, ocl0 + 8u, oy, ox0, bias[bb + 2u], array<vec4<f32>, 8>(a2_0, a2_1, a2_2, a2_3, a2_4, a2_5, a2_6, a2_7));
    store(n, g, ocl0 + 12u, oy, ox0, bias[bb + 3u], array<vec4<f32>, 8>(a3_0, a3_1, a3_2, a3_3, a3_4, a3_5, a3_6, a3_7));
}
