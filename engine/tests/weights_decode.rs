//! The safetensors loader on hostile input (random bytes, truncations, lying
//! headers): always an error naming the file, never a panic; and an unfused
//! Ultralytics-style checkpoint (conv + batch norm) loads to the same network
//! as the fused one.

mod common;

use std::collections::HashMap;
use std::path::Path;

use proptest::prelude::*;
use sheepdog_engine::detect::Detector;
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::weights::VarBuilder;
use sheepdog_engine::{BackendKind, DetectConfig};

fn small_valid_file() -> Vec<u8> {
    let data: Vec<f32> = (0..12).map(|i| i as f32).collect();
    let bytes: Vec<u8> = bytemuck::cast_slice(&data).to_vec();
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![3, 4], &bytes).expect("view");
    safetensors::serialize([("w", view)], &None).expect("serialize")
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let r = VarBuilder::from_bytes(Path::new("fuzz.safetensors"), &bytes);
        if let Err(e) = r {
            prop_assert!(e.to_string().starts_with("fuzz.safetensors"));
        }
    }

    #[test]
    fn truncated_or_corrupted_valid_files_never_panic(cut in 0usize..200, flip in 0usize..200, bit in 0u8..8) {
        let mut bytes = small_valid_file();
        if flip < bytes.len() {
            bytes[flip] ^= 1 << bit;
        }
        bytes.truncate(cut.min(bytes.len()));
        let r = VarBuilder::from_bytes(Path::new("cut.safetensors"), &bytes);
        if let Ok(vb) = r {
            // Whatever survived must still be shape-checked on access.
            let _ = vb.get("w", &[Some(3), Some(4)]);
        }
    }
}

#[test]
fn valid_file_round_trips() {
    let vb = VarBuilder::from_bytes(Path::new("ok.safetensors"), &small_valid_file()).expect("valid");
    let t = vb.get("w", &[Some(3), Some(4)]).expect("w");
    assert_eq!(t.data[..4], [0.0, 1.0, 2.0, 3.0]);
}

/// Unfold every fused conv of YOLOv8n into conv + BN with random statistics
/// (chosen so the folded result is the original), load, and compare outputs.
#[test]
fn unfused_checkpoint_folds_to_the_fused_network() {
    let fused_path = shared_file("models/yolov8n-coco.safetensors");
    let bytes = std::fs::read(&fused_path).expect("read model");
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("parse");
    let eps = 1e-3f32;
    let mut out: HashMap<String, (Vec<usize>, Vec<f32>)> = HashMap::new();
    let mut rng_state = 12345u64;
    let mut rand01 = || {
        rng_state = rng_state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((rng_state >> 33) as f32) / (1u64 << 31) as f32
    };
    for (name, view) in st.tensors() {
        let data: Vec<f32> = bytemuck::pod_collect_to_vec(view.data());
        out.insert(name.clone(), (view.shape().to_vec(), data));
    }
    let convs: Vec<String> = out.keys().filter_map(|k| k.strip_suffix(".conv.bias").map(str::to_string)).collect();
    for prefix in &convs {
        let (_, bias) = out.remove(&format!("{prefix}.conv.bias")).expect("bias");
        let (wshape, mut w) = out.remove(&format!("{prefix}.conv.weight")).expect("weight");
        let oc = wshape[0];
        let per = w.len() / oc;
        let (mut gamma, mut beta, mut mean, mut var) = (vec![0.0; oc], vec![0.0; oc], vec![0.0; oc], vec![0.0; oc]);
        for o in 0..oc {
            let s = 0.5 + rand01(); // folded scale gamma / sqrt(var + eps)
            var[o] = 0.1 + rand01();
            mean[o] = rand01() - 0.5;
            gamma[o] = s * (var[o] + eps).sqrt();
            beta[o] = bias[o] + mean[o] * s;
            for v in &mut w[o * per..(o + 1) * per] {
                *v /= s;
            }
        }
        out.insert(format!("{prefix}.conv.weight"), (wshape, w));
        for (suffix, v) in [("weight", gamma), ("bias", beta), ("running_mean", mean), ("running_var", var)] {
            out.insert(format!("{prefix}.bn.{suffix}"), (vec![oc], v));
        }
    }
    let raw: Vec<(String, Vec<usize>, Vec<u8>)> = out.into_iter().map(|(k, (s, d))| (k, s, bytemuck::cast_slice(&d).to_vec())).collect();
    let views: Vec<(String, safetensors::tensor::TensorView)> = raw
        .iter()
        .map(|(k, s, d)| (k.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), d).expect("view")))
        .collect();
    let unfused_path = std::env::temp_dir().join(format!("yolov8n-unfused-{}.safetensors", std::process::id()));
    safetensors::serialize_to_file(views, &None, &unfused_path).expect("write unfused");

    let dev = common::device(BackendKind::Cpu);
    let cfg = DetectConfig { size: 320, ..Default::default() };
    let x = common::random(3 * 320 * 320, 7).iter().map(|v| v * 0.5 + 0.5).collect::<Vec<f32>>();
    let run = |path: &Path| {
        let det = Detector::load_yolov8(dev.clone(), path, cfg).expect("load");
        let mut g = dev.compile(&det.network_graph(1).expect("graph")).expect("compile");
        g.run(&[bytemuck::cast_slice(&x)]).expect("run").remove(0)
    };
    let (a, b) = (run(&fused_path), run(&unfused_path));
    let _ = std::fs::remove_file(&unfused_path);
    assert!(convs.len() > 50, "{} convs unfolded", convs.len());
    let err = common::rel_l2(&b, &a);
    assert!(err < 1e-5, "unfused vs fused rel L2 {err}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The ONNX protobuf reader on random bytes and on a real model with a
    /// flipped byte or a truncation: an error or a model, never a panic.
    #[test]
    fn onnx_decoder_never_panics(random in proptest::collection::vec(any::<u8>(), 0..256), at in 0usize..980_000, bit in 0u8..8, cut in 0usize..980_000) {
        let _ = sheepdog_engine::onnx::proto::ModelProto::decode(&random);
        let mut bytes = std::fs::read(shared_file("models/yolo-fastestv2-coco.onnx")).expect("model");
        let i = at % bytes.len();
        bytes[i] ^= 1 << bit;
        if let Ok(m) = sheepdog_engine::onnx::proto::ModelProto::decode(&bytes) {
            let _ = m.graph.nodes.len();
        }
        bytes.truncate(cut % bytes.len());
        let _ = sheepdog_engine::onnx::proto::ModelProto::decode(&bytes);
    }
}
