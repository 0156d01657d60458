//! ONNX through the CLI: `import-onnx` round trips, `embed --json`, and
//! bad ONNX input (truncated file, missing external data, an operator the
//! engine does not know) reported by file and node.

use sheepdog_engine::onnx::proto::wire::{bytes_field, int_field};
use std::path::PathBuf;
use std::process::Command;

use sheepdog_engine::paths::shared_file;

fn sheepdog() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    cmd.env("SHEEPDOG_BACKEND", "cpu");
    cmd
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-onnx-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

fn stderr_of(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().expect("run");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn import_onnx_round_trips_both_models() {
    // Yolo-FastestV2: same detections from the .onnx and the imported file.
    let fv2 = tmp("fastestv2.safetensors");
    let (ok, _, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(shared_file("models/yolo-fastestv2-coco.onnx")).arg("-o").arg(&fv2));
    assert!(ok, "{err}");
    let bus = shared_file("images/bus.jpg");
    let (_, from_onnx, _) = stderr_of(sheepdog().args(["detect", "--json", "--model"]).arg(shared_file("models/yolo-fastestv2-coco.onnx")).arg(&bus));
    let (_, from_st, _) = stderr_of(sheepdog().args(["detect", "--json", "--model"]).arg(&fv2).arg(&bus));
    let dets = |s: &str| serde_json::from_str::<serde_json::Value>(s.lines().next().unwrap_or("{}")).expect("json")["detections"].clone();
    assert_eq!(dets(&from_onnx), dets(&from_st));
    assert!(dets(&from_onnx).as_array().is_some_and(|d| d.len() >= 3));

    // OSNet (external data): same embedding from the imported file.
    let os = tmp("osnet.safetensors");
    let (ok, _, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(shared_file("models/osnet_x0_25_msmt17.onnx")).arg("-o").arg(&os));
    assert!(ok, "{err}");
    let emb = |model: &std::path::Path| {
        let (ok, out, err) = stderr_of(sheepdog().args(["embed", "--json", "--model"]).arg(model).arg(&bus).args(["--boxes", "224,406,341,855", "50,398,243,905"]));
        assert!(ok, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).expect("json");
        assert_eq!(v["image"], bus.display().to_string());
        assert!(v["adapter"].as_str().is_some());
        v["embeddings"].clone()
    };
    let (a, b) = (emb(&shared_file("models/osnet_x0_25_msmt17.onnx")), emb(&os));
    assert_eq!(a, b);
    let rows = a.as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].as_array().map(|r| r.len()), Some(512));
}

#[test]
fn bad_boxes_are_named() {
    let bus = shared_file("images/bus.jpg");
    let (ok, _, err) = stderr_of(sheepdog().args(["embed"]).arg(&bus).args(["--boxes", "10,10,200,300", "900,10,950,40"]));
    assert!(!ok && err.contains("box 1"), "{err}");
    let (ok, _, err) = stderr_of(sheepdog().args(["embed"]).arg(&bus).args(["--boxes", "10,10,200"]));
    assert!(!ok && err.contains("box 0"), "{err}");
}

#[test]
fn truncated_onnx_and_missing_external_data_are_named() {
    let bytes = std::fs::read(shared_file("models/yolo-fastestv2-coco.onnx")).expect("read");
    let cut = tmp("cut.onnx");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let (ok, _, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(&cut).args(["-o", "/dev/null"]));
    assert!(!ok && err.contains(&cut.display().to_string()) && err.contains("malformed ONNX"), "{err}");

    // OSNet without its .onnx.data beside it.
    let lonely = tmp("osnet_alone.onnx");
    std::fs::copy(shared_file("models/osnet_x0_25_msmt17.onnx"), &lonely).expect("copy");
    let (ok, _, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(&lonely).args(["-o", "/dev/null"]));
    assert!(!ok && err.contains("osnet_x0_25_msmt17.onnx.data"), "{err}");
}

/// Minimal protobuf writer for a synthetic model.

fn model_with_op(op: &str) -> Vec<u8> {
    let mut dim = Vec::new();
    int_field(1, 4, &mut dim);
    let mut shape = Vec::new();
    for _ in 0..2 {
        bytes_field(1, &dim, &mut shape);
    }
    let mut tensor_type = Vec::new();
    int_field(1, 1, &mut tensor_type);
    bytes_field(2, &shape, &mut tensor_type);
    let mut type_proto = Vec::new();
    bytes_field(1, &tensor_type, &mut type_proto);
    let value_info = |name: &str| {
        let mut v = Vec::new();
        bytes_field(1, name.as_bytes(), &mut v);
        bytes_field(2, &type_proto, &mut v);
        v
    };
    let mut node = Vec::new();
    bytes_field(1, b"x", &mut node);
    bytes_field(2, b"y", &mut node);
    bytes_field(3, b"the_node", &mut node);
    bytes_field(4, op.as_bytes(), &mut node);
    let mut graph = Vec::new();
    bytes_field(1, &node, &mut graph);
    bytes_field(11, &value_info("x"), &mut graph);
    bytes_field(12, &value_info("y"), &mut graph);
    let mut opset = Vec::new();
    int_field(2, 13, &mut opset);
    let mut model = Vec::new();
    int_field(1, 8, &mut model);
    bytes_field(7, &graph, &mut model);
    bytes_field(8, &opset, &mut model);
    model
}

#[test]
fn unknown_operator_names_node_and_op() {
    let path = tmp("erf.onnx");
    std::fs::write(&path, model_with_op("Erf")).expect("write");
    let (ok, _, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(&path).args(["-o", "/dev/null"]));
    assert!(!ok, "{err}");
    assert!(err.contains("node `the_node` (Erf)") && err.contains("not supported"), "{err}");
    // The same file with a supported op imports.
    std::fs::write(&path, model_with_op("Relu")).expect("write");
    let (ok, out, err) = stderr_of(sheepdog().args(["import-onnx"]).arg(&path).arg("-o").arg(tmp("relu.safetensors")));
    assert!(ok && out.contains("outputs [[4, 4]]"), "{out} {err}");
}
