//! YOLOv8n against the shared goldens (an independent float64
//! reimplementation), on both backends: the raw 1x84x8400 output within
//! 1e-3 relative L2 and 1e-2 absolute, and every reference detection
//! matched by one of the same class with IoU >= 0.95 and score within 0.01.

#[path = "../engine/tests/common/mod.rs"]
mod common;

use std::path::Path;

use serde::Deserialize;
use sheepdog_engine::detect::{iou, resolve_model};
use sheepdog_engine::metrics::{max_abs, rel_l2};
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::weights::VarBuilder;
use sheepdog_engine::{BackendKind, DetectConfig, Detector};

#[derive(Deserialize)]
struct GoldenDetections {
    detections: Vec<GoldenDetection>,
}

#[derive(Deserialize)]
struct GoldenDetection {
    class_id: usize,
    score: f32,
    box_xyxy: [f32; 4],
}

fn detector(kind: BackendKind) -> Detector {
    let model = resolve_model(&shared_file("models/yolov8n-coco.safetensors").to_string_lossy(), None).expect("model");
    Detector::load_yolov8(common::device(kind), &model, DetectConfig::default()).expect("load yolov8n")
}

/// The golden network input PNG as a 1x3x640x640 tensor in [0, 1].
fn golden_input(name: &str) -> Vec<f32> {
    let img = image::open(shared_file(&format!("golden/yolov8n-{name}-input640.png"))).expect("golden png").to_rgb8();
    let (w, h) = img.dimensions();
    let mut x = vec![0.0f32; 3 * (w * h) as usize];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            x[c * (w * h) as usize + i] = p[c] as f32 / 255.0;
        }
    }
    x
}

fn golden_output(name: &str) -> Vec<f32> {
    let vb = VarBuilder::from_safetensors(&shared_file(&format!("golden/yolov8n-{name}-output.safetensors"))).expect("golden output");
    let t = vb.get("output", &[Some(1), Some(84), Some(8400)]).expect("output tensor");
    t.data.as_ref().clone()
}

fn check_raw(kind: BackendKind, name: &str) {
    let det = detector(kind);
    let graph = det.network_graph(1).expect("graph");
    let mut compiled = det.device().compile(&graph).expect("compile");
    let x = golden_input(name);
    let out = compiled.run(&[bytemuck::cast_slice(&x)]).expect("run").remove(0);
    let want = golden_output(name);
    let (rel, abs) = (rel_l2(&out, &want), max_abs(&out, &want));
    eprintln!("{name} on {}: rel L2 {rel:.2e}, max abs {abs:.2e}", det.device().adapter_name());
    assert!(rel < 1e-3, "relative L2 {rel}");
    assert!(abs < 1e-2, "max abs {abs}");
}

fn check_detections(kind: BackendKind, names: &[&str]) {
    let mut det = detector(kind);
    let images: Vec<image::RgbaImage> =
        names.iter().map(|n| image::open(shared_file(&format!("images/{n}.jpg"))).expect("image").to_rgba8()).collect();
    // All images in one batch, one submission, as the robot's cameras run.
    let refs: Vec<&image::RgbaImage> = images.iter().collect();
    let results = det.detect(&refs).expect("detect");
    for (name, got) in names.iter().zip(&results) {
        let text = std::fs::read_to_string(shared_file(&format!("golden/yolov8n-{name}-detections.json"))).expect("json");
        let golden: GoldenDetections = serde_json::from_str(&text).expect("golden json");
        for r in &golden.detections {
            let best = got
                .iter()
                .filter(|d| d.class_id == r.class_id)
                .map(|d| (iou(&d.box_xyxy, &r.box_xyxy), d.score))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let Some((best_iou, score)) = best else { panic!("{name}: no detection of class {} for {:?}", r.class_id, r.box_xyxy) };
            assert!(best_iou >= 0.95, "{name}: class {} {:?} best IoU {best_iou}", r.class_id, r.box_xyxy);
            assert!((score - r.score).abs() <= 0.01, "{name}: class {} score {score} vs {}", r.class_id, r.score);
        }
        assert_eq!(got.len(), golden.detections.len(), "{name}: {got:?}");
    }
}

macro_rules! golden_suite {
    ($name:ident, $kind:expr) => {
        mod $name {
            use super::*;
            #[test]
            fn raw_output_bus() {
                check_raw($kind, "bus");
            }
            #[test]
            fn raw_output_zidane() {
                check_raw($kind, "zidane");
            }
            #[test]
            fn detections_bus_and_zidane_in_one_batch() {
                check_detections($kind, &["bus", "zidane"]);
            }
        }
    };
}

golden_suite!(gpu, BackendKind::Gpu);
golden_suite!(cpu, BackendKind::Cpu);

#[test]
fn unknown_model_error_lists_where_it_looked() {
    let err = resolve_model("no-such-model.safetensors", Some(Path::new("/nonexistent-models"))).unwrap_err().to_string();
    assert!(err.contains("/nonexistent-models/no-such-model.safetensors"), "{err}");
}
