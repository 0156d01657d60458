// Pillow's antialiased bilinear filter, shared by the letterbox and the
// re-id crops (prepended by the engine): a triangle filter whose support
// widens with the downscale factor, over a source region. `resample_rgb`
// reads the including kernel's `pixels` binding (packed RGBA8).

struct Taps {
    lo: u32,
    count: u32,
    center: f32,
    fscale: f32,
}

// Taps of output d resizing the region [start, start + extent) of a line of
// src pixels to dst pixels.
fn region_taps(d: u32, src: u32, start: f32, extent: f32, dst: u32) -> Taps {
    let scale = extent / f32(dst);
    let fscale = max(scale, 1.0);
    let center = start + (f32(d) + 0.5) * scale;
    let lo = min(u32(max(floor(center - fscale + 0.5), 0.0)), src - 1u);
    let hi = clamp(u32(max(floor(center + fscale + 0.5), 0.0)), lo + 1u, src);
    return Taps(lo, hi - lo, center, fscale);
}

fn weight(i: u32, t: Taps) -> f32 {
    return max(1.0 - abs((f32(i) - t.center + 0.5) / t.fscale), 0.0);
}

// One output pixel (0..1 RGB) from the image at `offset` (row length
// `width`): separable, the horizontal pass rounded to 8 bits as Pillow does.
// floor(x + 0.5), not round(): WGSL's round() goes half to even.
fn resample_rgb(offset: u32, width: u32, tx: Taps, ty: Taps) -> vec3<f32> {
    var wxsum = 0.0;
    for (var k = 0u; k < tx.count; k++) {
        wxsum += weight(tx.lo + k, tx);
    }
    var wysum = 0.0;
    for (var j = 0u; j < ty.count; j++) {
        wysum += weight(ty.lo + j, ty);
    }
    var acc = vec3<f32>(0.0);
    for (var j = 0u; j < ty.count; j++) {
        let row = offset + (ty.lo + j) * width;
        var h = vec3<f32>(0.0);
        for (var k = 0u; k < tx.count; k++) {
            h += (weight(tx.lo + k, tx) / wxsum) * unpack4x8unorm(pixels[row + tx.lo + k]).xyz * 255.0;
        }
        acc += (weight(ty.lo + j, ty) / wysum) * clamp(floor(h + 0.5), vec3<f32>(0.0), vec3<f32>(255.0));
    }
    return clamp(floor(acc + 0.5), vec3<f32>(0.0), vec3<f32>(255.0)) / 255.0;
}
