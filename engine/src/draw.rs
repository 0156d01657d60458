//! Labelled boxes drawn onto an image (`sheepdog detect --out`), as
//! Ultralytics draws them: a frame in the class's colour and a filled tab
//! with the class name and score (the shared drawing of `sheepdog-viz`,
//! DejaVu Sans embedded, so output is identical on every machine).

use image::{Rgb, RgbImage};
use sheepdog_viz::{boxes::draw_box_label, LabelPlacer};

use crate::detect::Detection;

/// Ultralytics' palette colour of a class.
pub fn class_colour(class_id: usize) -> Rgb<u8> {
    sheepdog_viz::id_colour(class_id as u64)
}

/// Draws every detection, the most confident first so that its tab gets
/// the place above its box when tabs compete for room.
pub fn draw_detections(img: &mut RgbImage, detections: &[Detection]) {
    let mut placer = LabelPlacer::new(img.width(), img.height());
    let mut order: Vec<&Detection> = detections.iter().collect();
    order.sort_by(|a, b| b.score.total_cmp(&a.score));
    for d in order {
        draw_box_label(img, &mut placer, d.box_xyxy, &format!("{} {:.2}", d.class, d.score), class_colour(d.class_id));
    }
}
