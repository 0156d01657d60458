//! Object detection on the engine: letterbox + network + decode in one
//! submission per batch, then score threshold and class-wise NMS on the
//! host, with boxes mapped back to original image pixels.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::device::{CompiledGraph, Device};
use crate::error::{EngineError, Result};
use crate::graph::{Graph, ImageSize, LetterboxPlacement, Op, Shape};
use crate::models::yolov8::YoloV8;
use crate::onnx::{import, import_into, ImportOptions, OnnxModel};
use crate::weights::VarBuilder;

/// The 80 COCO class names; index = class id (0 = person).
pub const COCO_CLASSES: [&str; 80] = [
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch", "potted plant", "bed",
    "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone", "microwave", "oven",
    "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors", "teddy bear", "hair drier", "toothbrush",
];

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    pub class_id: usize,
    pub class: String,
    pub score: f32,
    /// x1, y1, x2, y2 in original image pixels.
    pub box_xyxy: [f32; 4],
}

#[derive(Clone, Copy, Debug)]
pub struct DetectConfig {
    /// Network input side (a multiple of 32).
    pub size: usize,
    pub conf_threshold: f32,
    pub iou_threshold: f32,
    pub max_detections: usize,
}

impl Default for DetectConfig {
    fn default() -> Self {
        Self { size: 640, conf_threshold: 0.25, iou_threshold: 0.45, max_detections: 300 }
    }
}

/// Finds a model file: an explicit path, or a name looked up in `--models DIR`,
/// then `$SHEEPDOG_MODELS`, then `../shared/models`.
pub fn resolve_model(spec: &str, models_dir: Option<&Path>) -> Result<PathBuf> {
    let direct = PathBuf::from(spec);
    if direct.is_file() {
        return Ok(direct);
    }
    let file = match spec {
        "yolov8n" => "yolov8n-coco.safetensors".to_string(),
        "yolo-fastestv2" => "yolo-fastestv2-coco.onnx".to_string(),
        "osnet" => "osnet_x0_25_msmt17.onnx".to_string(),
        other => other.to_string(),
    };
    let mut searched = Vec::new();
    let dirs = models_dir
        .map(Path::to_path_buf)
        .into_iter()
        .chain(std::env::var_os("SHEEPDOG_MODELS").map(PathBuf::from))
        .chain([sheepdog_robot_io::shared_dir().join("models")]);
    for dir in dirs {
        let candidate = dir.join(&file);
        if candidate.is_file() {
            return Ok(candidate);
        }
        searched.push(candidate.display().to_string());
    }
    Err(EngineError::Weights { path: direct, reason: format!("model not found; searched {}", searched.join(", ")) })
}

/// The networks a detector can run.
enum Network {
    /// Native YOLOv8 from safetensors.
    YoloV8(Box<YoloV8>),
    /// An ONNX network (from `.onnx` or an `import-onnx` safetensors file)
    /// whose output layout picks the decode.
    Onnx { model: Box<OnnxModel>, decode: OnnxDecode, nc: usize },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnnxDecode {
    /// `[cells, 12 + 3 + nc]`, stretch-resized input (Yolo-FastestV2).
    FastestV2,
    /// `[1, 4 + nc, anchors]`, letterboxed input (a YOLOv8 ONNX export).
    YoloV8Raw,
}

/// A detector bound to a device: YOLOv8 (native) or an ONNX detector. The
/// compiled graph is cached for the last set of image sizes (a robot's
/// cameras never change size).
pub struct Detector {
    device: Device,
    net: Network,
    pub config: DetectConfig,
    model_name: String,
    compiled: Option<(Vec<ImageSize>, CompiledGraph)>,
}

impl Detector {
    /// Loads any supported detector file: YOLOv8 safetensors, `.onnx`, or a
    /// safetensors file written by `sheepdog import-onnx`. For ONNX models
    /// the input size comes from the model and the thresholds default to
    /// the model's own (0.3 / 0.4 for Yolo-FastestV2).
    pub fn load(device: Device, path: &Path, config: DetectConfig) -> Result<Self> {
        let model_name = path.file_stem().map_or("detector".into(), |s| s.to_string_lossy().into_owned());
        let onnx = if path.extension().is_some_and(|e| e == "onnx") {
            Some(OnnxModel::load(path)?)
        } else if is_imported_onnx(path) {
            Some(OnnxModel::load_safetensors(path)?)
        } else {
            None
        };
        let Some(model) = onnx else { return Self::load_yolov8(device, path, config) };
        let werr = |reason: String| EngineError::Weights { path: path.to_path_buf(), reason };
        let input = model.structure.inputs.first().ok_or_else(|| werr("the model has no input".into()))?;
        let side = match input.dims.as_slice() {
            [_, Some(3), Some(h), Some(w)] if h == w && *h > 0 => *h as usize,
            other => return Err(werr(format!("detector input must be Nx3xSxS, got {other:?}"))),
        };
        let imported = import(&model, ImportOptions::default())?;
        let (decode, nc) = match imported.output_dims.first().map(Vec::as_slice) {
            Some([_, row]) if *row > 15 => (OnnxDecode::FastestV2, row - 15),
            Some([1, rows, _]) if *rows > 4 => (OnnxDecode::YoloV8Raw, rows - 4),
            other => return Err(werr(format!("unknown detector output layout {other:?} (expected [cells, 15 + classes] or [1, 4 + classes, anchors])"))),
        };
        let mut config = config;
        if config.size != side {
            tracing::info!("{}: input size {side} from the model (not {})", path.display(), config.size);
        }
        config.size = side;
        if decode == OnnxDecode::FastestV2 && config.conf_threshold == DetectConfig::default().conf_threshold {
            config.conf_threshold = 0.3;
            config.iou_threshold = 0.4;
        }
        Ok(Self { device, net: Network::Onnx { model: Box::new(model), decode, nc }, config, model_name, compiled: None })
    }

    pub fn load_yolov8(device: Device, path: &Path, config: DetectConfig) -> Result<Self> {
        if config.size == 0 || !config.size.is_multiple_of(32) {
            return Err(EngineError::Input(format!("input size {} is not a positive multiple of 32", config.size)));
        }
        let vb = VarBuilder::from_safetensors(path)?;
        let net = YoloV8::load(&vb)?;
        let model_name = path.file_stem().map_or("yolov8".into(), |s| s.to_string_lossy().into_owned());
        Ok(Self { device, net: Network::YoloV8(Box::new(net)), config, model_name, compiled: None })
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    pub fn model_name(&self) -> &str {
        &self.model_name
    }

    pub fn num_classes(&self) -> usize {
        match &self.net {
            Network::YoloV8(n) => n.detect.num_classes,
            Network::Onnx { nc, .. } => *nc,
        }
    }

    /// The graph compiled by the last [`detect`](Self::detect) (its input 0
    /// holds those images' pixels on the device).
    pub fn compiled_graph(&self) -> Option<&CompiledGraph> {
        self.compiled.as_ref().map(|(_, g)| g)
    }

    /// Stretch (plain resize) instead of letterbox.
    fn stretches(&self) -> bool {
        matches!(self.net, Network::Onnx { decode: OnnxDecode::FastestV2, .. })
    }

    fn forward(&self, g: Graph, x: crate::graph::ValueId, batch: usize) -> Result<Graph> {
        match &self.net {
            Network::YoloV8(net) => {
                let mut g = g;
                let y = net.forward(&mut g, x)?;
                g.mark_output(y);
                Ok(g)
            }
            Network::Onnx { model, .. } => Ok(import_into(model, ImportOptions { batch: Some(batch) }, g, Some(&[x]))?.graph),
        }
    }

    /// The network alone on an `[n, 3, size, size]` f32 input (golden tests, benchmarks).
    pub fn network_graph(&self, batch: usize) -> Result<Graph> {
        let mut g = Graph::new();
        let x = g.input(Shape::new(batch, 3, self.config.size, self.config.size));
        self.forward(g, x, batch)
    }

    /// Letterbox (or stretch) of packed RGBA8 images + the network.
    pub fn image_graph(&self, sizes: &[ImageSize]) -> Result<Graph> {
        let mut g = Graph::new();
        let pixels = sizes.iter().map(|s| s.width * s.height).sum();
        let raw = g.input(Shape::new(1, 1, 1, pixels));
        let op = Op::Letterbox { images: sizes.to_vec(), size: self.config.size, pad_value: 114.0 / 255.0, stretch: self.stretches() };
        let x = g.push(op, &[raw], "letterbox")?;
        self.forward(g, x, sizes.len())
    }

    /// Detects on network inputs already resized by the caller
    /// (`[n, 3, size, size]` planar RGB in [0, 1]), mapping boxes back to
    /// the `originals` the inputs were made from.
    pub fn detect_tensor(&mut self, input: &[f32], originals: &[ImageSize]) -> Result<Vec<Vec<Detection>>> {
        let n = originals.len();
        if input.len() != n * 3 * self.config.size * self.config.size {
            return Err(EngineError::Input(format!("{} values are not {n} inputs of 3x{s}x{s}", input.len(), s = self.config.size)));
        }
        let graph = self.network_graph(n)?;
        let out = self.device.compile(&graph)?.run(&[bytemuck::cast_slice(input)])?;
        Ok(self.postprocess_batch(&out[0], originals))
    }

    fn postprocess_batch(&self, out: &[f32], sizes: &[ImageSize]) -> Vec<Vec<Detection>> {
        let nc = self.num_classes();
        let cfg = self.config;
        let stretch = self.stretches();
        sizes
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let place = LetterboxPlacement::for_mode(*s, cfg.size, stretch);
                let candidates = match &self.net {
                    Network::Onnx { decode: OnnxDecode::FastestV2, .. } => {
                        crate::models::fastestv2::decode(out, cfg.size, sizes.len(), i, nc, cfg.conf_threshold, cfg.conf_threshold)
                    }
                    _ => {
                        let anchors = out.len() / (sizes.len() * (4 + nc));
                        yolov8_candidates(&out[i * (4 + nc) * anchors..(i + 1) * (4 + nc) * anchors], nc, anchors, cfg.conf_threshold)
                    }
                };
                nms_and_unmap(candidates, place, *s, &cfg)
            })
            .collect()
    }

    /// Detects in a batch of RGBA images: one submission for all of them.
    pub fn detect(&mut self, images: &[&image::RgbaImage]) -> Result<Vec<Vec<Detection>>> {
        self.detect_packed(&crate::embed::sizes_of(images), &crate::embed::pack(images))
    }

    /// As [`detect`](Self::detect), on images already packed one after
    /// another (RGBA8) with their `sizes`: callers that need the packed
    /// pixels again (the re-id crops) pack once.
    pub fn detect_packed(&mut self, sizes: &[ImageSize], packed: &[u8]) -> Result<Vec<Vec<Detection>>> {
        if sizes.is_empty() {
            return Ok(Vec::new());
        }
        let want: usize = sizes.iter().map(|s| s.width * s.height * 4).sum();
        if packed.len() != want {
            return Err(EngineError::Input(format!("{} packed bytes for images needing {want}", packed.len())));
        }
        if let Some(bad) = sizes.iter().find(|s| s.width == 0 || s.height == 0) {
            return Err(EngineError::Input(format!("empty image {}x{}", bad.width, bad.height)));
        }
        if self.compiled.as_ref().is_none_or(|(s, _)| s != sizes) {
            let graph = self.image_graph(sizes)?;
            self.compiled = Some((sizes.to_vec(), self.device.compile(&graph)?));
        }
        let Some((_, compiled)) = self.compiled.as_mut() else { unreachable!("compiled above") };
        let out = compiled.run(&[packed])?;
        Ok(self.postprocess_batch(&out[0], sizes))
    }
}

/// Whether a safetensors file was written by `sheepdog import-onnx` (its
/// header's metadata says `format: sheepdog-onnx-v1`). Only the header is read.
pub fn is_imported_onnx(path: &Path) -> bool {
    use std::io::Read;
    let Ok(mut f) = std::fs::File::open(path) else { return false };
    let mut len = [0u8; 8];
    if f.read_exact(&mut len).is_err() {
        return false;
    }
    // safetensors caps headers at 100 MB; a larger length is not one.
    let n = u64::from_le_bytes(len);
    if n > 100 << 20 {
        return false;
    }
    let mut header = vec![0u8; n as usize];
    if f.read_exact(&mut header).is_err() {
        return false;
    }
    serde_json::from_slice::<serde_json::Value>(&header)
        .ok()
        .is_some_and(|h| h["__metadata__"]["format"] == crate::onnx::model::IMPORTED_FORMAT)
}

/// Score threshold, class-wise NMS and letterbox undo over one image's raw
/// YOLOv8 `[4 + nc, anchors]` output (rows cx, cy, w, h in input pixels,
/// then class probabilities).
pub fn postprocess(raw: &[f32], nc: usize, anchors: usize, place: LetterboxPlacement, image: ImageSize, cfg: &DetectConfig) -> Vec<Detection> {
    nms_and_unmap(yolov8_candidates(raw, nc, anchors, cfg.conf_threshold), place, image, cfg)
}

fn yolov8_candidates(raw: &[f32], nc: usize, anchors: usize, conf: f32) -> Vec<(usize, f32, [f32; 4])> {
    let mut candidates = Vec::new();
    for a in 0..anchors {
        let (mut best, mut best_score) = (0, f32::NEG_INFINITY);
        for k in 0..nc {
            let s = raw[(4 + k) * anchors + a];
            if s > best_score {
                best = k;
                best_score = s;
            }
        }
        // Negated so that a NaN score is rejected too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(best_score > conf) {
            continue;
        }
        let (cx, cy, w, h) = (raw[a], raw[anchors + a], raw[2 * anchors + a], raw[3 * anchors + a]);
        candidates.push((best, best_score, [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]));
    }
    candidates
}

/// Class-wise greedy NMS, then boxes mapped back to original image pixels.
pub fn nms_and_unmap(mut candidates: Vec<(usize, f32, [f32; 4])>, place: LetterboxPlacement, image: ImageSize, cfg: &DetectConfig) -> Vec<Detection> {
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut kept: Vec<(usize, f32, [f32; 4])> = Vec::new();
    for cand in candidates {
        if kept.len() >= cfg.max_detections {
            break;
        }
        if kept.iter().all(|k| k.0 != cand.0 || iou(&k.2, &cand.2) <= cfg.iou_threshold) {
            kept.push(cand);
        }
    }
    kept.into_iter()
        .map(|(class_id, score, b)| {
            let unmap = |v: f32, pad: usize, scale: f32, max: usize| ((v - pad as f32) / scale).clamp(0.0, max as f32);
            Detection {
                class_id,
                class: COCO_CLASSES.get(class_id).map_or_else(|| format!("class{class_id}"), |s| s.to_string()),
                score,
                box_xyxy: [
                    unmap(b[0], place.pad_x, place.scale_x, image.width),
                    unmap(b[1], place.pad_y, place.scale_y, image.height),
                    unmap(b[2], place.pad_x, place.scale_x, image.width),
                    unmap(b[3], place.pad_y, place.scale_y, image.height),
                ],
            }
        })
        .collect()
}

/// Intersection over union of two xyxy boxes.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw_of(boxes: &[([f32; 4], usize, f32)], nc: usize) -> Vec<f32> {
        let a = boxes.len();
        let mut raw = vec![0.0; (4 + nc) * a];
        for (i, (b, cls, score)) in boxes.iter().enumerate() {
            raw[i] = (b[0] + b[2]) / 2.0;
            raw[a + i] = (b[1] + b[3]) / 2.0;
            raw[2 * a + i] = b[2] - b[0];
            raw[3 * a + i] = b[3] - b[1];
            raw[(4 + cls) * a + i] = *score;
        }
        raw
    }

    #[test]
    fn nms_is_class_wise_and_keeps_the_best() {
        let boxes = [
            ([10.0, 10.0, 50.0, 90.0], 0, 0.9),
            ([12.0, 11.0, 51.0, 92.0], 0, 0.8), // overlaps the first person: suppressed
            ([12.0, 11.0, 51.0, 92.0], 1, 0.7), // same box, other class: kept
            ([200.0, 10.0, 240.0, 90.0], 0, 0.6),
            ([300.0, 10.0, 340.0, 90.0], 0, 0.2), // under the threshold
        ];
        let raw = raw_of(&boxes, 2);
        let place = LetterboxPlacement { scale_x: 1.0, scale_y: 1.0, pad_x: 0, pad_y: 0, new_width: 640, new_height: 640 };
        let dets = postprocess(&raw, 2, boxes.len(), place, ImageSize { width: 640, height: 640 }, &DetectConfig::default());
        let got: Vec<(usize, f32)> = dets.iter().map(|d| (d.class_id, d.score)).collect();
        assert_eq!(got, vec![(0, 0.9), (1, 0.7), (0, 0.6)]);
        assert_eq!(dets[0].box_xyxy, [10.0, 10.0, 50.0, 90.0]);
    }

    #[test]
    fn boxes_are_mapped_back_through_the_letterbox() {
        let place = LetterboxPlacement::compute(ImageSize { width: 810, height: 1080 }, 640);
        assert_eq!((place.new_width, place.new_height, place.pad_x, place.pad_y), (480, 640, 80, 0));
        let raw = raw_of(&[([80.0 + 59.259, 100.0, 80.0 + 118.518, 200.0], 0, 0.9)], 1);
        let d = postprocess(&raw, 1, 1, place, ImageSize { width: 810, height: 1080 }, &DetectConfig::default());
        let b = d[0].box_xyxy;
        assert!((b[0] - 100.0).abs() < 1e-2 && (b[2] - 200.0).abs() < 1e-2, "{b:?}");
        assert!((b[1] - 168.75).abs() < 1e-2 && (b[3] - 337.5).abs() < 1e-2, "{b:?}");
    }
}
