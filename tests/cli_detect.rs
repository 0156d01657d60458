//! `sheepdog detect` as a user runs it: JSON shape, the people in the shared
//! photos, and bad input (missing, truncated and non-image files, broken
//! weights) reported by name without stopping the other images.

use std::path::{Path, PathBuf};
use std::process::Command;

use sheepdog_engine::paths::shared_file;

fn sheepdog() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    cmd.env("SHEEPDOG_BACKEND", "cpu");
    cmd
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

fn json_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout).lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}"))).collect()
}

fn people(obj: &serde_json::Value) -> usize {
    obj["detections"].as_array().expect("detections").iter().filter(|d| d["class"] == "person").count()
}

#[test]
fn json_reports_people_and_bus_per_image() {
    let bus = shared_file("images/bus.jpg");
    let zidane = shared_file("images/zidane.jpg");
    let out = sheepdog().args(["detect", "--json"]).arg(&bus).arg(&zidane).output().expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let objs = json_lines(&out.stdout);
    assert_eq!(objs.len(), 2);
    assert_eq!(objs[0]["image"], bus.display().to_string());
    assert_eq!((objs[0]["width"].as_u64(), objs[0]["height"].as_u64()), (Some(810), Some(1080)));
    assert!(objs[0]["adapter"].as_str().is_some_and(|a| a.starts_with("cpu")));
    assert_eq!(people(&objs[0]), 4, "{}", objs[0]);
    assert!(objs[0]["detections"].as_array().unwrap().iter().any(|d| d["class"] == "bus" && d["class_id"] == 5));
    assert_eq!(people(&objs[1]), 2, "{}", objs[1]);
    let d = &objs[1]["detections"][0];
    assert!(d["score"].as_f64().is_some() && d["box_xyxy"].as_array().map(|b| b.len()) == Some(4));
}

#[test]
fn bad_images_are_named_and_the_rest_still_processed() {
    let missing = tmp("missing.jpg");
    let text = tmp("not-an-image.jpg");
    std::fs::write(&text, b"hello, I am not a JPEG").expect("write");
    let truncated = tmp("truncated.jpg");
    let bytes = std::fs::read(shared_file("images/zidane.jpg")).expect("read");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).expect("write");
    let bus = shared_file("images/bus.jpg");
    let out = sheepdog().args(["detect", "--json"]).args([&bus, &missing, &text, &truncated]).output().expect("run");
    assert_eq!(out.status.code(), Some(1), "exit code says that images failed");
    let stderr = String::from_utf8_lossy(&out.stderr);
    for p in [&missing, &text] {
        assert!(stderr.contains(&p.display().to_string()), "stderr names {}: {stderr}", p.display());
    }
    let objs = json_lines(&out.stdout);
    // one object per image, in the order they were given (a failure does not jump ahead)
    let order: Vec<&str> = objs.iter().map(|o| o["image"].as_str().unwrap()).collect();
    let want: Vec<String> = [&bus, &missing, &text, &truncated].iter().map(|p| p.display().to_string()).collect();
    assert_eq!(order, want, "results in input order");
    let ok: Vec<_> = objs.iter().filter(|o| o.get("detections").is_some()).collect();
    let failed: Vec<_> = objs.iter().filter(|o| o.get("error").is_some()).collect();
    // The truncated JPEG may decode partially (the decoder fills the rest);
    // either it fails by name or it is processed — never a crash.
    assert!(failed.len() >= 2 && ok.iter().any(|o| o["image"] == bus.display().to_string()), "{objs:?}");
    assert_eq!(people(ok.iter().find(|o| o["image"] == bus.display().to_string()).unwrap()), 4);
}

#[test]
fn broken_weights_are_an_error_naming_file_and_tensor() {
    let model = tmp("broken.safetensors");
    std::fs::write(&model, b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":1}").expect("write");
    let out = sheepdog().args(["detect", "--model"]).arg(&model).arg(shared_file("images/bus.jpg")).output().expect("run");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&model.display().to_string()) && stderr.contains("safetensors"), "{stderr}");

    // A valid file without the network's tensors names the first one missing.
    let empty = tmp("empty.safetensors");
    let tensors: Vec<(String, safetensors::tensor::TensorView)> = Vec::new();
    safetensors::serialize_to_file(tensors, &None, &empty).expect("write");
    let out = sheepdog().args(["detect", "--model"]).arg(&empty).arg(shared_file("images/bus.jpg")).output().expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("missing tensor `model.0.conv.weight`"), "{stderr}");
}

#[test]
fn unsupported_input_size_is_rejected() {
    let out = sheepdog().args(["detect", "--size", "100"]).arg(shared_file("images/bus.jpg")).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("multiple of 32"));
}

#[test]
fn draw_writes_a_png_of_the_image_size() {
    let out_png = tmp("zidane-drawn.png");
    let out = sheepdog().args(["detect", "--draw"]).arg(&out_png).arg(shared_file("images/zidane.jpg")).output().expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&out_png).expect("png written");
    assert_eq!((img.width(), img.height()), (1280, 720));
    let _ = std::fs::remove_file(Path::new(&out_png));
}

/// With no adapter reachable (WGPU_BACKEND names an API this machine lacks),
/// `gpu` is an error saying what was searched and `auto` takes the CPU.
#[test]
fn backend_choice_without_an_adapter() {
    let bus = shared_file("images/bus.jpg");
    let gpu = sheepdog().env("WGPU_BACKEND", "dx12").args(["detect", "--backend", "gpu"]).arg(&bus).output().expect("run");
    assert!(!gpu.status.success());
    let stderr = String::from_utf8_lossy(&gpu.stderr);
    assert!(stderr.contains("no GPU adapter found"), "{stderr}");
    let auto = sheepdog().env("WGPU_BACKEND", "dx12").args(["detect", "--json", "--backend", "auto"]).arg(&bus).output().expect("run");
    assert!(auto.status.success(), "{}", String::from_utf8_lossy(&auto.stderr));
    let stderr = String::from_utf8_lossy(&auto.stderr);
    assert!(stderr.contains("backend cpu"), "{stderr}");
    assert_eq!(people(&json_lines(&auto.stdout)[0]), 4);
    let bad = sheepdog().args(["detect", "--backend", "tpu"]).arg(&bus).output().expect("run");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown backend `tpu`"));
}

/// On a machine whose only adapter is a software one (lavapipe in CI),
/// `auto` takes the native CPU backend and `gpu` the software adapter,
/// named as such; both find the same people.
#[test]
fn auto_skips_a_software_adapter_that_gpu_still_takes() {
    let bus = shared_file("images/bus.jpg");
    let auto = sheepdog().env_remove("SHEEPDOG_BACKEND").args(["detect", "--json"]).arg(&bus).output().expect("run");
    assert!(auto.status.success(), "{}", String::from_utf8_lossy(&auto.stderr));
    let auto_err = String::from_utf8_lossy(&auto.stderr);
    let gpu = sheepdog().args(["detect", "--json", "--backend", "gpu"]).arg(&bus).output().expect("run");
    assert!(gpu.status.success(), "{}", String::from_utf8_lossy(&gpu.stderr));
    let gpu_err = String::from_utf8_lossy(&gpu.stderr);
    if gpu_err.contains("software") {
        assert!(auto_err.contains("backend cpu"), "{auto_err}");
    } else {
        // A hardware GPU here: auto takes it too.
        assert!(auto_err.contains("backend gpu"), "{auto_err}");
    }
    assert_eq!(people(&json_lines(&auto.stdout)[0]), people(&json_lines(&gpu.stdout)[0]));
}
