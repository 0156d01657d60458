// Letterbox (or stretch) a batch of RGBA8 images into the planar RGB
// network input with Pillow's antialiased bilinear resize: a triangle
// filter whose support grows with the downscale factor, separable, the
// horizontal pass rounded to 8 bits as Pillow does, then centred with
// padding and scaled by 1/255. Images are packed one after another, one u32
// (RGBA) per pixel. The filter is resample.wgsl's, which the engine
// prepends. Mirrors engine::cpu::ops::letterbox.

struct Image {
    offset: u32, width: u32, height: u32, new_width: u32,
    new_height: u32, pad_x: u32, pad_y: u32, _pad: u32,
}

struct Params {
    size: u32, count: u32, pad_value: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read> pixels: array<u32>;
@group(0) @binding(1) var<storage, read> images: array<Image>;
@group(0) @binding(2) var<storage, read_write> output: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = p.size * p.size;
    if i >= p.count * plane {
        return;
    }
    let n = i / plane;
    let y = (i % plane) / p.size;
    let x = i % p.size;
    let img = images[n];
    var v = vec3<f32>(bitcast<f32>(p.pad_value));
    if x >= img.pad_x && x < img.pad_x + img.new_width && y >= img.pad_y && y < img.pad_y + img.new_height {
        let tx = region_taps(x - img.pad_x, img.width, 0.0, f32(img.width), img.new_width);
        let ty = region_taps(y - img.pad_y, img.height, 0.0, f32(img.height), img.new_height);
        v = resample_rgb(img.offset, img.width, tx, ty);
    }
    let o = n * 3u * plane + y * p.size + x;
    output[o] = v.x;
    output[o + plane] = v.y;
    output[o + 2u * plane] = v.z;
}
