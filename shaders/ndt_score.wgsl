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

fn mat_vec(base: u32, which: u32, x: vec3<f32>) -> vec3<f32> {
    // base 0: d_rot, 1: d2_rot
    if base == 0u {
        return vec3<f32>(dot(p.d_rot[which * 3u].xyz, x), dot(p.d_rot[which * 3u + 1u].xyz, x), dot(p.d_rot[which * 3u + 2u].xyz, x));
    }
    return vec3<f32>(dot(p.d2_rot[which * 3u].xyz, x), dot(p.d2_rot[which * 3u + 1u].xyz, x), dot(p.d2_rot[which * 3u + 2u].xyz, x));
}

fn sym_vec(a: vec4<f32>, b: vec4<f32>, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.x * x.x + a.y * x.y + a.z * x.z, a.y * x.x + a.w * x.y + b.x * x.z, a.z * x.x + b.x * x.y + b.y * x.z);
}

// Index of the angle pair (a, b), a <= b, in d2_rot.
fn pair(a: u32, b: u32) -> u32 {
    return a * 3u - (a * (a + 1u)) / 2u + b;
}

@compute @workgroup_size(64)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    var acc: array<f32, 28>;
    for (var k = 0u; k < 28u; k++) {
        acc[k] = 0.0;
    }
    let d1 = p.gauss.x;
    let d2 = p.gauss.y;
    let with_hessian = p.run.y != 0u;
    for (var i = gid.x; i < p.counts.x; i += p.run.x) {
        let x = points[i].xyz;
        let q = vec4<f32>(x, 1.0);
        let y = vec3<f32>(dot(p.pose[0], q), dot(p.pose[1], q), dot(p.pose[2], q));
        var j: array<vec3<f32>, 6>;
        j[0] = vec3<f32>(1.0, 0.0, 0.0);
        j[1] = vec3<f32>(0.0, 1.0, 0.0);
        j[2] = vec3<f32>(0.0, 0.0, 1.0);
        j[3] = mat_vec(0u, 0u, x);
        j[4] = mat_vec(0u, 1u, x);
        j[5] = mat_vec(0u, 2u, x);
        let key = vec3<i32>(floor(y * p.gauss.z));
        for (var n = 0u; n < p.counts.y; n++) {
            let v = lookup(key + OFFSETS[n]);
            if v < 0 {
                continue;
            }
            let vox = voxels[v];
            let d = y - vox.mean.xyz;
            let cd = sym_vec(vox.icov_a, vox.icov_b, d);
            let e = exp(-d2 * dot(d, cd) * 0.5);
            let e2 = d2 * e;
            // PCL's guard against a numerically broken term (NaN fails both).
            if !(e2 >= 0.0 && e2 <= 1.0) {
                continue;
            }
            acc[0] += -d1 * e;
            let f = d1 * e2;
            var cj: array<vec3<f32>, 6>;
            var a: array<f32, 6>;
            for (var k = 0u; k < 6u; k++) {
                cj[k] = sym_vec(vox.icov_a, vox.icov_b, j[k]);
                a[k] = dot(d, cj[k]);
                acc[1u + k] += f * a[k];
            }
            if !with_hessian {
                continue;
            }
            var h = 7u;
            for (var k = 0u; k < 6u; k++) {
                for (var l = k; l < 6u; l++) {
                    var point_h = 0.0;
                    if k >= 3u && l >= 3u {
                        point_h = dot(cd, mat_vec(1u, pair(k - 3u, l - 3u), x));
                    }
                    acc[h] += f * (-d2 * a[k] * a[l] + point_h + dot(j[l], cj[k]));
                    h++;
                }
            }
        }
    }
    for (var k = 0u; k < 28u; k++) {
        partial[k * p.run.x + gid.x] = acc[k];
    }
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
