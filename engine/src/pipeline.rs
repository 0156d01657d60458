//! The camera half of the perception cycle: detect on all cameras in one
//! submission, then embed every person in one more, the crops cut from the
//! pixels the detector already put on the device.

use crate::detect::{Detection, Detector};
use crate::embed::{pack, sizes_of, CropBox, Embedder};
use crate::error::Result;

/// COCO's person class.
pub const PERSON: usize = 0;

#[derive(Clone, Debug)]
pub struct PersonObservation {
    pub detection: Detection,
    /// L2-normalised appearance embedding.
    pub embedding: Vec<f32>,
}

/// People with their embeddings, per image.
pub fn detect_people(detector: &mut Detector, embedder: &mut Embedder, images: &[&image::RgbaImage]) -> Result<Vec<Vec<PersonObservation>>> {
    let sizes = sizes_of(images);
    let packed = pack(images);
    let detections = detector.detect_packed(&sizes, &packed)?;
    let mut boxes = Vec::new();
    let mut owners = Vec::new();
    for (i, dets) in detections.iter().enumerate() {
        for d in dets.iter().filter(|d| d.class_id == PERSON) {
            boxes.push(CropBox { image: i, xyxy: d.box_xyxy });
            owners.push((i, d.clone()));
        }
    }
    let mut out: Vec<Vec<PersonObservation>> = vec![Vec::new(); images.len()];
    if boxes.is_empty() {
        return Ok(out);
    }
    let embeddings = match detector.compiled_graph() {
        Some(graph) => embedder.embed_sharing(&sizes, &packed, &boxes, graph)?,
        None => embedder.embed(images, &boxes)?,
    };
    for ((i, detection), embedding) in owners.into_iter().zip(embeddings) {
        out[i].push(PersonObservation { detection, embedding });
    }
    Ok(out)
}
