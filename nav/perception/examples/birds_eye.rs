//! Tracks an ETH/UCY recording (ground truth fed as detections), builds the
//! social and crowd graphs every frame and draws the bird's-eye view of one
//! frame. `cargo run -p sheepdog-perception --example birds_eye -- [FILE] [FRAME_INDEX] [OUT.png]`
//! (defaults: crowds_zara01.txt, frame 300, out/birds-eye.png).

use std::path::PathBuf;

use sheepdog_perception::draw::{draw_birds_eye, save_png, BirdsEyeView};
use sheepdog_perception::eth_ucy;
use sheepdog_perception::social_graph::{CrowdTracker, Person, SocialGraph, SocialGraphConfig};
use sheepdog_perception::tracking::{Detection, Tracker, TrackerConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let file = args.get(1).cloned().unwrap_or_else(|| "crowds_zara01.txt".into());
    let at: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let out = PathBuf::from(args.get(3).cloned().unwrap_or_else(|| "out/birds-eye.png".into()));
    let rec = eth_ucy::load(&sheepdog_perception::shared::shared_path(&format!("data/eth-ucy/{file}")))?;
    let cfg = SocialGraphConfig::default();
    let mut tracker = Tracker::new(TrackerConfig::default());
    let mut crowds = CrowdTracker::new(cfg.clone());
    for (k, (&frame, people)) in rec.frames.iter().enumerate() {
        let t = frame as f64 / eth_ucy::FRAME_STEP as f64 * eth_ucy::FRAME_DT_S;
        let dets: Vec<Detection> =
            people.values().map(|&p| Detection { position_world: Some(p), ..Default::default() }).collect();
        tracker.update(&dets, t);
        let nodes: Vec<Person> = tracker
            .confirmed()
            .filter_map(|tr| tr.position_world().map(|p| Person { id: tr.id, position_world: p }))
            .collect();
        let graph = SocialGraph::build(&nodes, &cfg);
        let current = crowds.update(&graph, t).to_vec();
        if k == at {
            let mut view = BirdsEyeView::fit(&graph, 900, 600);
            view.draw_safe_edges = false;
            let img = draw_birds_eye(&graph, &current, &view);
            if let Some(dir) = out.parent() {
                std::fs::create_dir_all(dir)?;
            }
            save_png(&img, &out)?;
            println!(
                "frame {frame}: {} people, {} too-close pairs, {} crowds {:?}; wrote {}",
                graph.people.len(),
                graph.too_close_pairs().len(),
                current.len(),
                current.iter().map(|c| (c.id, c.weight, c.age_cycles)).collect::<Vec<_>>(),
                out.display()
            );
            return Ok(());
        }
    }
    Err(format!("{file} has fewer than {} frames", at + 1).into())
}
