//! `cargo bench --bench detect`: the same code as `sheepdog bench detect`
//! and `sheepdog bench embed`, on every available backend: YOLOv8n at 640
//! (batch 1 and the four cameras), Yolo-FastestV2 at 352 and OSNet on 16
//! crops (with onnxruntime and OpenVINO beside them when they are installed,
//! alternated with ours over `SHEEPDOG_BENCH_ROUNDS` rounds).
//! Prints the table and writes `benches/results/engine-<backend>.json`
//! (one JSON object per row).

use std::io::Write;

use sheepdog_engine::bench::{bench_detect, bench_embed, BenchRow};
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::{BackendKind, Device};

fn main() {
    let runs = std::env::var("SHEEPDOG_BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(10);
    // Ours and the peers (onnxruntime, OpenVINO) alternated this many times.
    let rounds = std::env::var("SHEEPDOG_BENCH_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    let yolo = shared_file("models/yolov8n-coco.safetensors");
    let fastest = shared_file("models/yolo-fastestv2-coco.onnx");
    let osnet = shared_file("models/osnet_x0_25_msmt17.onnx");
    println!("{}", BenchRow::table_header());
    for kind in [BackendKind::Gpu, BackendKind::Cpu] {
        let device = match Device::new(kind) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("skipping {kind:?}: {e}");
                continue;
            }
        };
        let none = |_| {};
        let rows = [
            bench_detect(&device, &yolo, 640, 1, runs, rounds, true, &none),
            bench_detect(&device, &yolo, 640, 4, runs.div_ceil(2), rounds, true, &none),
            bench_detect(&device, &fastest, 352, 1, runs, rounds, true, &none),
            bench_embed(&device, &osnet, 16, runs, rounds, true, &none),
        ];
        let mut lines = Vec::new();
        for r in rows {
            match r {
                Ok(row) => {
                    println!("{}", row.table_line());
                    lines.push(serde_json::to_string(&row).unwrap_or_default());
                }
                Err(e) => {
                    eprintln!("{kind:?}: {e}");
                    std::process::exit(1);
                }
            }
        }
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/results");
        let path = dir.join(format!("engine-{}.json", device.backend_name()));
        let written = std::fs::create_dir_all(&dir).and_then(|_| std::fs::File::create(&path)).and_then(|mut f| writeln!(f, "{}", lines.join("\n")));
        if let Err(e) = written {
            eprintln!("{}: {e}", path.display());
        }
    }
}
