//! `sheepdog detect`: objects (people) in images, or in the frames of a
//! video file or stream, with YOLOv8 on the engine.
//!
//! Images are checked before they are decoded (a regular file, its header's
//! size within [`MAX_IMAGE_PIXELS`]) and decoded one batch at a time, so
//! memory stays bounded whatever the command line holds. A truncated JPEG
//! or PNG (one the decoder would fill in silently) is reported by name: a
//! warning, or an error under `--strict`.

use std::io::Cursor;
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
    #[arg(long, value_parser = unit_interval)]
    conf: Option<f32>,
    /// IoU threshold of the class-wise NMS (default: 0.45 for YOLOv8, 0.4 for Yolo-FastestV2).
    #[arg(long, value_parser = unit_interval)]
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
    /// A truncated image is an error (by default a warning, and what
    /// could be decoded is processed).
    #[arg(long)]
    strict: bool,
    /// A video file or stream to detect in, frame by frame (mp4, webm, avi,
    /// rtsp://...; decoded by ffmpeg); frames are named `frame_000000` on.
    #[arg(long, value_name = "FILE|URL", conflicts_with = "images")]
    video: Option<String>,
    /// Images to detect in (JPEG or PNG), reported in this order.
    #[arg(required_unless_present = "video", value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

/// Where the pictures come from: image files checked and decoded one by
/// one, or the frames of a video.
enum Pictures<'a> {
    Files { paths: std::slice::Iter<'a, PathBuf>, strict: bool },
    Video(sheepdog_robot_io::video::VideoReader),
}

impl Pictures<'_> {
    /// How many pictures there will be, when that is known.
    fn count(&self) -> Option<usize> {
        match self {
            Self::Files { paths, .. } => Some(paths.len()),
            Self::Video(v) => v.info.frames.map(|n| n as usize),
        }
    }

    /// The next picture, or why it could not be read (a bad image is
    /// reported and skipped; a failing video ends the run with its error).
    fn next(&mut self) -> anyhow::Result<Option<(PathBuf, anyhow::Result<Loaded>)>> {
        Ok(match self {
            Self::Files { paths, strict } => paths.next().map(|path| (path.clone(), load_image(path, *strict))),
            Self::Video(v) => {
                let name = PathBuf::from(format!("frame_{:06}", v.frames_read));
                v.next_rgb()?.map(|rgb| {
                    let image = image::DynamicImage::ImageRgb8(rgb).to_rgba8();
                    (name.clone(), Ok(Loaded { path: name, image }))
                })
            }
        })
    }
}

/// A threshold in (0, 1].
fn unit_interval(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
        _ => Err(format!("`{s}` is not a number in (0, 1]")),
    }
}

/// Largest image decoded: 50 megapixels (200 MB as RGBA).
pub const MAX_IMAGE_PIXELS: u64 = 50_000_000;
/// Largest image file read.
const MAX_IMAGE_FILE_BYTES: u64 = 1 << 30;
/// Pixels decoded and waiting for one submission: a batch is sent early
/// rather than exceed this (with one more image being decoded, peak
/// memory stays near (budget + one image) x 4 bytes).
const BATCH_PIXEL_BUDGET: u64 = 64_000_000;

/// A decoded image and the file it came from.
struct Loaded {
    path: PathBuf,
    image: image::RgbaImage,
}

/// Largest network input side accepted (YOLO models run at 320..1280).
const MAX_SIZE: usize = 4096;
/// Most images per submission.
const MAX_BATCH: usize = 64;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Both size GPU and host buffers: a typo must not ask for tens of gigabytes.
    anyhow::ensure!(args.size <= MAX_SIZE, "--size {} is more than {MAX_SIZE}", args.size);
    anyhow::ensure!(args.batch <= MAX_BATCH, "--batch {} is more than {MAX_BATCH}", args.batch);
    // The source first: a missing file or decoder is said before the model loads.
    let mut pictures = match &args.video {
        Some(source) => Pictures::Video(sheepdog_robot_io::video::VideoReader::open(source)?),
        None => Pictures::Files { paths: args.images.iter(), strict: args.strict },
    };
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
    let mut batch: Vec<Loaded> = Vec::new();
    let mut batch_pixels = 0u64;
    let several = args.video.is_some() || args.images.len() > 1;
    // Cleared before each batch prints, so the bar never interleaves with results.
    let bar = super::progress(pictures.count().unwrap_or(0), if args.video.is_some() { "frames" } else { "images" });
    while let Some((path, loaded)) = pictures.next()? {
        bar.inc(1);
        let img = match loaded {
            Ok(img) => img,
            Err(err) => {
                // results come in input order: the images before this one first
                if !batch.is_empty() {
                    failures += bar.suspend(|| detect_batch(&mut detector, &batch, &args, &adapter, several));
                    batch.clear();
                    batch_pixels = 0;
                }
                failures += 1;
                bar.suspend(|| report_failure(&path, &err, args.json));
                continue;
            }
        };
        let pixels = img.image.width() as u64 * img.image.height() as u64;
        if !batch.is_empty() && (batch.len() >= args.batch.max(1) || batch_pixels + pixels > BATCH_PIXEL_BUDGET) {
            failures += bar.suspend(|| detect_batch(&mut detector, &batch, &args, &adapter, several));
            batch.clear();
            batch_pixels = 0;
        }
        batch.push(img);
        batch_pixels += pixels;
    }
    if !batch.is_empty() {
        failures += bar.suspend(|| detect_batch(&mut detector, &batch, &args, &adapter, several));
    }
    bar.finish_and_clear();
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// Detects on one batch and prints it; returns how many images failed.
fn detect_batch(detector: &mut Detector, batch: &[Loaded], args: &Args, adapter: &str, several: bool) -> usize {
    let refs: Vec<&image::RgbaImage> = batch.iter().map(|l| &l.image).collect();
    let results = match detector.detect(&refs) {
        Ok(r) => r,
        Err(err) => {
            for l in batch {
                report_failure(&l.path, &anyhow::anyhow!("{}: {err}", l.path.display()), args.json);
            }
            return batch.len();
        }
    };
    let mut failures = 0;
    for (l, dets) in batch.iter().zip(results) {
        let (path, img) = (&l.path, &l.image);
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
            let target = draw_path(out, path, several);
            if let Err(err) = super::ensure_parent(&target) {
                eprintln!("error: {err:#}");
            }
            let mut canvas = image::DynamicImage::ImageRgba8(img.clone()).to_rgb8();
            draw_detections(&mut canvas, &dets);
            if let Err(err) = canvas.save(&target) {
                failures += 1;
                eprintln!("error: {}: {err}", target.display());
            }
        }
    }
    failures
}

/// Reads and decodes one image: refuses non-files, oversized files and
/// images whose header announces more than [`MAX_IMAGE_PIXELS`] before
/// decoding; reports truncation (a warning, an error when `strict`).
fn load_image(path: &Path, strict: bool) -> anyhow::Result<Loaded> {
    let meta = std::fs::metadata(path).with_context(|| format!("{}: cannot open", path.display()))?;
    if !meta.is_file() {
        anyhow::bail!("{}: not a regular file", path.display());
    }
    if meta.len() > MAX_IMAGE_FILE_BYTES {
        anyhow::bail!("{}: {} bytes, more than the limit of {MAX_IMAGE_FILE_BYTES}", path.display(), meta.len());
    }
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let reader = || image::ImageReader::new(Cursor::new(bytes.as_slice())).with_guessed_format().with_context(|| format!("{}: cannot read", path.display()));
    let format = reader()?.format();
    let (w, h) = reader()?.into_dimensions().with_context(|| format!("{}: not a readable image", path.display()))?;
    let pixels = w as u64 * h as u64;
    if pixels > MAX_IMAGE_PIXELS {
        anyhow::bail!("{}: {w}x{h} = {pixels} pixels, more than the limit of {MAX_IMAGE_PIXELS}", path.display());
    }
    if pixels == 0 {
        anyhow::bail!("{}: empty image", path.display());
    }
    if let Some(what) = format.and_then(|f| truncation(f, &bytes)) {
        if strict {
            anyhow::bail!("{}: truncated {what}", path.display());
        }
        eprintln!("warning: {}: truncated {what}; decoding what is there", path.display());
    }
    let mut r = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    // Room for the decoded image in its own format (up to 16 bytes a pixel) and the decoder's buffers.
    limits.max_alloc = Some(pixels * 16 + (64 << 20));
    r.limits(limits);
    let img = r.decode().with_context(|| format!("{}: not a readable image", path.display()))?;
    Ok(Loaded { path: path.to_path_buf(), image: img.to_rgba8() })
}

/// What is missing from a truncated JPEG or PNG (`None` when whole, or
/// for other formats): a JPEG's end-of-image marker after its last scan
/// (entropy-coded data cannot contain one), a PNG's IEND chunk.
fn truncation(format: image::ImageFormat, bytes: &[u8]) -> Option<&'static str> {
    match format {
        image::ImageFormat::Jpeg => {
            let last_scan = bytes.windows(2).rposition(|m| m == [0xFF, 0xDA])?;
            (!bytes[last_scan..].windows(2).any(|m| m == [0xFF, 0xD9])).then_some("JPEG (no end-of-image marker after the last scan)")
        }
        image::ImageFormat::Png => (!bytes.windows(4).rev().take(1 << 16).any(|m| m == b"IEND")).then_some("PNG (no IEND chunk at the end)"),
        _ => None,
    }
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
