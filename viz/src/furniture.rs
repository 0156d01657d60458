//! What makes a picture read at a glance: a title / time stamp line, a
//! legend box and a metre scale bar, each in a corner on a light box. Each
//! returns the rectangle it covers so that the caller can reserve it in its
//! [`LabelPlacer`](crate::LabelPlacer).

use image::{Rgb, RgbImage};

use crate::font::{draw_text, text_size, Weight};
use crate::labels::PxRect;
use crate::palette::{INK, WHITE};
use crate::shapes::{cross, disc, fill_polygon_alpha, fill_rect_alpha, outlined_line, rect_outline, thick_line};

/// Which corner of the picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    TopLeft,
    TopRight,
    BottomLeft,
    BottomRight,
}

/// The sample drawn beside a legend entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A line of this width.
    Line(Rgb<u8>, f32),
    /// A thick line over an ink outline (as danger edges are drawn).
    OutlinedLine(Rgb<u8>, f32),
    Disc(Rgb<u8>),
    /// A filled square (a map cell class).
    Square(Rgb<u8>),
    /// A translucent area with an outline (a crowd hull).
    Area(Rgb<u8>),
    Cross(Rgb<u8>),
    /// A hollow square (a box).
    Frame(Rgb<u8>),
}

#[derive(Debug, Clone)]
pub struct LegendEntry {
    pub mark: Mark,
    pub text: String,
}

impl LegendEntry {
    pub fn new(mark: Mark, text: impl Into<String>) -> Self {
        Self { mark, text: text.into() }
    }
}

/// Margin between a corner box and the picture's edge, pixels.
fn margin(px: f32) -> i32 {
    (0.6 * px).round() as i32
}

fn at_corner(img: &RgbImage, corner: Corner, w: u32, h: u32, m: i32) -> (i32, i32) {
    let (iw, ih) = (img.width() as i32, img.height() as i32);
    match corner {
        Corner::TopLeft => (m, m),
        Corner::TopRight => (iw - m - w as i32, m),
        Corner::BottomLeft => (m, ih - m - h as i32),
        Corner::BottomRight => (iw - m - w as i32, ih - m - h as i32),
    }
}

/// One or more lines of text (title first, in bold) on a light box in a corner.
pub fn title(img: &mut RgbImage, corner: Corner, lines: &[&str], px: f32) -> PxRect {
    let pad = (0.4 * px).round() as u32;
    let sizes: Vec<(u32, u32)> = lines.iter().enumerate().map(|(i, l)| text_size(l, if i == 0 { px } else { 0.85 * px }, if i == 0 { Weight::Bold } else { Weight::Regular })).collect();
    let w = sizes.iter().map(|s| s.0).max().unwrap_or(0) + 2 * pad;
    let h = sizes.iter().map(|s| s.1).sum::<u32>() + 2 * pad;
    let (x, y) = at_corner(img, corner, w, h, margin(px));
    fill_rect_alpha(img, x, y, w, h, WHITE, 0.85);
    let mut ty = y + pad as i32;
    for (i, (l, s)) in lines.iter().zip(&sizes).enumerate() {
        let (size, weight) = if i == 0 { (px, Weight::Bold) } else { (0.85 * px, Weight::Regular) };
        draw_text(img, x + pad as i32, ty, l, size, weight, INK);
        ty += s.1 as i32;
    }
    PxRect::new(x, y, w, h)
}

/// A legend: one row per entry, its mark then its text, on a light box.
pub fn legend(img: &mut RgbImage, corner: Corner, entries: &[LegendEntry], px: f32) -> PxRect {
    if entries.is_empty() {
        return PxRect::new(0, 0, 0, 0);
    }
    let pad = (0.5 * px).round() as u32;
    let mark_w = (2.0 * px).round() as u32;
    let row_h = (1.35 * px).round() as u32;
    let text_w = entries.iter().map(|e| text_size(&e.text, px, Weight::Regular).0).max().unwrap_or(0);
    let w = pad + mark_w + pad + text_w + pad;
    let h = pad + row_h * entries.len() as u32 + pad / 2;
    let (x, y) = at_corner(img, corner, w, h, margin(px));
    fill_rect_alpha(img, x, y, w, h, WHITE, 0.88);
    rect_outline(img, x, y, w, h, 1, Rgb([150, 150, 150]));
    for (i, e) in entries.iter().enumerate() {
        let top = y + pad as i32 + (i as u32 * row_h) as i32;
        let cy = top as f32 + 0.5 * row_h as f32 - 0.1 * px;
        let (mx0, mx1) = ((x + pad as i32) as f32, (x + (pad + mark_w) as i32) as f32);
        let mc = 0.5 * (mx0 + mx1);
        let s = 0.35 * px;
        match e.mark {
            Mark::Line(c, width) => thick_line(img, (mx0, cy), (mx1, cy), width, c),
            Mark::OutlinedLine(c, width) => outlined_line(img, (mx0 + 2.0, cy), (mx1 - 2.0, cy), width, c, 1.5, INK),
            Mark::Disc(c) => {
                disc(img, (mc, cy), s + 1.0, INK);
                disc(img, (mc, cy), s, c);
            }
            Mark::Square(c) => {
                fill_rect_alpha(img, (mc - s) as i32, (cy - s) as i32, (2.0 * s) as u32, (2.0 * s) as u32, c, 1.0);
                rect_outline(img, (mc - s) as i32, (cy - s) as i32, (2.0 * s) as u32, (2.0 * s) as u32, 1, Rgb([120, 120, 120]));
            }
            Mark::Area(c) => {
                let sq = [(mx0, cy - s), (mx1, cy - s), (mx1, cy + s), (mx0, cy + s)];
                fill_polygon_alpha(img, &sq, c, 0.3);
                crate::shapes::polygon_outline(img, &sq, 2.0, c);
            }
            Mark::Cross(c) => cross(img, (mc, cy), s, 0.18 * px, c),
            Mark::Frame(c) => rect_outline(img, (mc - 1.3 * s) as i32, (cy - s) as i32, (2.6 * s) as u32, (2.0 * s) as u32, 2, c),
        }
        draw_text(img, x + (pad + mark_w + pad) as i32, top, &e.text, px, Weight::Regular, INK);
    }
    PxRect::new(x, y, w, h)
}

/// The bar's length, metres: the largest of 1-2-5 x 10^k that fits in
/// `max_px` (None when not even 1 cm does).
pub fn nice_length_m(px_per_m: f64, max_px: f64) -> Option<f64> {
    if !(px_per_m.is_finite() && px_per_m > 0.0 && max_px > 0.0) {
        return None;
    }
    let max_m = max_px / px_per_m;
    let mut best = None;
    for k in -2..=5 {
        for m in [1.0, 2.0, 5.0] {
            let l = m * 10f64.powi(k);
            if l <= max_m {
                best = Some(l);
            }
        }
    }
    best
}

fn metres_text(l: f64) -> String {
    if l >= 1.0 { format!("{l:.0} m") } else { format!("{:.0} cm", l * 100.0) }
}

/// A metre scale bar (black and white halves, end ticks, its length written
/// above) in a corner, at most a fifth of the picture's width.
pub fn scale_bar(img: &mut RgbImage, corner: Corner, px_per_m: f64, px: f32) -> PxRect {
    let Some(len_m) = nice_length_m(px_per_m, 0.2 * img.width() as f64) else { return PxRect::new(0, 0, 0, 0) };
    let bar_px = (len_m * px_per_m).round() as u32;
    let text = metres_text(len_m);
    let (tw, th) = text_size(&text, px, Weight::Bold);
    let pad = (0.4 * px).round() as u32;
    let bar_h = (0.35 * px).round().max(4.0) as u32;
    let w = bar_px.max(tw) + 2 * pad;
    let h = th + bar_h + 2 * pad;
    let (x, y) = at_corner(img, corner, w, h, margin(px));
    fill_rect_alpha(img, x, y, w, h, WHITE, 0.85);
    let bx = x + pad as i32;
    let by = y + (pad + th) as i32;
    draw_text(img, bx + (bar_px as i32 - tw as i32) / 2, y + pad as i32 / 2, &text, px, Weight::Bold, INK);
    let half = bar_px / 2;
    fill_rect_alpha(img, bx, by, half, bar_h, INK, 1.0);
    fill_rect_alpha(img, bx + half as i32, by, bar_px - half, bar_h, WHITE, 1.0);
    rect_outline(img, bx, by, bar_px, bar_h, 1, INK);
    PxRect::new(x, y, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bar_is_its_length_in_pixels() {
        assert_eq!(nice_length_m(10.0, 200.0), Some(20.0));
        assert_eq!(nice_length_m(40.0, 130.0), Some(2.0));
        assert_eq!(nice_length_m(0.0, 130.0), None);
        let mut img = RgbImage::from_pixel(500, 300, Rgb([200, 230, 200]));
        let r = scale_bar(&mut img, Corner::BottomLeft, 10.0, 14.0);
        assert!(r.inside(500, 300), "{r:?}");
        // The bar is 100 px (10 m at 10 px/m, the largest 1-2-5 under 500 / 5 px): the ink
        // half is 50 px long on the bar's middle row.
        // Box height: text 14 + bar 5 + 2 x 6 padding; the bar's rows are 20..25 from its top.
        assert_eq!(r.h, 31);
        let row = (r.y + 22) as u32;
        let ink = (0..500).filter(|&x| *img.get_pixel(x, row) == INK).count();
        assert!((49..=53).contains(&ink), "{ink} ink pixels on the bar's row");
    }

    #[test]
    fn legend_lists_every_entry_inside_the_picture() {
        let mut img = RgbImage::from_pixel(300, 200, Rgb([0, 0, 0]));
        let entries = [LegendEntry::new(Mark::Line(Rgb([0, 170, 0]), 2.0), "safe"), LegendEntry::new(Mark::OutlinedLine(Rgb([225, 0, 0]), 4.0), "danger < 1 m")];
        let r = legend(&mut img, Corner::TopRight, &entries, 14.0);
        assert!(r.inside(300, 200));
        assert_eq!(r.x + r.w as i32, 300 - 8, "flush with the right margin");
        let green = img.pixels().filter(|p| **p == Rgb([0, 170, 0])).count();
        let red = img.pixels().filter(|p| **p == Rgb([225, 0, 0])).count();
        assert!(green > 20 && red > 40, "green {green} red {red}");
        assert_eq!(*img.get_pixel(5, 195), Rgb([0, 0, 0]), "nothing outside the box");
    }
}
