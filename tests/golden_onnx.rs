//! The ONNX models against onnxruntime's goldens on both backends:
//! Yolo-FastestV2's raw 605x95 output and OSNet x0.25 embeddings of the six
//! golden person crops (cosine >= 0.999) and their cosine matrix.

#[path = "../engine/tests/common/mod.rs"]
mod common;

use sheepdog_engine::metrics::{max_abs, rel_l2};
use sheepdog_engine::onnx::{import, ImportOptions, OnnxModel};
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::weights::VarBuilder;
use sheepdog_engine::BackendKind;

/// A PNG as planar RGB in [0, 1].
fn planar(rel: &str) -> (Vec<f32>, u32, u32) {
    let img = image::open(shared_file(rel)).expect("png").to_rgb8();
    let (w, h) = img.dimensions();
    let mut x = vec![0.0f32; 3 * (w * h) as usize];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            x[c * (w * h) as usize + i] = p[c] as f32 / 255.0;
        }
    }
    (x, w, h)
}

fn run_onnx(kind: BackendKind, model: &str, inputs: &[Vec<f32>], batch: Option<usize>) -> Vec<f32> {
    let m = OnnxModel::load(&shared_file(model)).expect("load onnx");
    let imported = import(&m, ImportOptions { batch }).expect("import");
    let mut compiled = common::device(kind).compile(&imported.graph).expect("compile");
    let joined: Vec<f32> = inputs.concat();
    compiled.run(&[bytemuck::cast_slice(&joined)]).expect("run").remove(0)
}

fn check_fastestv2_raw(kind: BackendKind, name: &str) {
    let (x, _, _) = planar(&format!("golden/fastestv2-{name}-input352.png"));
    let got = run_onnx(kind, "models/yolo-fastestv2-coco.onnx", &[x], None);
    let vb = VarBuilder::from_safetensors(&shared_file(&format!("golden/fastestv2-{name}-output.safetensors"))).expect("golden");
    let want = vb.get("output", &[Some(605), Some(95)]).expect("output").data;
    let (rel, abs) = (rel_l2(&got, &want), max_abs(&got, &want));
    eprintln!("fastestv2 {name}: rel L2 {rel:.2e}, max abs {abs:.2e}");
    assert!(rel < 1e-3 && abs < 1e-2, "rel {rel} abs {abs}");
}

const ROWS: [&str; 6] = ["bus-person0", "bus-person1", "bus-person2", "bus-person3", "zidane-person0", "zidane-person1"];

fn check_osnet(kind: BackendKind) {
    let mean = [0.485f32, 0.456, 0.406];
    let std = [0.229f32, 0.224, 0.225];
    let crops: Vec<Vec<f32>> = ROWS
        .iter()
        .map(|r| {
            let (mut x, w, h) = planar(&format!("golden/osnet-{r}.png"));
            let plane = (w * h) as usize;
            for c in 0..3 {
                for v in &mut x[c * plane..(c + 1) * plane] {
                    *v = (*v - mean[c]) / std[c];
                }
            }
            x
        })
        .collect();
    // All six crops as one batch of the graph.
    let got = run_onnx(kind, "models/osnet_x0_25_msmt17.onnx", &crops, Some(6));
    let vb = VarBuilder::from_safetensors(&shared_file("golden/osnet-embeddings.safetensors")).expect("golden");
    let want = vb.get("embeddings", &[Some(6), Some(512)]).expect("embeddings").data;
    let cos = |a: &[f32], b: &[f32]| {
        let dot: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64) * (*y as f64)).sum();
        let na: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
        let nb: f64 = b.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
        dot / (na * nb)
    };
    for (i, row) in ROWS.iter().enumerate() {
        let c = cos(&got[i * 512..(i + 1) * 512], &want[i * 512..(i + 1) * 512]);
        eprintln!("osnet {row}: cosine {c:.6}");
        assert!(c >= 0.999, "{row}: cosine {c}");
    }
    let want_cos = vb.get("cosine", &[Some(6), Some(6)]).expect("cosine").data;
    for i in 0..6 {
        for j in 0..6 {
            let c = cos(&got[i * 512..(i + 1) * 512], &got[j * 512..(j + 1) * 512]);
            assert!((c - want_cos[i * 6 + j] as f64).abs() < 2e-3, "cosine[{i}][{j}] {c} vs {}", want_cos[i * 6 + j]);
        }
    }
}

macro_rules! suite {
    ($name:ident, $kind:expr) => {
        mod $name {
            use super::*;
            #[test]
            fn fastestv2_raw_bus() {
                check_fastestv2_raw($kind, "bus");
            }
            #[test]
            fn fastestv2_raw_zidane() {
                check_fastestv2_raw($kind, "zidane");
            }
            #[test]
            fn osnet_embeddings_of_golden_crops() {
                check_osnet($kind);
            }
        }
    };
}

suite!(gpu, BackendKind::Gpu);
suite!(cpu, BackendKind::Cpu);

#[derive(serde::Deserialize)]
struct GoldenDetections {
    detections: Vec<GoldenDetection>,
}

#[derive(serde::Deserialize)]
struct GoldenDetection {
    class_id: usize,
    score: f32,
    box_xyxy: [f32; 4],
}

/// Every golden detection scoring at least `min_score` matched by one of the
/// same class; with `min_score` 0 the counts must agree too.
fn match_golden(name: &str, got: &[sheepdog_engine::Detection], min_iou: f32, score_tol: f32, min_score: f32) {
    use sheepdog_engine::detect::iou;
    let text = std::fs::read_to_string(shared_file(&format!("golden/fastestv2-{name}-detections.json"))).expect("json");
    let golden: GoldenDetections = serde_json::from_str(&text).expect("golden");
    for r in golden.detections.iter().filter(|r| r.score >= min_score) {
        let best = got.iter().filter(|d| d.class_id == r.class_id).map(|d| (iou(&d.box_xyxy, &r.box_xyxy), d.score)).max_by(|a, b| a.0.total_cmp(&b.0));
        let Some((best_iou, score)) = best else { panic!("{name}: nothing of class {} for {:?}: {got:?}", r.class_id, r.box_xyxy) };
        assert!(best_iou >= min_iou && (score - r.score).abs() <= score_tol, "{name}: class {} IoU {best_iou} score {score} vs {}", r.class_id, r.score);
    }
    if min_score == 0.0 {
        assert_eq!(got.len(), golden.detections.len(), "{name}: {got:?}");
    }
}

fn fastestv2(kind: BackendKind) -> sheepdog_engine::Detector {
    let det = sheepdog_engine::Detector::load(common::device(kind), &shared_file("models/yolo-fastestv2-coco.onnx"), Default::default()).expect("load");
    assert_eq!((det.config.size, det.config.conf_threshold, det.config.iou_threshold), (352, 0.3, 0.4));
    det
}

/// Decode, NMS and box mapping on the exact golden network inputs (both
/// images in one batch): every golden detection matched with IoU >= 0.95
/// and score within 0.01.
fn check_fastestv2_detections(kind: BackendKind) {
    use sheepdog_engine::graph::ImageSize;
    let mut det = fastestv2(kind);
    let (bus, _, _) = planar("golden/fastestv2-bus-input352.png");
    let (zidane, _, _) = planar("golden/fastestv2-zidane-input352.png");
    let sizes = [ImageSize { width: 810, height: 1080 }, ImageSize { width: 1280, height: 720 }];
    let results = det.detect_tensor(&[bus, zidane].concat(), &sizes).expect("detect");
    match_golden("bus", &results[0], 0.95, 0.01, 0.0);
    match_golden("zidane", &results[1], 0.95, 0.01, 0.0);
}

/// The whole pipeline from the JPEGs (our decode and stretch resize on the
/// engine). Pillow decoded the golden's JPEGs with libjpeg, we with the
/// image crate (0.14 levels apart on average), and this 0.25 M-parameter
/// network feels it: the confident detections (>= 0.5) within IoU 0.9 and
/// 0.03 in score; borderline ones (zidane's 0.34 "elephant") may flip.
fn check_fastestv2_from_jpeg(kind: BackendKind) {
    let mut det = fastestv2(kind);
    let names = ["bus", "zidane"];
    let images: Vec<image::RgbaImage> = names.iter().map(|n| image::open(shared_file(&format!("images/{n}.jpg"))).expect("img").to_rgba8()).collect();
    let refs: Vec<&image::RgbaImage> = images.iter().collect();
    let results = det.detect(&refs).expect("detect");
    for (name, got) in names.iter().zip(&results) {
        match_golden(name, got, 0.9, 0.03, 0.5);
    }
}

#[test]
fn fastestv2_detections_gpu() {
    check_fastestv2_detections(BackendKind::Gpu);
}

#[test]
fn fastestv2_detections_cpu() {
    check_fastestv2_detections(BackendKind::Cpu);
}

#[test]
fn fastestv2_from_jpeg_gpu() {
    check_fastestv2_from_jpeg(BackendKind::Gpu);
}

#[test]
fn fastestv2_from_jpeg_cpu() {
    check_fastestv2_from_jpeg(BackendKind::Cpu);
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64) * (*y as f64)).sum();
    let na: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    dot / (na * nb)
}

/// The crop path end to end: each golden 256x128 crop given as an image
/// with a full-image box goes through the crop kernel (an identity resize)
/// and the network, all six in one submission; cosine >= 0.999 to the
/// reference and unit length.
fn check_embedder_crop_path(kind: BackendKind) {
    let mut emb = sheepdog_engine::Embedder::load(common::device(kind), &shared_file("models/osnet_x0_25_msmt17.onnx")).expect("load");
    assert_eq!((emb.height, emb.width, emb.dim), (256, 128, 512));
    let crops: Vec<image::RgbaImage> = ROWS.iter().map(|r| image::open(shared_file(&format!("golden/osnet-{r}.png"))).expect("png").to_rgba8()).collect();
    let refs: Vec<&image::RgbaImage> = crops.iter().collect();
    let boxes: Vec<sheepdog_engine::CropBox> = (0..6).map(|i| sheepdog_engine::CropBox { image: i, xyxy: [0.0, 0.0, 128.0, 256.0] }).collect();
    let got = emb.embed(&refs, &boxes).expect("embed");
    let vb = VarBuilder::from_safetensors(&shared_file("golden/osnet-embeddings.safetensors")).expect("golden");
    let want = vb.get("embeddings", &[Some(6), Some(512)]).expect("embeddings").data;
    for (i, e) in got.iter().enumerate() {
        let c = cosine(e, &want[i * 512..(i + 1) * 512]);
        assert!(c >= 0.999, "{}: cosine {c}", ROWS[i]);
        assert!((e.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-4);
    }
}

#[test]
fn embedder_crop_path_gpu() {
    check_embedder_crop_path(BackendKind::Gpu);
}

#[test]
fn embedder_crop_path_cpu() {
    check_embedder_crop_path(BackendKind::Cpu);
}

/// YOLOv8n and OSNet on the GPU adapter, and the shared photos `names`.
fn detector_embedder_images(names: &[&str]) -> (sheepdog_engine::Detector, sheepdog_engine::Embedder, Vec<image::RgbaImage>) {
    let dev = common::device(BackendKind::Gpu);
    let det = sheepdog_engine::Detector::load(dev.clone(), &shared_file("models/yolov8n-coco.safetensors"), Default::default()).expect("det");
    let emb = sheepdog_engine::Embedder::load(dev, &shared_file("models/osnet_x0_25_msmt17.onnx")).expect("emb");
    let images = names.iter().map(|n| image::open(shared_file(&format!("images/{n}.jpg"))).expect("img").to_rgba8()).collect();
    (det, emb, images)
}

/// The crop boxes of every person found, image by image.
fn crop_boxes(people: &[Vec<sheepdog_engine::pipeline::PersonObservation>]) -> Vec<sheepdog_engine::CropBox> {
    people
        .iter()
        .enumerate()
        .flat_map(|(i, ps)| ps.iter().map(move |p| sheepdog_engine::CropBox { image: i, xyxy: p.detection.box_xyxy }))
        .collect()
}

/// Detect then embed with the pixels shared on the device: the same
/// embeddings as a separate embed call that uploads the pixels again, and
/// different people get different embeddings.
#[test]
fn detect_people_shares_pixels_with_the_detector() {
    let (mut det, mut emb, images) = detector_embedder_images(&["bus", "zidane"]);
    let refs: Vec<&image::RgbaImage> = images.iter().collect();
    let people = sheepdog_engine::pipeline::detect_people(&mut det, &mut emb, &refs).expect("pipeline");
    assert_eq!((people[0].len(), people[1].len()), (4, 2));
    let boxes = crop_boxes(&people);
    let separate = emb.embed(&refs, &boxes).expect("embed");
    for (p, e) in people.iter().flatten().zip(&separate) {
        assert!(cosine(&p.embedding, e) > 0.99999);
    }
    // Different people get different embeddings.
    assert!(cosine(&people[0][0].embedding, &people[1][0].embedding) < 0.9);
}

/// The embedder keeps a few compiled batch sizes: a person's embedding does
/// not depend on how many others share the batch (the padding rows), and
/// after the detector recompiles for other images the shared pixels are
/// the new ones (no graph reads a stale detector buffer).
#[test]
fn embeddings_independent_of_batch_and_image_changes() {
    let (mut det, mut emb, images) = detector_embedder_images(&["bus", "zidane"]);
    let both: Vec<&image::RgbaImage> = images.iter().collect();
    let first = sheepdog_engine::pipeline::detect_people(&mut det, &mut emb, &both).expect("pipeline");
    let zidane_only = sheepdog_engine::pipeline::detect_people(&mut det, &mut emb, &both[1..]).expect("pipeline");
    assert_eq!(zidane_only[0].len(), first[1].len());
    for (a, b) in first[1].iter().zip(&zidane_only[0]) {
        assert!(cosine(&a.embedding, &b.embedding) > 0.9999, "zidane alone vs in a pair");
    }
    // The first sizes again, new pixels (mirrored): the detector compiles a
    // new graph; the embeddings must be those of the new pixels.
    let mirrored: Vec<image::RgbaImage> = images.iter().map(image::imageops::flip_horizontal).collect();
    let mirrored_refs: Vec<&image::RgbaImage> = mirrored.iter().collect();
    let again = sheepdog_engine::pipeline::detect_people(&mut det, &mut emb, &mirrored_refs).expect("pipeline");
    let again_boxes = crop_boxes(&again);
    let uploaded = emb.embed(&mirrored_refs, &again_boxes).expect("embed");
    assert!(!uploaded.is_empty());
    for (p, e) in again.iter().flatten().zip(&uploaded) {
        assert!(cosine(&p.embedding, e) > 0.9999, "shared pixels after the detector recompiled");
    }
    // One box, then five: batches of 4 and 8, the same vectors as the batch of six.
    let boxes = crop_boxes(&first);
    for n in [1, 5] {
        let sub = emb.embed(&both, &boxes[..n]).expect("embed");
        for (e, p) in sub.iter().zip(first.iter().flatten()) {
            assert!(cosine(e, &p.embedding) > 0.9999, "{n} boxes");
        }
    }
}

/// The rewrite pass's fusions fire on OSNet (the golden above checks they
/// keep the embeddings): its export has its batch norms folded already;
/// every ReLU after a conv goes into it, every residual Add into its conv and
/// every gated-sum Add (three per block, six blocks) with its Mul into a
/// ScaleAdd, leaving one Mul per block (the first gate product).
#[test]
fn osnet_rewrite_fuses_residuals_and_gated_sums() {
    use sheepdog_engine::Op;
    let m = OnnxModel::load(&shared_file("models/osnet_x0_25_msmt17.onnx")).expect("load onnx");
    let imported = import(&m, ImportOptions { batch: Some(4) }).expect("import").graph;
    let (g, stats) = sheepdog_engine::rewrite::optimize_with_stats(&imported).expect("rewrite");
    assert_eq!((stats.batch_norms_folded, stats.activations_fused, stats.residuals_fused, stats.gated_sums_fused), (0, 124, 6, 18), "{stats:?}");
    assert!(!g.nodes.iter().any(|n| matches!(n.op, Op::BatchNorm(_))));
    let count = |f: &dyn Fn(&Op) -> bool| g.nodes.iter().filter(|n| f(&n.op)).count();
    let residual_convs = g.nodes.iter().filter(|n| matches!(n.op, Op::Conv2d(_)) && n.inputs.len() == 2).count();
    assert_eq!(residual_convs, 6, "one fused residual per OSNet block");
    assert_eq!(count(&|op| matches!(op, Op::ScaleAdd)), 18);
    assert_eq!(count(&|op| matches!(op, Op::Binary(_))), 6);
}
