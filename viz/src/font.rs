//! The bundled font: DejaVu Sans (regular and bold) from the `dejavu` crate,
//! parsed once.

use std::sync::OnceLock;

use ab_glyph::{FontRef, PxScale};

/// Regular or bold face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weight {
    Regular,
    Bold,
}

/// The parsed face. The bytes are compiled in, so parsing cannot fail on a
/// given build; a failure would be a broken build of the `dejavu` crate.
pub fn face(weight: Weight) -> &'static FontRef<'static> {
    static REGULAR: OnceLock<FontRef<'static>> = OnceLock::new();
    static BOLD: OnceLock<FontRef<'static>> = OnceLock::new();
    let (cell, bytes) = match weight {
        Weight::Regular => (&REGULAR, dejavu::sans::regular()),
        Weight::Bold => (&BOLD, dejavu::sans::bold()),
    };
    cell.get_or_init(|| FontRef::try_from_slice(bytes).expect("the embedded DejaVu Sans parses"))
}

/// Width and height (the face's line height) of `text` at `px` pixels.
pub fn text_size(text: &str, px: f32, weight: Weight) -> (u32, u32) {
    imageproc::drawing::text_size(PxScale::from(px), face(weight), text)
}

/// Draws `text` with its top-left corner at (x, y), anti-aliased over the picture.
pub fn draw_text(img: &mut image::RgbImage, x: i32, y: i32, text: &str, px: f32, weight: Weight, colour: image::Rgb<u8>) {
    if text.is_empty() || !px.is_finite() || px <= 0.0 {
        return;
    }
    imageproc::drawing::draw_text_mut(img, colour, x, y, PxScale::from(px), face(weight), text);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_has_the_size_the_font_gives_and_draws_inside_it() {
        let (w, h) = text_size("ID 12", 20.0, Weight::Bold);
        // ab_glyph's scale is the line height (ascent - descent: 1.164 em of
        // DejaVu Sans); "ID 12" in bold is about 3 em, 51 px, wide.
        assert_eq!(h, 20, "line height at 20 px");
        assert!((45..65).contains(&w), "width {w}");
        let mut img = image::RgbImage::from_pixel(80, 30, image::Rgb([255, 255, 255]));
        draw_text(&mut img, 2, 2, "ID 12", 20.0, Weight::Bold, image::Rgb([0, 0, 0]));
        let dark: Vec<(u32, u32)> = img.enumerate_pixels().filter(|(_, _, p)| p[0] < 128).map(|(x, y, _)| (x, y)).collect();
        assert!(dark.len() > 60, "{} dark pixels", dark.len());
        assert!(dark.iter().all(|&(x, y)| x >= 2 && x < 2 + w && y >= 2 && y < 2 + h), "ink outside the text box");
    }
}
