// Pillow's antialiased bilinear filter, shared by the letterbox and the
// re-id crops (prepended by the engine): a triangle filter whose support
// widens with the downscale factor, over a source region.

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
