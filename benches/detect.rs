//! `cargo bench --bench detect`: the same code as `sheepdog bench detect`,
//! YOLOv8n 640x640 batch 1 on every available backend; prints the table and
//! writes `benches/results/detect-<backend>.json` (one JSON object per line).

use std::io::Write;

use sheepdog_engine::bench::{bench_detect, BenchRow};
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::{BackendKind, Device};

fn main() {
    let model = shared_file("models/yolov8n-coco.safetensors");
    let runs = std::env::var("SHEEPDOG_BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(10);
    println!("{}", BenchRow::table_header());
    for kind in [BackendKind::Gpu, BackendKind::Cpu] {
        let device = match Device::new(kind) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("skipping {kind:?}: {e}");
                continue;
            }
        };
        let row = match bench_detect(&device, &model, 640, 1, runs, &|_| {}) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{kind:?}: {e}");
                std::process::exit(1);
            }
        };
        println!("{}", row.table_line());
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/results");
        let path = dir.join(format!("detect-{}.json", row.backend));
        let written = std::fs::create_dir_all(&dir)
            .and_then(|_| std::fs::File::create(&path))
            .and_then(|mut f| writeln!(f, "{}", serde_json::to_string(&row).unwrap_or_default()));
        if let Err(e) = written {
            eprintln!("{}: {e}", path.display());
        }
    }
}
