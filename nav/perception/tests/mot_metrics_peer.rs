//! The MOT metrics against their reference implementations (py-motmetrics for
//! CLEAR MOT and IDF1, TrackEval for HOTA, `benches/peers/mot_metrics_peer.py`)
//! on the real PETS 2009 S2.L1 annotations with a corrupted copy as the
//! tracker: jittered and resized boxes, misses, ID switches, merged IDs, false
//! positives, and boxes on the ignored regions. Runs where python3 has both
//! packages (scripts/install-deps.sh installs them; in CI their absence fails).

use std::process::Command;

use rand::{rngs::StdRng, Rng, SeedableRng};
use sheepdog_perception::geometry::BoxXyxy;
use sheepdog_perception::mot_metrics::{evaluate_boxes, format_mot_challenge, load_mot_challenge, MotRow};
use sheepdog_perception::shared::shared_path;

fn peer_available() -> bool {
    let ok = Command::new("python3").args(["-c", "import motmetrics, trackeval"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(ok || std::env::var_os("CI").is_none(), "CI: python3 with motmetrics and trackeval must be installed (scripts/install-deps.sh)");
    ok
}

/// A tracker's output made from the ground truth with every kind of error.
fn corrupted(gt: &[MotRow], seed: u64) -> Vec<MotRow> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut fp_id = 1000;
    for r in gt {
        if rng.gen_bool(0.08) {
            continue; // missed
        }
        // Late in the sequence some people get a new ID and two swap theirs
        // (IDs stay unique within a frame, as both references require).
        let id = match (r.id, r.frame) {
            (id, f) if f > 90 && id % 3 == 0 => id + 100,
            (2, f) if f > 150 => 5,
            (5, f) if f > 150 => 2,
            (id, _) => id,
        };
        let b = r.box_px;
        let s = 1.0 + rng.gen_range(-0.15..0.15);
        let (dx, dy) = (rng.gen_range(-0.2..0.2) * b.width(), rng.gen_range(-0.1..0.1) * b.height());
        let c = b.center();
        let (hw, hh) = (0.5 * b.width() * s, 0.5 * b.height() * s);
        out.push(MotRow { id, box_px: BoxXyxy::new(c.x + dx - hw, c.y + dy - hh, c.x + dx + hw, c.y + dy + hh), ignored: false, ..*r });
        if rng.gen_bool(0.05) {
            let (x, y) = (rng.gen_range(0.0..700.0), rng.gen_range(0.0..500.0));
            fp_id += 1;
            out.push(MotRow { frame: r.frame, id: fp_id, box_px: BoxXyxy::new(x, y, x + 30.0, y + 75.0), ignored: false });
        }
    }
    out
}

#[test]
fn metrics_match_py_motmetrics_and_trackeval_on_pets_s2l1() {
    if !peer_available() {
        eprintln!("SKIPPED: python3 with `motmetrics` and `trackeval` is not installed (bash scripts/install-deps.sh)");
        return;
    }
    let gt_path = shared_path("data/vtest/gt.txt");
    let gt = load_mot_challenge(&gt_path).unwrap_or_else(|e| panic!("{}: {e}", gt_path.display()));
    assert!(gt.iter().any(|r| r.ignored), "the annotation has ignored regions");
    let dir = std::env::temp_dir().join(format!("sheepdog-mot-peer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for seed in [1, 2] {
        let hyp = corrupted(&gt, seed);
        let hyp_path = dir.join(format!("hyp{seed}.txt"));
        std::fs::write(&hyp_path, format_mot_challenge(&hyp)).unwrap();
        // Score what the peer reads (the file's 3-decimal boxes).
        let hyp = load_mot_challenge(&hyp_path).unwrap();
        let ours = evaluate_boxes(&gt, &hyp, None);
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../benches/peers/mot_metrics_peer.py");
        let out = Command::new("python3").arg(script).arg(&gt_path).arg(&hyp_path).output().unwrap();
        let peer: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("peer: {e}: {}", String::from_utf8_lossy(&out.stderr)));
        assert!(peer.get("error").is_none(), "{peer}");
        let f = |k: &str| peer[k].as_f64().unwrap_or_else(|| panic!("peer has no {k}: {peer}"));
        let pairs = [
            ("mota", ours.mota),
            ("motp", ours.motp),
            ("idf1", ours.idf1),
            ("recall", ours.recall),
            ("precision", ours.precision),
            ("hota", ours.hota),
            ("deta", ours.deta),
            ("assa", ours.assa),
            ("num_switches", ours.id_switches as f64),
            ("num_misses", ours.clear.misses as f64),
            ("num_false_positives", ours.clear.false_positives as f64),
            ("idtp", ours.identity.idtp as f64),
            ("frames", ours.frames as f64),
        ];
        let wrong: Vec<String> = pairs.iter().filter(|(k, v)| (f(k) - v).abs() >= 1e-9).map(|(k, v)| format!("{k}: ours {v}, peer {}", f(k))).collect();
        assert!(wrong.is_empty(), "seed {seed}: {wrong:?}");
        // The corruption is strong enough to exercise every term.
        assert!(ours.id_switches >= 3 && ours.clear.false_positives > 20 && ours.clear.misses > 50, "{ours:?}");
        assert!(ours.mota < 0.9 && ours.idf1 < 0.9 && ours.hota < 0.8, "{ours:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
