// Experiment (not committed): GEMM kernel variants on the current adapter.
use std::time::Instant;
use sheepdog_engine::gpu::GpuContext;

fn run(ctx: &GpuContext, name: &str, src: &str, m: usize, n: usize, k: usize, wg: (u32, u32, u32)) {
    let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Wgsl(src.into()) });
    let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor { label: None, layout: None, module: &module, entry_point: Some("main"), compilation_options: Default::default(), cache: None });
    let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
    let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
    let ab = ctx.storage_buffer_init("a", bytemuck::cast_slice(&a));
    let bb = ctx.storage_buffer_init("b", bytemuck::cast_slice(&b));
    let cb = ctx.storage_buffer("c", (m * n * 4) as u64);
    let pb = ctx.uniform_buffer("p", &[m as u32, n as u32, k as u32, 0]);
    let bg = ctx.bind_group(&pipeline, "bg", &[&ab, &bb, &cb, &pb]);
    let mut times = vec![];
    let cpu0 = cpu_secs();
    for i in 0..4 {
        let t = Instant::now();
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.dispatch_workgroups(wg.0, wg.1, wg.2);
        }
        ctx.submit_and_read(enc, &[(&cb, 16)]).unwrap();
        if i > 0 { times.push(t.elapsed().as_secs_f64()); }
    }
    let cpu = (cpu_secs() - cpu0) / 4.0;
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let t = times[times.len() / 2];
    println!("{name:<30} {:8.2} ms {:6.2} GFLOP/s   per-cpu-second {:6.2} GFLOP", t * 1e3, 2.0 * (m * n * k) as f64 / t / 1e9, 2.0 * (m * n * k) as f64 / cpu / 1e9);
}

fn main() {
    let ctx = GpuContext::new().unwrap();
    let (m, n, k) = (1024usize, 1024usize, 1024usize);
    let base = include_str!("../../shaders/gemm.wgsl");
    run(&ctx, "4x4 wg64", base, m, n, k, (((n / 4) as u32).div_ceil(64), (m / 4) as u32, 1));
    for (name, src, wgx, rows, cols, wgsize) in variants() {
        let src = src.replace("WG", &wgsize.to_string());
        run(&ctx, name, &src, m, n, k, (((n / cols) as u32).div_ceil(wgx), (m / rows) as u32, 1));
    }
}

fn variants() -> Vec<(&'static str, String, u32, usize, usize, u32)> {
    let head = "struct Params { m: u32, n: u32, k: u32, _pad: u32, }
@group(0) @binding(0) var<storage, read> a_t: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> c: array<vec4<f32>>;
@group(0) @binding(3) var<uniform> p: Params;
";
    // 4 rows x 8 cols: two B vec4 per k.
    let v48 = format!("{head}
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {{
    let n4 = p.n / 4u; let m4 = p.m / 4u;
    let col = gid.x * 2u; let row4 = gid.y;
    if col >= n4 {{ return; }}
    var c0 = vec4<f32>(0.0); var c1 = vec4<f32>(0.0); var c2 = vec4<f32>(0.0); var c3 = vec4<f32>(0.0);
    var d0 = vec4<f32>(0.0); var d1 = vec4<f32>(0.0); var d2 = vec4<f32>(0.0); var d3 = vec4<f32>(0.0);
    var ai = row4; var bi = col;
    for (var k = 0u; k < p.k; k++) {{
        let a = a_t[ai]; let b0 = b[bi]; let b1 = b[bi + 1u];
        ai += m4; bi += n4;
        c0 += a.x * b0; c1 += a.y * b0; c2 += a.z * b0; c3 += a.w * b0;
        d0 += a.x * b1; d1 += a.y * b1; d2 += a.z * b1; d3 += a.w * b1;
    }}
    let r = row4 * 4u;
    c[(r + 0u) * n4 + col] = c0; c[(r + 1u) * n4 + col] = c1; c[(r + 2u) * n4 + col] = c2; c[(r + 3u) * n4 + col] = c3;
    c[(r + 0u) * n4 + col + 1u] = d0; c[(r + 1u) * n4 + col + 1u] = d1; c[(r + 2u) * n4 + col + 1u] = d2; c[(r + 3u) * n4 + col + 1u] = d3;
}}");
    // 8 rows x 4 cols: two A vec4 per k.
    let v84 = format!("{head}
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {{
    let n4 = p.n / 4u; let m4 = p.m / 4u;
    let col = gid.x; let row8 = gid.y;
    if col >= n4 {{ return; }}
    var c0 = vec4<f32>(0.0); var c1 = vec4<f32>(0.0); var c2 = vec4<f32>(0.0); var c3 = vec4<f32>(0.0);
    var d0 = vec4<f32>(0.0); var d1 = vec4<f32>(0.0); var d2 = vec4<f32>(0.0); var d3 = vec4<f32>(0.0);
    var ai = row8 * 2u; var bi = col;
    for (var k = 0u; k < p.k; k++) {{
        let a = a_t[ai]; let a2 = a_t[ai + 1u]; let bv = b[bi];
        ai += m4; bi += n4;
        c0 += a.x * bv; c1 += a.y * bv; c2 += a.z * bv; c3 += a.w * bv;
        d0 += a2.x * bv; d1 += a2.y * bv; d2 += a2.z * bv; d3 += a2.w * bv;
    }}
    let r = row8 * 8u;
    c[(r + 0u) * n4 + col] = c0; c[(r + 1u) * n4 + col] = c1; c[(r + 2u) * n4 + col] = c2; c[(r + 3u) * n4 + col] = c3;
    c[(r + 4u) * n4 + col] = d0; c[(r + 5u) * n4 + col] = d1; c[(r + 6u) * n4 + col] = d2; c[(r + 7u) * n4 + col] = d3;
}}");
    // 4x4, incrementing indices, k unrolled by 2
    let v44u = format!("{head}
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {{
    let n4 = p.n / 4u; let m4 = p.m / 4u;
    let col = gid.x; let row4 = gid.y;
    if col >= n4 {{ return; }}
    var c0 = vec4<f32>(0.0); var c1 = vec4<f32>(0.0); var c2 = vec4<f32>(0.0); var c3 = vec4<f32>(0.0);
    var ai = row4; var bi = col;
    for (var k = 0u; k < p.k; k += 2u) {{
        let a = a_t[ai]; let bv = b[bi];
        let a2 = a_t[ai + m4]; let bv2 = b[bi + n4];
        ai += 2u * m4; bi += 2u * n4;
        c0 += a.x * bv; c1 += a.y * bv; c2 += a.z * bv; c3 += a.w * bv;
        c0 += a2.x * bv2; c1 += a2.y * bv2; c2 += a2.z * bv2; c3 += a2.w * bv2;
    }}
    let r = row4 * 4u;
    c[(r + 0u) * n4 + col] = c0; c[(r + 1u) * n4 + col] = c1; c[(r + 2u) * n4 + col] = c2; c[(r + 3u) * n4 + col] = c3;
}}");
    let _ = (v48, v84, v44u);
    vec![
        ("g 16x4 u1 wg64", gen(4, 1, 1), 64, 16, 4, 64),
        ("g 4x16 u1 wg64", gen(1, 4, 1), 64, 4, 16, 64),
        ("g 8x8 u1 wg64", gen(2, 2, 1), 64, 8, 8, 64),
        ("g 8x16 u1 wg64", gen(2, 4, 1), 64, 8, 16, 64),
        ("g 16x8 u1 wg64", gen(4, 2, 1), 64, 16, 8, 64),
        ("g 16x4 u2 wg64", gen(4, 1, 2), 64, 16, 4, 64),
    ]
}
fn _old() -> Vec<(&'static str, String, u32, usize, usize, u32)> { let (v48, v84, v44u) = (String::new(), String::new(), String::new());
    vec![
        ("4x8 wg64", v48.clone(), 64, 4, 8, 64),
        ("4x8 wg16", v48.clone(), 16, 4, 8, 16),
        ("8x4 wg64", v84.clone(), 64, 8, 4, 64),
        ("8x4 wg8", v84, 8, 8, 4, 8),
        ("4x4u2 wg64", v44u.clone(), 64, 4, 4, 64),
        ("4x4u2 wg256", v44u, 256, 4, 4, 256),
    ]
}

fn gen(rows4: usize, cols4: usize, unroll: usize) -> String {
    // rows4 vec4-rows of A (4*rows4 rows), cols4 vec4-cols of B.
    let mut s = String::from("struct Params { m: u32, n: u32, k: u32, _pad: u32, }
@group(0) @binding(0) var<storage, read> a_t: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> c: array<vec4<f32>>;
@group(0) @binding(3) var<uniform> p: Params;
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n4 = p.n / 4u; let m4 = p.m / 4u;
");
    s += &format!("    let col = gid.x * {cols4}u; let rb = gid.y * {rows4}u;\n    if col >= n4 {{ return; }}\n");
    for r in 0..rows4 * 4 { for cc in 0..cols4 { s += &format!("    var acc{r}_{cc} = vec4<f32>(0.0);\n"); } }
    s += "    var ai = rb; var bi = col;\n";
    s += &format!("    for (var k = 0u; k < p.k; k += {unroll}u) {{\n");
    for u in 0..unroll {
        for r in 0..rows4 { s += &format!("        let a{u}_{r} = a_t[ai + {r}u + {u}u * m4];\n"); }
        for cc in 0..cols4 { s += &format!("        let b{u}_{cc} = b[bi + {cc}u + {u}u * n4];\n"); }
        for r in 0..rows4 * 4 { for cc in 0..cols4 {
            let comp = ["x","y","z","w"][r % 4];
            s += &format!("        acc{r}_{cc} += a{u}_{}.{comp} * b{u}_{cc};\n", r / 4);
        } }
    }
    s += &format!("        ai += {unroll}u * m4; bi += {unroll}u * n4;\n    }}\n");
    for r in 0..rows4 * 4 { for cc in 0..cols4 { s += &format!("    c[(rb * 4u + {r}u) * n4 + col + {cc}u] = acc{r}_{cc};\n"); } }
    s += "}\n";
    s
}

fn cpu_secs() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
