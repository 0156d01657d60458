//! Labelled boxes drawn onto an image (`sheepdog detect --draw`): a class
//! coloured frame and a filled label with the class name and score, in an
//! embedded 8x8 bitmap font so that output is identical on every machine.

use image::{Rgba, RgbaImage};

use crate::detect::Detection;

/// Ultralytics' palette, so drawings look like the tools people know.
const PALETTE: [[u8; 3]; 20] = [
    [255, 56, 56], [255, 157, 151], [255, 112, 31], [255, 178, 29], [207, 210, 49],
    [72, 249, 10], [146, 204, 23], [61, 219, 134], [26, 147, 52], [0, 212, 187],
    [44, 153, 168], [0, 194, 255], [52, 69, 147], [100, 115, 255], [0, 24, 236],
    [132, 56, 255], [82, 0, 133], [203, 56, 255], [255, 149, 200], [255, 55, 199],
];

pub fn class_colour(class_id: usize) -> Rgba<u8> {
    let [r, g, b] = PALETTE[class_id % PALETTE.len()];
    Rgba([r, g, b, 255])
}

/// Frame line width and font scale grow with the image so labels stay legible.
fn scale_for(img: &RgbaImage) -> (u32, u32) {
    let side = img.width().max(img.height());
    let line = (side / 400).clamp(1, 6);
    let font = (side / 500).clamp(1, 4);
    (line, font)
}

pub fn draw_detections(img: &mut RgbaImage, detections: &[Detection]) {
    let (line, font) = scale_for(img);
    for d in detections {
        let colour = class_colour(d.class_id);
        let [x1, y1, x2, y2] = d.box_xyxy.map(|v| v.round().max(0.0) as u32);
        draw_frame(img, x1, y1, x2, y2, line, colour);
        let text = format!("{} {:.2}", d.class, d.score);
        let (tw, th) = (text.len() as u32 * 8 * font + 2 * font, 8 * font + 2 * font);
        // Label above the box (inside it when the box touches the top edge),
        // shifted left when it would run off the right edge.
        let ty = if y1 >= th { y1 - th } else { y1 };
        let tx = x1.min(img.width().saturating_sub(tw));
        fill_rect(img, tx, ty, tw, th, colour);
        draw_text(img, tx + font, ty + font, &text, font, Rgba([255, 255, 255, 255]));
    }
}

fn put(img: &mut RgbaImage, x: u32, y: u32, c: Rgba<u8>) {
    if x < img.width() && y < img.height() {
        img.put_pixel(x, y, c);
    }
}

fn fill_rect(img: &mut RgbaImage, x: u32, y: u32, w: u32, h: u32, c: Rgba<u8>) {
    for yy in y..y.saturating_add(h) {
        for xx in x..x.saturating_add(w) {
            put(img, xx, yy, c);
        }
    }
}

fn draw_frame(img: &mut RgbaImage, x1: u32, y1: u32, x2: u32, y2: u32, line: u32, c: Rgba<u8>) {
    let (w, h) = (x2.saturating_sub(x1) + 1, y2.saturating_sub(y1) + 1);
    fill_rect(img, x1, y1, w, line, c);
    fill_rect(img, x1, y2.saturating_sub(line - 1), w, line, c);
    fill_rect(img, x1, y1, line, h, c);
    fill_rect(img, x2.saturating_sub(line - 1), y1, line, h, c);
}

/// Draws ASCII text (other characters as '?') with the 8x8 font scaled by `scale`.
pub fn draw_text(img: &mut RgbaImage, x: u32, y: u32, text: &str, scale: u32, c: Rgba<u8>) {
    for (i, ch) in text.chars().enumerate() {
        let code = if ch.is_ascii() { ch as usize } else { '?' as usize };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let gx = x + i as u32 * 8 * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    fill_rect(img, gx + col * scale, y + row as u32 * scale, scale, scale, c);
                }
            }
        }
    }
}
