// LiDAR-to-camera projection: every point of a sweep into every camera at
// once (rigid camera_from_lidar, pinhole intrinsics with radial-tangential
// distortion k1 k2 k3 p1 p2). Every detection box collects the depths of
// the points that fall inside it (appended through an atomic counter; at
// most `cap` per box). When asked for (`with_depth`), each camera also gets
// a depth image holding the nearest point's depth per pixel.
// Mirrors engine::projection::project_cpu.
//
// Why the depth image is kept sparse: a sweep of 30,000 points touches
// about 2% of four 640x480 images, and on a software adapter clearing and
// reading back 1.2 Mpixel per sweep costs far more than the projection.
// So the image stores the bitwise NOT of the depth's bits and takes
// atomicMax: for positive floats the bits order like the value, so the
// largest NOT is the nearest point, and 0 (what wgpu zero-fills buffers
// with) means "no point". The first point to land on a pixel (the one that
// saw 0) appends the pixel to `touched`; `gather` then reads each touched
// pixel's final depth into the list and puts 0 back, so the image is empty
// again for the next sweep without ever being cleared as a whole.

struct Camera {
    // rows of camera_from_lidar (rotation | translation)
    r0: vec4<f32>,
    r1: vec4<f32>,
    r2: vec4<f32>,
    // fx, fy, cx, cy
    k: vec4<f32>,
    // k1, k2, p1, p2
    d: vec4<f32>,
    // k3, near, width, height (as floats)
    e: vec4<f32>,
    // depth image offset (pixels), first box, box count, unused
    o: vec4<u32>,
}

struct Box {
    // camera-pixel bounds x1, y1, x2, y2
    b: vec4<f32>,
}

// The rig's camera count, fixed per pipeline so the camera loop unrolls.
override CAMERAS: u32 = 4u;

struct Params {
    points: u32, cameras: u32, boxes: u32, cap: u32,
    // 1: build the depth images (and the touched list); 0: box depths only
    with_depth: u32, touched_cap: u32, gather_threads: u32, project_threads: u32,
}

@group(0) @binding(0) var<storage, read> points: array<vec4<f32>>;
// Uniform, not storage: measured faster on lavapipe (about 4.5 -> 3.3 ms
// for a 30,000-point sweep on a loaded machine), presumably because
// llvmpipe reads a storage element lane by lane. Sizes match MAX_CAMERAS
// and MAX_BOXES in engine/src/projection.rs.
@group(0) @binding(1) var<uniform> cameras: array<Camera, 8>;
@group(0) @binding(2) var<uniform> boxes: array<Box, 1024>;
// NOT of the nearest depth's bits per pixel, 0 = no point (see above)
@group(0) @binding(3) var<storage, read_write> depth: array<atomic<u32>>;
// [0]: touched pixels; [1 + b]: points inside box b (zeroed per call by the host)
@group(0) @binding(4) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> box_depth: array<f32>;
// per touched pixel: (pixel index, depth bits), the second filled by `gather`
@group(0) @binding(6) var<storage, read_write> touched: array<vec2<u32>>;
@group(0) @binding(7) var<uniform> p: Params;

@compute @workgroup_size(64)
fn project(@builtin(global_invocation_id) gid: vec3<u32>) {
    for (var i = gid.x; i < p.points; i += p.project_threads) {
        project_point(i);
    }
}

fn project_point(i: u32) {
    let q = vec4<f32>(points[i].xyz, 1.0);
    for (var c = 0u; c < CAMERAS; c++) {
        let cam = cameras[c];
        let z = dot(cam.r2, q);
        if z <= cam.e.y {
            continue;
        }
        let xn = dot(cam.r0, q) / z;
        let yn = dot(cam.r1, q) / z;
        let rr = xn * xn + yn * yn;
        let radial = 1.0 + rr * (cam.d.x + rr * (cam.d.y + rr * cam.e.x));
        let xd = xn * radial + 2.0 * cam.d.z * xn * yn + cam.d.w * (rr + 2.0 * xn * xn);
        let yd = yn * radial + cam.d.z * (rr + 2.0 * yn * yn) + 2.0 * cam.d.w * xn * yn;
        let u = cam.k.x * xd + cam.k.z;
        let v = cam.k.y * yd + cam.k.w;
        if u < 0.0 || v < 0.0 || u >= cam.e.z || v >= cam.e.w {
            continue;
        }
        if p.with_depth != 0u {
            let pix = cam.o.x + u32(v) * u32(cam.e.z) + u32(u);
            let old = atomicMax(&depth[pix], ~bitcast<u32>(z));
            if old == 0u {
                let t = atomicAdd(&counters[0], 1u);
                if t < p.touched_cap {
                    touched[t].x = pix;
                }
            }
        }
        for (var b = cam.o.y; b < cam.o.y + cam.o.z; b++) {
            let bb = boxes[b].b;
            if u >= bb.x && v >= bb.y && u < bb.z && v < bb.w {
                let slot = atomicAdd(&counters[1u + b], 1u);
                if slot < p.cap {
                    box_depth[b * p.cap + slot] = z;
                }
            }
        }
    }
}

// Reads every touched pixel's final depth and empties the pixel again
// (a grid-stride loop over however many pixels `project` touched).
@compute @workgroup_size(64)
fn gather(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = min(atomicLoad(&counters[0]), p.touched_cap);
    for (var t = gid.x; t < n; t += p.gather_threads) {
        let pix = touched[t].x;
        touched[t].y = ~atomicExchange(&depth[pix], 0u);
    }
}
