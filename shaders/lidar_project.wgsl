// LiDAR-to-camera projection: every point of a sweep into every camera at
// once (rigid camera_from_lidar, pinhole intrinsics with radial-tangential
// distortion k1 k2 k3 p1 p2). Each camera gets a depth image holding the
// nearest point's depth per pixel (atomicMin on the float's bits, which
// orders like the float for positive values; 0xFFFFFFFF = no point), and
// every detection box collects the depths of the points that fall inside
// it (appended through an atomic counter; at most `cap` per box).
// Mirrors engine::projection::project_cpu.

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

struct Params {
    points: u32, cameras: u32, boxes: u32, cap: u32,
}

@group(0) @binding(0) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> cameras: array<Camera>;
@group(0) @binding(2) var<storage, read> boxes: array<Box>;
@group(0) @binding(3) var<storage, read_write> depth: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> box_count: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> box_depth: array<f32>;
@group(0) @binding(6) var<uniform> p: Params;

// Fills the depth images with "no point" and zeroes the box counters.
@compute @workgroup_size(64)
fn clear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i < arrayLength(&depth) {
        atomicStore(&depth[i], 0xffffffffu);
    }
    if i < arrayLength(&box_count) {
        atomicStore(&box_count[i], 0u);
    }
}

@compute @workgroup_size(64)
fn project(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if i >= p.points {
        return;
    }
    let q = vec4<f32>(points[i].xyz, 1.0);
    for (var c = 0u; c < p.cameras; c++) {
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
        let pix = cam.o.x + u32(v) * u32(cam.e.z) + u32(u);
        atomicMin(&depth[pix], bitcast<u32>(z));
        for (var b = cam.o.y; b < cam.o.y + cam.o.z; b++) {
            let bb = boxes[b].b;
            if u >= bb.x && v >= bb.y && u < bb.z && v < bb.w {
                let slot = atomicAdd(&box_count[b], 1u);
                if slot < p.cap {
                    box_depth[b * p.cap + slot] = z;
                }
            }
        }
    }
}
