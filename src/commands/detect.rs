//! `sheepdog detect`: objects (people) in images with YOLOv8 on the engine.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use sheepdog_engine::detect::resolve_model;
use sheepdog_engine::draw::draw_detections;
use sheepdog_engine::{BackendKind, DetectConfig, Detector, Device};

#[derive(clap::Args)]
pub struct Args {
    /// Model file (YOLOv8 safetensors, .onnx, or an `import-onnx` safetensors), or a
    /// name (`yolov8n`, `yolo-fastestv2`) looked up in --models, $SHEEPDOG_MODELS, ../shared/models.
    #[arg(long, default_value = "yolov8n")]
    model: String,
    /// Directory of model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Score threshold (default: the model's, 0.25 for YOLOv8, 0.3 for Yolo-FastestV2).
    #[arg(long)]
    conf: Option<f32>,
    /// IoU threshold of the class-wise NMS (default: 0.45 for YOLOv8, 0.4 for Yolo-FastestV2).
    #[arg(long)]
    iou: Option<f32>,
    /// Network input side (a multiple of 32; ONNX models bring their own).
    #[arg(long, default_value_t = 640)]
    size: usize,
    /// Images per submission (the robot runs its four cameras as one batch).
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Print one JSON object per image instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the image with labelled boxes (with several images: OUT-<image name>.png).
    #[arg(long, value_name = "OUT.png")]
    draw: Option<PathBuf>,
    #[arg(required = true, value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let adapter = device.adapter_name();
    eprintln!("adapter: {adapter} (backend {})", device.backend_name());
    let model = resolve_model(&args.model, args.models.as_deref())?;
    let config = DetectConfig { size: args.size, ..Default::default() };
    let mut detector = Detector::load(device, &model, config).with_context(|| format!("loading {}", model.display()))?;
    if let Some(conf) = args.conf {
        detector.config.conf_threshold = conf;
    }
    if let Some(iou) = args.iou {
        detector.config.iou_threshold = iou;
    }

    let mut failures = 0usize;
    let mut loaded: Vec<(PathBuf, image::RgbaImage)> = Vec::new();
    for path in &args.images {
        match load_image(path) {
            Ok(img) => loaded.push((path.clone(), img)),
            Err(err) => {
                failures += 1;
                report_failure(path, &err, args.json);
            }
        }
    }
    for chunk in loaded.chunks(args.batch.max(1)) {
        let refs: Vec<&image::RgbaImage> = chunk.iter().map(|(_, i)| i).collect();
        let results = match detector.detect(&refs) {
            Ok(r) => r,
            Err(err) => {
                for (path, _) in chunk {
                    failures += 1;
                    report_failure(path, &anyhow::anyhow!("{}: {err}", path.display()), args.json);
                }
                continue;
            }
        };
        for ((path, img), dets) in chunk.iter().zip(results) {
            if args.json {
                let obj = json!({
                    "image": path.display().to_string(),
                    "width": img.width(),
                    "height": img.height(),
                    "adapter": adapter,
                    "detections": dets,
                });
                println!("{obj}");
            } else {
                println!("{} ({}x{}): {} detections", path.display(), img.width(), img.height(), dets.len());
                for d in &dets {
                    let [x1, y1, x2, y2] = d.box_xyxy;
                    println!("  {:<14} {:.3}  [{x1:7.1} {y1:7.1} {x2:7.1} {y2:7.1}]", d.class, d.score);
                }
            }
            if let Some(out) = &args.draw {
                let target = draw_path(out, path, args.images.len() > 1);
                let mut canvas = img.clone();
                draw_detections(&mut canvas, &dets);
                if let Err(err) = canvas.save(&target) {
                    failures += 1;
                    eprintln!("error: {}: {err}", target.display());
                }
            }
        }
    }
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn load_image(path: &Path) -> anyhow::Result<image::RgbaImage> {
    let reader = image::ImageReader::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let reader = reader.with_guessed_format().with_context(|| format!("{}: cannot read", path.display()))?;
    let img = reader.decode().with_context(|| format!("{}: not a readable image", path.display()))?;
    if img.width() == 0 || img.height() == 0 {
        anyhow::bail!("{}: empty image", path.display());
    }
    Ok(img.to_rgba8())
}

fn report_failure(path: &Path, err: &anyhow::Error, json: bool) {
    eprintln!("error: {err:#}");
    if json {
        println!("{}", json!({ "image": path.display().to_string(), "error": format!("{err:#}") }));
    }
}

fn draw_path(out: &Path, image: &Path, several: bool) -> PathBuf {
    if !several {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "detections".into());
    let name = image.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!("{stem}-{name}.png"))
}
