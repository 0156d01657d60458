// Person crops for re-id: every valid box of a table (rows of 8 floats:
// image, x1, y1, x2, y2, valid, -, -) cut from its RGBA8 image, resized to
// out_h x out_w with Pillow's antialiased bilinear filter (as in
// letterbox.wgsl, over the box region) and normalised (x/255 - mean) / std,
// planar RGB. Rows with valid == 0 (padding up to the batch size) give zeros.
// The filter is resample.wgsl's, which the engine prepends. Mirrors
// engine::cpu::ops::crop_resize.

struct Image {
    offset: u32, width: u32, height: u32, _pad: u32,
}

struct Params {
    out_h: u32, out_w: u32, boxes: u32, images: u32,
    mean_r: f32, mean_g: f32, mean_b: f32, _p0: f32,
    std_r: f32, std_g: f32, std_b: f32, _p1: f32,
}

@group(0) @binding(0) var<storage, read> pixels: array<u32>;
@group(0) @binding(1) var<storage, read> boxes: array<f32>;
@group(0) @binding(2) var<storage, read> images: array<Image>;
@group(0) @binding(3) var<storage, read_write> output: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let plane = p.out_h * p.out_w;
    if i >= p.boxes * plane {
        return;
    }
    let n = i / plane;
    let y = (i % plane) / p.out_w;
    let x = i % p.out_w;
    let o = n * 3u * plane + y * p.out_w + x;
    let b = n * 8u;
    let img_i = u32(boxes[b]);
    if boxes[b + 5u] == 0.0 || img_i >= p.images {
        output[o] = 0.0;
        output[o + plane] = 0.0;
        output[o + 2u * plane] = 0.0;
        return;
    }
    let img = images[img_i];
    let tx = region_taps(x, img.width, boxes[b + 1u], boxes[b + 3u] - boxes[b + 1u], p.out_w);
    let ty = region_taps(y, img.height, boxes[b + 2u], boxes[b + 4u] - boxes[b + 2u], p.out_h);
    let v = resample_rgb(img.offset, img.width, tx, ty);
    output[o] = (v.x - p.mean_r) / p.std_r;
    output[o + plane] = (v.y - p.mean_g) / p.std_g;
    output[o + 2u * plane] = (v.z - p.mean_b) / p.std_b;
}
