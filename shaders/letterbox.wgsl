// Letterbox a batch of RGBA8 images into the planar RGB network input:
// bilinear resize with half-pixel centres (OpenCV INTER_LINEAR), rounded to
// 8 bits as Ultralytics' u8 pipeline does, centred with padding, / 255.
// Images are packed one after another, one u32 (RGBA) per pixel.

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

fn rgb(img: Image, x: u32, y: u32) -> vec3<f32> {
    return unpack4x8unorm(pixels[img.offset + y * img.width + x]).xyz * 255.0;
}

// Source taps and weight for output coordinate d of a resize src -> dst.
fn taps(d: u32, src: u32, dst: u32) -> vec3<f32> {
    let s = max((f32(d) + 0.5) * (f32(src) / f32(dst)) - 0.5, 0.0);
    let i0 = min(u32(floor(s)), src - 1u);
    let i1 = min(i0 + 1u, src - 1u);
    let f = select(s - f32(i0), 0.0, i0 == src - 1u);
    return vec3<f32>(f32(i0), f32(i1), f);
}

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
        let tx = taps(x - img.pad_x, img.width, img.new_width);
        let ty = taps(y - img.pad_y, img.height, img.new_height);
        let x0 = u32(tx.x);
        let x1 = u32(tx.y);
        let y0 = u32(ty.x);
        let y1 = u32(ty.y);
        let top = rgb(img, x0, y0) * (1.0 - tx.z) + rgb(img, x1, y0) * tx.z;
        let bottom = rgb(img, x0, y1) * (1.0 - tx.z) + rgb(img, x1, y1) * tx.z;
        // floor(x + 0.5), not round(): WGSL's round() goes half to even,
        // the CPU reference (f32::round) half away from zero.
        v = floor(top * (1.0 - ty.z) + bottom * ty.z + 0.5) / 255.0;
    }
    let o = n * 3u * plane + y * p.size + x;
    output[o] = v.x;
    output[o + plane] = v.y;
    output[o + 2u * plane] = v.z;
}
