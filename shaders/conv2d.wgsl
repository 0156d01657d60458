// 2-D convolution (any kernel, stride, dilation, groups) with fused bias and
// activation, on an input that is already zero-padded (the engine inserts a
// pad op), so the inner loop has no bounds checks.
//
// Register blocking for software adapters (lavapipe): every invocation
// computes 4 output channels x 4 consecutive output columns of one row,
// 16 accumulators fed by one vec4 weight load and four scalar input loads
// per tap. No workgroup memory and no barriers: on llvmpipe a barrier costs
// more than the loads it would save.
//
// Weights are laid out [group][tap = (ic*kh + ky)*kw + kx][oc block of 4]
// with each group's output channels padded to a multiple of 4.

// Params, bindings and the KH/KW constants come from conv_common.wgsl,
// which the engine prepends.

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let tile = gid.x;
    if tile >= p.oh * p.ow4 {
        return;
    }
    let oy = tile / p.ow4;
    let ox0 = (tile % p.ow4) * 4u;
    // gid.y enumerates (batch, group, oc block).
    let ob = gid.y % p.ocb;
    let ng = gid.y / p.ocb;
    let g = ng % p.groups;
    let n = ng / p.groups;

    // Columns past the right edge load a valid column and are not stored.
    let last = p.ow - 1u;
    let c0 = ox0 * p.sw;
    let c1 = min(ox0 + 1u, last) * p.sw;
    let c2 = min(ox0 + 2u, last) * p.sw;
    let c3 = min(ox0 + 3u, last) * p.sw;

    let plane = p.ih * p.iw;
    var base = (n * p.ic + g * p.icpg) * plane + oy * p.sh * p.iw;
    let taps = p.icpg * KH * KW;
    var widx = g * taps * p.ocb + ob;
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    for (var ic = 0u; ic < p.icpg; ic++) {
        var row = base;
        for (var ky = 0u; ky < KH; ky++) {
            var o = row;
            for (var kx = 0u; kx < KW; kx++) {
                let w = weight[widx];
                widx += p.ocb;
                a0 += w * input[o + c0];
                a1 += w * input[o + c1];
                a2 += w * input[o + c2];
                a3 += w * input[o + c3];
                o += p.dw;
            }
            row += p.dh * p.iw;
        }
        base += plane;
    }

    let b = bias[g * p.ocb + ob];
    let alpha = bitcast<f32>(p.alpha);
    let r0 = activate4(a0 + b, p.act, alpha);
    let r1 = activate4(a1 + b, p.act, alpha);
    let r2 = activate4(a2 + b, p.act, alpha);
    let r3 = activate4(a3 + b, p.act, alpha);
    let opix = p.oh * p.ow;
    let obase = oy * p.ow + ox0;
    for (var r = 0u; r < 4u; r++) {
        let ocl = ob * 4u + r;
        if ocl >= p.ocpg {
            break;
        }
        let dst = (n * p.oc + g * p.ocpg + ocl) * opix + obase;
        output[dst] = r0[r];
        if ox0 + 1u < p.ow { output[dst + 1u] = r1[r]; }
        if ox0 + 2u < p.ow { output[dst + 2u] = r2[r]; }
        if ox0 + 3u < p.ow { output[dst + 3u] = r3[r]; }
    }
}
