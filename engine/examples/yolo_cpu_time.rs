// Experiment (not committed): YOLOv8n per-run wall and process CPU time.
use std::time::Instant;
use sheepdog_engine::{BackendKind, DetectConfig, Detector, Device};

fn cpu_secs() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

fn main() {
    let kind: BackendKind = std::env::args().nth(1).unwrap_or("gpu".into()).parse().unwrap();
    let runs: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let dev = Device::new(kind).unwrap();
    let det = Detector::load_yolov8(dev.clone(), std::path::Path::new("../shared/models/yolov8n-coco.safetensors"), DetectConfig::default()).unwrap();
    let g = det.network_graph(1).unwrap();
    let mut c = dev.compile(&g).unwrap();
    let x = vec![0.5f32; 3 * 640 * 640];
    c.run(&[bytemuck::cast_slice(&x)]).unwrap();
    let (c0, t0) = (cpu_secs(), Instant::now());
    for _ in 0..runs {
        c.run(&[bytemuck::cast_slice(&x)]).unwrap();
    }
    let (cpu, wall) = ((cpu_secs() - c0) / runs as f64, t0.elapsed().as_secs_f64() / runs as f64);
    if let sheepdog_engine::CompiledGraph::Gpu(gg) = &mut c {
        if std::env::var_os("PROFILE").is_some() {
            let mut prof = gg.profile(&[bytemuck::cast_slice(&x)]).unwrap();
            let mut by_op = std::collections::BTreeMap::new();
            for (_, op, t) in &prof { *by_op.entry(*op).or_insert(0.0) += t.as_secs_f64() * 1e3; }
            println!("{by_op:?}");
            prof.sort_by(|a, b| b.2.cmp(&a.2));
            for (l, op, t) in prof.iter().take(15) { println!("{:8.1} ms {op} {l}", t.as_secs_f64() * 1e3); }
        }
    }
    println!("{kind:?}: wall {:.0} ms, cpu {:.0} ms per run (-> ~{:.0} ms on 2 idle cores)", wall * 1e3, cpu * 1e3, cpu * 1e3 / 2.0);
}

#[allow(dead_code)]
fn profile() {}
