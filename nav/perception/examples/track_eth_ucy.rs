//! The tracker on ETH/UCY ground truth fed as noisy detections (the scenario
//! test's protocol), with an optional JSON `TrackerConfig`; `--write` records
//! the figures in benches/results/nav-track-eth-ucy.json.
//! `cargo run -p sheepdog-perception --example track_eth_ucy -- ['<TrackerConfig JSON>'] [--write]`

#[path = "../tests/common/mod.rs"]
mod common;

use sheepdog_perception::tracking::TrackerConfig;

fn main() {
    let cfg: TrackerConfig =
        match std::env::args().nth(1).filter(|a| a != "--write").map(|j| serde_json::from_str(&j)).transpose() {
            Ok(c) => c.unwrap_or_default(),
            Err(e) => {
                eprintln!("bad tracker config JSON: {e}");
                std::process::exit(2);
            }
        };
    let mut rows = serde_json::Map::new();
    for (file, seed) in [("crowds_zara01.txt", 1), ("biwi_hotel.txt", 2), ("students003.txt", 3)] {
        let s = common::run_eth_ucy(file, seed, &cfg);
        println!(
            "{file}: {} track-frames, {} switches ({:.3} per 100), coverage {:.3}",
            s.track_frames(),
            s.switches(),
            s.switches_per_100(),
            s.coverage()
        );
        rows.insert(
            file.to_string(),
            serde_json::json!({
                "track_frames": s.track_frames(),
                "id_switches": s.switches(),
                "id_switches_per_100": s.switches_per_100(),
                "coverage": s.coverage(),
            }),
        );
    }
    if std::env::args().any(|a| a == "--write") {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benches/results/nav-track-eth-ucy.json");
        let json = serde_json::json!({
            "protocol": "ETH/UCY ground truth as world detections, 5 cm noise, 5 % missed, 2.5 fps; default TrackerConfig",
            "files": rows,
        });
        match std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap_or_default() + "\n") {
            Ok(()) => println!("wrote {}", path.display()),
            Err(e) => eprintln!("cannot write {}: {e}", path.display()),
        }
    }
}
