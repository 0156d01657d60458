//! Text on a filled box, and the greedy placement that keeps labels from
//! covering each other: every label tries positions around its anchor in a
//! fixed order and takes the first that is inside the picture and free of
//! everything placed or reserved before it.

use image::{Rgb, RgbImage};

use crate::font::{draw_text, text_size, Weight};
use crate::palette::{text_colour_on, WHITE};
use crate::shapes::fill_rect_alpha;

/// An axis-aligned rectangle in pixels (x, y: top-left corner).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PxRect {
    pub x: i32,
    pub y: i32,
    pub w: u32,
    pub h: u32,
}

impl PxRect {
    pub fn new(x: i32, y: i32, w: u32, h: u32) -> Self {
        Self { x, y, w, h }
    }
    /// The rectangle `r` pixels around a point.
    pub fn around(c: (f32, f32), r: f32) -> Self {
        let r = r.max(0.0);
        Self::new((c.0 - r).floor() as i32, (c.1 - r).floor() as i32, (2.0 * r).ceil() as u32 + 1, (2.0 * r).ceil() as u32 + 1)
    }
    fn right(&self) -> i64 {
        self.x as i64 + self.w as i64
    }
    fn bottom(&self) -> i64 {
        self.y as i64 + self.h as i64
    }
    /// Area shared with `o`, pixels.
    pub fn overlap(&self, o: &PxRect) -> i64 {
        let w = self.right().min(o.right()) - (self.x.max(o.x) as i64);
        let h = self.bottom().min(o.bottom()) - (self.y.max(o.y) as i64);
        if w > 0 && h > 0 { w * h } else { 0 }
    }
    pub fn inside(&self, width: u32, height: u32) -> bool {
        self.x >= 0 && self.y >= 0 && self.right() <= width as i64 && self.bottom() <= height as i64
    }
}

/// What a label says and how it looks.
#[derive(Debug, Clone)]
pub struct Label {
    pub text: String,
    /// Text size, pixels.
    pub px: f32,
    pub weight: Weight,
    /// Box colour; the text is black or white, whichever reads on it.
    pub background: Rgb<u8>,
    /// Box opacity (1: opaque).
    pub alpha: f32,
}

impl Label {
    /// Bold text on an opaque box of `background`.
    pub fn new(text: impl Into<String>, px: f32, background: Rgb<u8>) -> Self {
        Self { text: text.into(), px, weight: Weight::Bold, background, alpha: 1.0 }
    }
    /// Regular text on a nearly opaque white box (notes over a map).
    pub fn note(text: impl Into<String>, px: f32) -> Self {
        Self { text: text.into(), px, weight: Weight::Regular, background: WHITE, alpha: 0.85 }
    }
    fn pad(&self) -> u32 {
        (0.2 * self.px).round().max(2.0) as u32
    }
}

/// The box a label takes: the text plus its padding.
pub fn label_size(label: &Label) -> (u32, u32) {
    let (w, h) = text_size(&label.text, label.px, label.weight);
    let pad = label.pad();
    (w + 2 * pad, h + pad)
}

/// Draws the label's box with its top-left corner at (x, y).
pub fn draw_label(img: &mut RgbImage, x: i32, y: i32, label: &Label) -> PxRect {
    let (w, h) = label_size(label);
    fill_rect_alpha(img, x, y, w, h, label.background, label.alpha);
    let pad = label.pad() as i32;
    draw_text(img, x + pad, y + pad / 2, &label.text, label.px, label.weight, text_colour_on(label.background));
    PxRect::new(x, y, w, h)
}

/// Keeps the rectangles already taken in one picture.
#[derive(Debug, Clone)]
pub struct LabelPlacer {
    width: u32,
    height: u32,
    taken: Vec<PxRect>,
}

impl LabelPlacer {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, taken: Vec::new() }
    }

    /// Marks an area no later label may cover (a legend, a person's marker).
    pub fn reserve(&mut self, r: PxRect) {
        self.taken.push(r);
    }

    /// Marks a line `width` pixels wide (a warning or danger edge) so that no
    /// label covers it: squares along it, one every few pixels.
    pub fn reserve_line(&mut self, a: (f32, f32), b: (f32, f32), width: f32) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt();
        if !len.is_finite() || len > 8192.0 {
            return;
        }
        let step = (0.5 * width).max(3.0);
        let n = (len / step).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f32 / n as f32;
            let c = (a.0 + t * dx, a.1 + t * dy);
            let r = PxRect::around(c, 0.5 * width + 1.0);
            if r.overlap(&PxRect::new(0, 0, self.width, self.height)) > 0 {
                self.taken.push(r);
            }
        }
    }

    /// Where a box of `size` goes near `anchor`: the first of the positions
    /// right, above-right, above, above-left, left, below-left, below,
    /// below-right of the anchor (`gap` pixels off it, then twice and three
    /// times that) that lies inside the picture and overlaps nothing taken;
    /// when every one is taken, the in-picture position overlapping least.
    /// The result is taken.
    pub fn place(&mut self, anchor: (f32, f32), size: (u32, u32), gap: f32) -> PxRect {
        let (w, h) = (size.0 as f32, size.1 as f32);
        let (ax, ay) = anchor;
        let mut candidates = Vec::with_capacity(24);
        for ring in 1..=3 {
            let g = gap * ring as f32 + (ring - 1) as f32 * 0.5 * h;
            for (x, y) in [
                (ax + g, ay - 0.5 * h),
                (ax + g, ay - g - h),
                (ax - 0.5 * w, ay - g - h),
                (ax - g - w, ay - g - h),
                (ax - g - w, ay - 0.5 * h),
                (ax - g - w, ay + g),
                (ax - 0.5 * w, ay + g),
                (ax + g, ay + g),
            ] {
                if x.is_finite() && y.is_finite() && x.abs() < 1e6 && y.abs() < 1e6 {
                    candidates.push((x.round() as i32, y.round() as i32));
                }
            }
        }
        self.place_first_free(&candidates, size)
    }

    /// The first of `candidates` (top-left corners) inside the picture and
    /// free; else the least covered in-picture one; else the first, clamped
    /// into the picture. The result is taken.
    pub fn place_first_free(&mut self, candidates: &[(i32, i32)], size: (u32, u32)) -> PxRect {
        let mut best: Option<(i64, PxRect)> = None;
        for &(x, y) in candidates {
            let r = PxRect::new(x, y, size.0, size.1);
            if !r.inside(self.width, self.height) {
                continue;
            }
            let overlap: i64 = self.taken.iter().map(|t| t.overlap(&r)).sum();
            if overlap == 0 {
                self.taken.push(r);
                return r;
            }
            if best.is_none_or(|(o, _)| overlap < o) {
                best = Some((overlap, r));
            }
        }
        let r = best.map(|(_, r)| r).unwrap_or_else(|| {
            let (x, y) = candidates.first().copied().unwrap_or((0, 0));
            PxRect::new(x.clamp(0, self.width.saturating_sub(size.0) as i32), y.clamp(0, self.height.saturating_sub(size.1) as i32), size.0, size.1)
        });
        self.taken.push(r);
        r
    }

    /// Places and draws a label near `anchor`.
    pub fn label(&mut self, img: &mut RgbImage, anchor: (f32, f32), label: &Label, gap: f32) -> PxRect {
        let r = self.place(anchor, label_size(label), gap);
        draw_label(img, r.x, r.y, label)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_at_one_anchor_never_overlap() {
        let mut p = LabelPlacer::new(400, 300);
        // Six labels as wide as 2.5 times their height fit around one point
        // (right, left, the three above and the three below, spilling to
        // the second ring).
        let rects: Vec<PxRect> = (0..6).map(|_| p.place((200.0, 150.0), (40, 16), 4.0)).collect();
        for (i, a) in rects.iter().enumerate() {
            assert!(a.inside(400, 300));
            for b in &rects[i + 1..] {
                assert_eq!(a.overlap(b), 0, "{a:?} {b:?}");
            }
        }
        // The first goes to the right of the anchor, vertically centred.
        assert_eq!(rects[0], PxRect::new(204, 142, 40, 16));
    }

    #[test]
    fn label_avoids_reserved_areas_and_the_border() {
        let mut p = LabelPlacer::new(100, 100);
        p.reserve(PxRect::new(60, 0, 40, 100));
        // Right of (55, 50) is reserved: the label goes up-left, then left.
        let r = p.place((55.0, 50.0), (30, 12), 3.0);
        assert_eq!(r.overlap(&PxRect::new(60, 0, 40, 100)), 0, "{r:?}");
        assert!(r.x + 30 <= 60);
        // At the corner, only positions inside the picture are taken.
        let c = p.place((0.0, 0.0), (30, 12), 3.0);
        assert!(c.inside(100, 100), "{c:?}");
    }

    #[test]
    fn label_box_is_filled_and_text_contrasts() {
        let mut img = RgbImage::from_pixel(120, 40, Rgb([255, 255, 255]));
        let l = Label::new("12", 16.0, Rgb([200, 0, 0]));
        let r = draw_label(&mut img, 5, 5, &l);
        assert_eq!(*img.get_pixel(r.x as u32, r.y as u32), Rgb([200, 0, 0]));
        let white_inside = (r.x..r.x + r.w as i32).flat_map(|x| (r.y..r.y + r.h as i32).map(move |y| (x, y))).filter(|&(x, y)| img.get_pixel(x as u32, y as u32)[1] > 200).count();
        assert!(white_inside > 20, "white text on red: {white_inside} pixels");
        assert_eq!(*img.get_pixel(r.x as u32 + r.w + 2, 10), Rgb([255, 255, 255]));
    }
}
