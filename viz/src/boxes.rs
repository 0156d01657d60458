//! Boxes as Ultralytics draws them: a frame in the box's colour, `lw`
//! pixels wide, and a filled tab of the same colour holding the label (class
//! and score, or the track ID), above the box's top-left corner, or just
//! inside the box when there is no room above; the tab moves left to stay
//! in the picture. Tabs avoid each other: when the place above is taken by
//! an earlier tab, the tab goes inside the box's top, then below its bottom.

use image::{Rgb, RgbImage};

use crate::font::{draw_text, text_size, Weight};
use crate::labels::{LabelPlacer, PxRect};
use crate::palette::text_colour_on;
use crate::shapes::{fill_rect_alpha, rect_outline};

/// Ultralytics' line width for a picture: `max(round((w + h) / 2 * 0.003), 2)`.
pub fn line_width_for(width: u32, height: u32) -> u32 {
    ((0.5 * (width + height) as f64 * 0.003).round() as u32).max(2)
}

/// The tab's text size: about what Ultralytics' cv2 path gives (`fontScale = lw / 3`).
pub fn tab_px_for(width: u32, height: u32) -> f32 {
    (0.5 * (width + height) as f32 * 0.022).round().max(12.0)
}

/// Draws one box `[x0, y0, x1, y1]` (pixels) with its tab; returns the tab's rectangle.
pub fn draw_box_label(img: &mut RgbImage, placer: &mut LabelPlacer, box_xyxy: [f32; 4], text: &str, colour: Rgb<u8>) -> Option<PxRect> {
    if !box_xyxy.iter().all(|v| v.is_finite()) {
        return None;
    }
    let (iw, ih) = (img.width() as i32, img.height() as i32);
    let lw = line_width_for(img.width(), img.height());
    let clamp_x = |v: f32| (v.round() as i64).clamp(0, iw as i64 - 1) as i32;
    let clamp_y = |v: f32| (v.round() as i64).clamp(0, ih as i64 - 1) as i32;
    let (x0, y0, x1, y1) = (clamp_x(box_xyxy[0].min(box_xyxy[2])), clamp_y(box_xyxy[1].min(box_xyxy[3])), clamp_x(box_xyxy[0].max(box_xyxy[2])), clamp_y(box_xyxy[1].max(box_xyxy[3])));
    rect_outline(img, x0, y0, (x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32, lw, colour);
    if text.is_empty() {
        return None;
    }
    let px = tab_px_for(img.width(), img.height());
    let (tw, th) = text_size(text, px, Weight::Regular);
    let pad = (0.25 * px).round() as u32;
    let (w, h) = (tw + 2 * pad, th);
    let left = x0.min(iw - w as i32).max(0);
    let candidates = [(left, y0 - h as i32), (left, y0), (left, y1 + 1), (left, y1 + 1 - h as i32)];
    let tab = placer.place_first_free(&candidates, (w, h));
    fill_rect_alpha(img, tab.x, tab.y, w, h, colour, 1.0);
    draw_text(img, tab.x + pad as i32, tab.y, text, px, Weight::Regular, text_colour_on(colour));
    Some(tab)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tab_above_the_box_then_inside_when_taken_or_no_room() {
        let mut img = RgbImage::from_pixel(320, 240, Rgb([40, 40, 40]));
        let mut placer = LabelPlacer::new(320, 240);
        let red = Rgb([255, 56, 56]);
        let a = draw_box_label(&mut img, &mut placer, [50.0, 100.0, 120.0, 200.0], "person 0.91", red).unwrap();
        assert_eq!((a.x, a.y + a.h as i32), (50, 100), "tab sits on the box's top edge: {a:?}");
        assert_eq!(*img.get_pixel(50, 150), red, "frame on the left edge");
        assert_eq!(*img.get_pixel(80, 150), Rgb([40, 40, 40]), "inside untouched");
        // A second box with the same top-left: its tab cannot go above (taken), goes inside.
        let b = draw_box_label(&mut img, &mut placer, [50.0, 100.0, 140.0, 220.0], "id 7", red).unwrap();
        assert_eq!(b.y, 100);
        // A box at the top edge: no room above, the tab is inside.
        let c = draw_box_label(&mut img, &mut placer, [200.0, 0.0, 260.0, 60.0], "bus 0.5", red).unwrap();
        assert_eq!(c.y, 0);
        // At the right edge: shifted left to stay in the picture.
        let d = draw_box_label(&mut img, &mut placer, [300.0, 120.0, 319.0, 160.0], "car 0.66", red).unwrap();
        assert!(d.x + d.w as i32 <= 320, "{d:?}");
    }
}
