//! Person re-identification embeddings (OSNet or any ONNX re-id network
//! with an `[1, 3, H, W]` input): crop + resize + normalise on the engine,
//! every crop of every camera through the network in one submission,
//! L2-normalised vectors out. With [`Embedder::embed_sharing`] the crops
//! are cut from the very device buffer the detector's pixels were uploaded
//! to: the pixels never travel back to the host between detection and re-id.

use std::path::Path;

use crate::device::{CompiledGraph, Device};
use crate::error::{EngineError, Result};
use crate::graph::{Graph, ImageSize, Op, Shape};
use crate::onnx::{import_into, ImportOptions, OnnxModel};

/// ImageNet normalisation, as OSNet and most re-id networks are trained.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A person box in image `image` of the batch, in that image's pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropBox {
    pub image: usize,
    pub xyxy: [f32; 4],
}

pub struct Embedder {
    device: Device,
    model: OnnxModel,
    pub height: usize,
    pub width: usize,
    pub dim: usize,
    model_name: String,
    /// Compiled crop+network graphs by (image sizes, batch), most recent last.
    compiled: Vec<((Vec<ImageSize>, usize), CompiledGraph)>,
}

/// Compiled batch sizes kept at once (each holds its activations).
const COMPILED_KEPT: usize = 4;

/// The batch a graph is compiled for: the number of crops rounded up to a
/// multiple of 4, so a changing number of people reuses a few compiled
/// graphs while computing at most 3 padding crops (a power of two wasted up
/// to half the work: 18 people ran as 32).
fn batch_for(crops: usize) -> usize {
    crops.div_ceil(4) * 4
}

impl Embedder {
    /// Loads an `.onnx` file or an `import-onnx` safetensors file.
    pub fn load(device: Device, path: &Path) -> Result<Self> {
        let model = if path.extension().is_some_and(|e| e == "onnx") { OnnxModel::load(path)? } else { OnnxModel::load_safetensors(path)? };
        let werr = |reason: String| EngineError::Weights { path: path.to_path_buf(), reason };
        let input = model.structure.inputs.first().ok_or_else(|| werr("the model has no input".into()))?;
        let (height, width) = match input.dims.as_slice() {
            [_, Some(3), Some(h), Some(w)] if *h > 0 && *w > 0 => (*h as usize, *w as usize),
            other => return Err(werr(format!("re-id input must be Nx3xHxW, got {other:?}"))),
        };
        let probe = crate::onnx::import(&model, ImportOptions::default())?;
        let dim = match probe.output_dims.first().map(Vec::as_slice) {
            Some([1, d]) => *d,
            other => return Err(werr(format!("re-id output must be [1, D], got {other:?}"))),
        };
        let model_name = path.file_stem().map_or("reid".into(), |s| s.to_string_lossy().into_owned());
        Ok(Self { device, model, height, width, dim, model_name, compiled: Vec::new() })
    }

    pub fn model_name(&self) -> &str {
        &self.model_name
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The network alone on `batch` normalised crops `[batch, 3, H, W]`.
    pub fn network_graph(&self, batch: usize) -> Result<Graph> {
        let mut g = Graph::new();
        let x = g.input(Shape::new(batch, 3, self.height, self.width));
        Ok(import_into(&self.model, ImportOptions { batch: Some(batch) }, g, Some(&[x]))?.graph)
    }

    /// Packed RGBA8 images + a box table of `max_boxes` rows -> embeddings.
    pub fn crop_graph(&self, sizes: &[ImageSize], max_boxes: usize) -> Result<Graph> {
        let mut g = Graph::new();
        let pixels = g.input(Shape::new(1, 1, 1, sizes.iter().map(|s| s.width * s.height).sum()));
        let boxes = g.input(Shape::new(1, 1, 1, 8 * max_boxes));
        let op = Op::CropResize { images: sizes.to_vec(), max_boxes, out_h: self.height, out_w: self.width, mean: IMAGENET_MEAN, std: IMAGENET_STD };
        let crops = g.push(op, &[pixels, boxes], "crops")?;
        Ok(import_into(&self.model, ImportOptions { batch: Some(max_boxes) }, g, Some(&[crops]))?.graph)
    }

    /// Embeddings of normalised crops (`n` of them, planar `[n, 3, H, W]`).
    pub fn embed_tensor(&mut self, crops: &[f32], n: usize) -> Result<Vec<Vec<f32>>> {
        if crops.len() != n * 3 * self.height * self.width {
            return Err(EngineError::Input(format!("{} values are not {n} crops of 3x{}x{}", crops.len(), self.height, self.width)));
        }
        let out = self.device.compile(&self.network_graph(n)?)?.run(&[bytemuck::cast_slice(crops)])?;
        Ok(normalised_rows(&out[0], self.dim, n))
    }

    /// Embeddings of `boxes` in `images` (one submission for all of them).
    pub fn embed(&mut self, images: &[&image::RgbaImage], boxes: &[CropBox]) -> Result<Vec<Vec<f32>>> {
        let sizes = sizes_of(images);
        let packed = pack(images);
        self.run(&sizes, boxes, &packed, None)
    }

    /// As [`embed`](Self::embed), reading the pixels from `detector_graph`'s
    /// input buffer where it is on a GPU (the same images, already uploaded
    /// by the detector's last run); `packed` is used by the CPU backend.
    pub fn embed_sharing(&mut self, sizes: &[ImageSize], packed: &[u8], boxes: &[CropBox], detector_graph: &CompiledGraph) -> Result<Vec<Vec<f32>>> {
        self.run(sizes, boxes, packed, Some(detector_graph))
    }

    fn run(&mut self, sizes: &[ImageSize], boxes: &[CropBox], packed: &[u8], share: Option<&CompiledGraph>) -> Result<Vec<Vec<f32>>> {
        if boxes.is_empty() {
            return Ok(Vec::new());
        }
        let table = box_table(sizes, boxes)?;
        let max_boxes = batch_for(boxes.len());
        let mut rows = table;
        rows.resize(8 * max_boxes, 0.0);
        let key = (sizes.to_vec(), max_boxes);
        // Graphs for other image sizes go: a sharing graph reads the buffer
        // of the detector graph compiled for its sizes, and the detector
        // keeps only its latest one.
        self.compiled.retain(|(k, _)| k.0 == key.0);
        match self.compiled.iter().position(|(k, _)| *k == key) {
            Some(i) => {
                let entry = self.compiled.remove(i);
                self.compiled.push(entry);
            }
            None => {
                let graph = self.crop_graph(sizes, max_boxes)?;
                let compiled = match share {
                    Some(other) => self.device.compile_sharing(&graph, 0, other, 0)?,
                    None => self.device.compile(&graph)?,
                };
                if self.compiled.len() >= COMPILED_KEPT {
                    self.compiled.remove(0);
                }
                self.compiled.push((key, compiled));
            }
        }
        let Some((_, compiled)) = self.compiled.last_mut() else { unreachable!("compiled above") };
        let box_bytes: &[u8] = bytemuck::cast_slice(&rows);
        let out = if share.is_some() && compiled.is_gpu() {
            compiled.run_resident(&[None, Some(box_bytes)], &[packed, box_bytes])?
        } else {
            compiled.run(&[packed, box_bytes])?
        };
        Ok(normalised_rows(&out[0], self.dim, boxes.len()))
    }
}

pub fn sizes_of(images: &[&image::RgbaImage]) -> Vec<ImageSize> {
    images.iter().map(|i| ImageSize { width: i.width() as usize, height: i.height() as usize }).collect()
}

pub fn pack(images: &[&image::RgbaImage]) -> Vec<u8> {
    let mut packed = Vec::with_capacity(images.iter().map(|i| i.as_raw().len()).sum());
    for img in images {
        packed.extend_from_slice(img.as_raw());
    }
    packed
}

/// Validates boxes (clipping them to their image) into table rows.
fn box_table(sizes: &[ImageSize], boxes: &[CropBox]) -> Result<Vec<f32>> {
    let mut table = Vec::with_capacity(8 * boxes.len());
    for (i, b) in boxes.iter().enumerate() {
        let Some(size) = sizes.get(b.image) else {
            return Err(EngineError::Input(format!("box {i} refers to image {} of {}", b.image, sizes.len())));
        };
        let [x1, y1, x2, y2] = b.xyxy;
        if b.xyxy.iter().any(|v| !v.is_finite()) {
            return Err(EngineError::Input(format!("box {i} {:?} has a non-finite coordinate", b.xyxy)));
        }
        let (cx1, cy1) = (x1.max(0.0), y1.max(0.0));
        let (cx2, cy2) = (x2.min(size.width as f32), y2.min(size.height as f32));
        if cx2 - cx1 < 1.0 || cy2 - cy1 < 1.0 {
            return Err(EngineError::Input(format!(
                "box {i} {:?} is empty or outside its {}x{} image",
                b.xyxy, size.width, size.height
            )));
        }
        table.extend([b.image as f32, cx1, cy1, cx2, cy2, 1.0, 0.0, 0.0]);
    }
    Ok(table)
}

fn normalised_rows(out: &[f32], dim: usize, n: usize) -> Vec<Vec<f32>> {
    (0..n)
        .map(|i| {
            let row = &out[i * dim..(i + 1) * dim];
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
            row.iter().map(|v| v / norm).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_boxes_are_named() {
        let sizes = [ImageSize { width: 100, height: 50 }];
        let b = |x1, y1, x2, y2| CropBox { image: 0, xyxy: [x1, y1, x2, y2] };
        assert!(box_table(&sizes, &[b(10.0, 10.0, 10.0, 40.0)]).unwrap_err().to_string().contains("box 0"));
        assert!(box_table(&sizes, &[b(0.0, 0.0, 5.0, 5.0), b(200.0, 0.0, 300.0, 40.0)]).unwrap_err().to_string().contains("box 1"));
        assert!(box_table(&sizes, &[b(f32::NAN, 0.0, 5.0, 5.0)]).is_err());
        assert!(box_table(&sizes, &[CropBox { image: 3, xyxy: [0.0, 0.0, 5.0, 5.0] }]).unwrap_err().to_string().contains("image 3"));
        // Partly outside: clipped.
        assert_eq!(box_table(&sizes, &[b(-5.0, 10.0, 120.0, 60.0)]).unwrap(), vec![0.0, 0.0, 10.0, 100.0, 50.0, 1.0, 0.0, 0.0]);
    }
}
