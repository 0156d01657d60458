// NDT voxel scoring (Magnusson 2009 / PCL computeDerivatives): every scan
// point is moved by [R | t], looked up in the map's voxel hash table with
// its face neighbours (DIRECT7) or alone (DIRECT1), and each voxel found
// adds its score term, 6-gradient and 6x6 Hessian (upper triangle).
// `accumulate` runs a grid-stride loop over the points and writes each
// thread's 28 partial sums; `reduce` adds them per output (compensated),
// so no workgroup barrier is needed (expensive on software adapters).
// Mirrors engine::ndt::ndt_score_cpu.
//
// Output layout (28 floats): score, gradient[6], Hessian upper triangle
// row by row (00 01 02 03 04 05 11 12 ... 55).

struct Params {
    // rows of [R | t], t relative to the grid's origin voxel corner
    pose: array<vec4<f32>, 3>,
    // dR/da, three matrices of three rows
    d_rot: array<vec4<f32>, 9>,
    // d2R/dadb, six matrices (aa ab ac bb bc cc) of three rows
    d2_rot: array<vec4<f32>, 18>,
    // d1, d2, 1 / resolution, unused
    gauss: vec4<f32>,
    // points, neighbours (1 or 7), hash mask, longest probe
    counts: vec4<u32>,
    // accumulate threads, with_hessian, unused, unused
    run: vec4<u32>,
}

struct Voxel {
    mean: vec4<f32>,
    // inverse covariance xx xy xz yy
    icov_a: vec4<f32>,
    // inverse covariance yz zz, unused
    icov_b: vec4<f32>,
}

// (kx, ky, kz, voxel index), voxel -1 = empty slot
@group(0) @binding(0) var<storage, read> table: array<vec4<i32>>;
@group(0) @binding(1) var<storage, read> voxels: array<Voxel>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
// partial[k * threads + thread]
@group(0) @binding(3) var<storage, read_write> partial: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
@group(0) @binding(5) var<uniform> p: Params;

const OFFSETS = array<vec3<i32>, 7>(
    vec3<i32>(0, 0, 0), vec3<i32>(1, 0, 0), vec3<i32>(-1, 0, 0), vec3<i32>(0, 1, 0),
    vec3<i32>(0, -1, 0), vec3<i32>(0, 0, 1), vec3<i32>(0, 0, -1),
);

fn key_hash(k: vec3<i32>) -> u32 {
    return (bitcast<u32>(k.x) * 73856093u) ^ (bitcast<u32>(k.y) * 19349663u) ^ (bitcast<u32>(k.z) * 83492791u);
}

fn lookup(k: vec3<i32>) -> i32 {
    var h = key_hash(k) & p.counts.z;
    for (var probe = 0u; probe <= p.counts.w; probe++) {
        let e = table[h];
        if e.w < 0 {
            return -1;
        }
        if all(e.xyz == k) {
            return e.w;
        }
        h = (h + 1u) & p.counts.z;
    }
    return -1;
}

fn rows3(r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32>, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(r0.xyz, x), dot(r1.xyz, x), dot(r2.xyz, x));
}

fn d_rot(a: u32, x: vec3<f32>) -> vec3<f32> {
    return rows3(p.d_rot[a * 3u], p.d_rot[a * 3u + 1u], p.d_rot[a * 3u + 2u], x);
}

fn d2_rot(k: u32, x: vec3<f32>) -> vec3<f32> {
    return rows3(p.d2_rot[k * 3u], p.d2_rot[k * 3u + 1u], p.d2_rot[k * 3u + 2u], x);
}

fn sym_vec(a: vec4<f32>, b: vec4<f32>, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.x * x.x + a.y * x.y + a.z * x.z, a.y * x.x + a.w * x.y + b.x * x.z, a.z * x.x + b.x * x.y + b.y * x.z);
}

// Written out term by term (no private arrays, which software adapters
// keep in memory): the point Jacobian is [I | j3 j4 j5], its Hessian the
// h_kl (angle pairs); with C the voxel's inverse covariance and d the
// offset from its mean, a_k = (C d) . j_k and
// H_kl += f (-d2 a_k a_l + (C d) . h_kl + j_l . C j_k).
@compute @workgroup_size(64)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    var sg0 = vec4<f32>(0.0);
    var sg1 = vec4<f32>(0.0);
    var hacc0 = vec4<f32>(0.0);
    var hacc1 = vec4<f32>(0.0);
    var hacc2 = vec4<f32>(0.0);
    var hacc3 = vec4<f32>(0.0);
    var hacc4 = vec4<f32>(0.0);
    var hacc5 = vec4<f32>(0.0);
    let d1 = p.gauss.x;
    let d2 = p.gauss.y;
    let with_hessian = p.run.y != 0u;
    for (var i = gid.x; i < p.counts.x; i += p.run.x) {
        let x = points[i].xyz;
        let q = vec4<f32>(x, 1.0);
        let y = vec3<f32>(dot(p.pose[0], q), dot(p.pose[1], q), dot(p.pose[2], q));
        let j3 = d_rot(0u, x);
        let j4 = d_rot(1u, x);
        let j5 = d_rot(2u, x);
        var h33 = vec3<f32>(0.0);
        var h34 = vec3<f32>(0.0);
        var h35 = vec3<f32>(0.0);
        var h44 = vec3<f32>(0.0);
        var h45 = vec3<f32>(0.0);
        var h55 = vec3<f32>(0.0);
        if with_hessian {
            h33 = d2_rot(0u, x);
            h34 = d2_rot(1u, x);
            h35 = d2_rot(2u, x);
            h44 = d2_rot(3u, x);
            h45 = d2_rot(4u, x);
            h55 = d2_rot(5u, x);
        }
        let key = vec3<i32>(floor(y * p.gauss.z));
        for (var n = 0u; n < p.counts.y; n++) {
            let v = lookup(key + OFFSETS[n]);
            if v < 0 {
                continue;
            }
            let vox = voxels[v];
            let ca = vox.icov_a;
            let cb = vox.icov_b;
            let d = y - vox.mean.xyz;
            let cd = sym_vec(ca, cb, d);
            let e = exp(-d2 * dot(d, cd) * 0.5);
            let e2 = d2 * e;
            // PCL's guard against a numerically broken term (NaN fails both).
            if !(e2 >= 0.0 && e2 <= 1.0) {
                continue;
            }
            let f = d1 * e2;
            let a3 = dot(cd, j3);
            let a4 = dot(cd, j4);
            let a5 = dot(cd, j5);
            sg0 += vec4<f32>(-d1 * e, f * cd);
            sg1 += vec4<f32>(f * a3, f * a4, f * a5, 0.0);
            if with_hessian {
                let cj3 = sym_vec(ca, cb, j3);
                let cj4 = sym_vec(ca, cb, j4);
                let cj5 = sym_vec(ca, cb, j5);
                let ic00 = ca.x;
                let ic01 = ca.y;
                let ic02 = ca.z;
                let ic11 = ca.w;
                let ic12 = cb.x;
                let ic22 = cb.y;
                hacc0 += f * vec4<f32>(-d2 * cd.x * cd.x + ic00, -d2 * cd.x * cd.y + ic01, -d2 * cd.x * cd.z + ic02, -d2 * cd.x * a3 + cj3.x);
                hacc1 += f * vec4<f32>(-d2 * cd.x * a4 + cj4.x, -d2 * cd.x * a5 + cj5.x, -d2 * cd.y * cd.y + ic11, -d2 * cd.y * cd.z + ic12);
                hacc2 += f * vec4<f32>(-d2 * cd.y * a3 + cj3.y, -d2 * cd.y * a4 + cj4.y, -d2 * cd.y * a5 + cj5.y, -d2 * cd.z * cd.z + ic22);
                hacc3 += f * vec4<f32>(-d2 * cd.z * a3 + cj3.z, -d2 * cd.z * a4 + cj4.z, -d2 * cd.z * a5 + cj5.z, -d2 * a3 * a3 + dot(cd, h33) + dot(j3, cj3));
                hacc4 += f * vec4<f32>(-d2 * a3 * a4 + dot(cd, h34) + dot(j4, cj3), -d2 * a3 * a5 + dot(cd, h35) + dot(j5, cj3), -d2 * a4 * a4 + dot(cd, h44) + dot(j4, cj4), -d2 * a4 * a5 + dot(cd, h45) + dot(j5, cj4));
                hacc5 += f * vec4<f32>(-d2 * a5 * a5 + dot(cd, h55) + dot(j5, cj5), 0.0, 0.0, 0.0);
            }
        }
    }
    let t = p.run.x;
    let g = gid.x;
    partial[0u * t + g] = sg0.x;
    partial[1u * t + g] = sg0.y;
    partial[2u * t + g] = sg0.z;
    partial[3u * t + g] = sg0.w;
    partial[4u * t + g] = sg1.x;
    partial[5u * t + g] = sg1.y;
    partial[6u * t + g] = sg1.z;
    partial[7u * t + g] = hacc0.x;
    partial[8u * t + g] = hacc0.y;
    partial[9u * t + g] = hacc0.z;
    partial[10u * t + g] = hacc0.w;
    partial[11u * t + g] = hacc1.x;
    partial[12u * t + g] = hacc1.y;
    partial[13u * t + g] = hacc1.z;
    partial[14u * t + g] = hacc1.w;
    partial[15u * t + g] = hacc2.x;
    partial[16u * t + g] = hacc2.y;
    partial[17u * t + g] = hacc2.z;
    partial[18u * t + g] = hacc2.w;
    partial[19u * t + g] = hacc3.x;
    partial[20u * t + g] = hacc3.y;
    partial[21u * t + g] = hacc3.z;
    partial[22u * t + g] = hacc3.w;
    partial[23u * t + g] = hacc4.x;
    partial[24u * t + g] = hacc4.y;
    partial[25u * t + g] = hacc4.z;
    partial[26u * t + g] = hacc4.w;
    partial[27u * t + g] = hacc5.x;
}

// One thread per output: a compensated (Kahan) sum over the partials.
@compute @workgroup_size(32)
fn reduce(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if k >= 28u {
        return;
    }
    let threads = p.run.x;
    var sum = 0.0;
    var c = 0.0;
    for (var t = 0u; t < threads; t++) {
        let yv = partial[k * threads + t] - c;
        let s = sum + yv;
        c = (s - sum) - yv;
        sum = s;
    }
    out[k] = sum;
}
