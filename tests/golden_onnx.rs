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
