//! Shapes in pixel coordinates, thickness in pixels: lines with round caps,
//! outlined lines for what must stand out, discs, crosses, translucent
//! polygons. Non-finite points are skipped; far-away points are clipped so
//! that a stray coordinate costs nothing.

use image::{GrayImage, Luma, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut, draw_polygon_mut};
use imageproc::point::Point;

use crate::palette::mix;

/// A point in pixels (x right, y down).
pub type Px = (f32, f32);

/// Coordinates beyond this many pixels outside the picture are clipped.
const FAR: f32 = 4096.0;

fn finite(p: Px) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// Clips the segment to a box well around the picture (Liang-Barsky), so a
/// far endpoint does not turn into a huge polygon; None when it misses.
fn clip(img: &RgbImage, a: Px, b: Px) -> Option<(Px, Px)> {
    if !finite(a) || !finite(b) {
        return None;
    }
    let (lo_x, lo_y, hi_x, hi_y) = (-64.0, -64.0, img.width() as f32 + 64.0, img.height() as f32 + 64.0);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (p, q) in [(-dx, a.0 - lo_x), (dx, hi_x - a.0), (-dy, a.1 - lo_y), (dy, hi_y - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then(|| ((a.0 + t0 * dx, a.1 + t0 * dy), (a.0 + t1 * dx, a.1 + t1 * dy)))
}

/// A filled disc of `radius` pixels.
pub fn disc(img: &mut RgbImage, c: Px, radius: f32, colour: Rgb<u8>) {
    if !finite(c) || c.0.abs() > FAR || c.1.abs() > FAR || !radius.is_finite() {
        return;
    }
    draw_filled_circle_mut(img, (c.0.round() as i32, c.1.round() as i32), radius.round().max(0.0) as i32, colour);
}

/// A disc with an outline of `outline_px` in `outline` around it (markers
/// that must read on any background).
pub fn outlined_disc(img: &mut RgbImage, c: Px, radius: f32, colour: Rgb<u8>, outline_px: f32, outline: Rgb<u8>) {
    disc(img, c, radius + outline_px, outline);
    disc(img, c, radius, colour);
}

/// A circle of `radius` pixels, `width` pixels wide.
pub fn ring(img: &mut RgbImage, c: Px, radius: f32, width: f32, colour: Rgb<u8>) {
    if !finite(c) || c.0.abs() > FAR || c.1.abs() > FAR || !radius.is_finite() || radius > 4.0 * FAR {
        return;
    }
    let w = width.round().max(1.0) as i32;
    for k in 0..w {
        let r = radius.round() as i32 - w / 2 + k;
        if r > 0 {
            draw_hollow_circle_mut(img, (c.0.round() as i32, c.1.round() as i32), r, colour);
        }
    }
}

/// A line `width` pixels wide with round caps.
pub fn thick_line(img: &mut RgbImage, a: Px, b: Px, width: f32, colour: Rgb<u8>) {
    let Some((a, b)) = clip(img, a, b) else { return };
    if width <= 1.5 {
        draw_line_segment_mut(img, a, b, colour);
        return;
    }
    let h = 0.5 * width;
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len >= 1.0 {
        let (nx, ny) = (-dy / len * h, dx / len * h);
        let quad = [(a.0 + nx, a.1 + ny), (b.0 + nx, b.1 + ny), (b.0 - nx, b.1 - ny), (a.0 - nx, a.1 - ny)];
        let pts: Vec<Point<i32>> = quad.iter().map(|p| Point::new(p.0.round() as i32, p.1.round() as i32)).collect();
        if pts.first() != pts.last() {
            draw_polygon_mut(img, &pts, colour);
        }
    }
    disc(img, a, h, colour);
    disc(img, b, h, colour);
}

/// A thick line over a darker outline `outline_px` wider on each side: a
/// danger edge reads on white, grey and red alike, and is at least
/// `width + 2 outline_px` pixels across even when its two ends nearly meet.
pub fn outlined_line(img: &mut RgbImage, a: Px, b: Px, width: f32, colour: Rgb<u8>, outline_px: f32, outline: Rgb<u8>) {
    thick_line(img, a, b, width + 2.0 * outline_px, outline);
    thick_line(img, a, b, width, colour);
}

/// A polyline, `width` pixels wide.
pub fn polyline(img: &mut RgbImage, pts: &[Px], width: f32, colour: Rgb<u8>) {
    for w in pts.windows(2) {
        thick_line(img, w[0], w[1], width, colour);
    }
    if let [p] = pts {
        disc(img, *p, 0.5 * width, colour);
    }
}

/// A closed polygon's outline.
pub fn polygon_outline(img: &mut RgbImage, pts: &[Px], width: f32, colour: Rgb<u8>) {
    if pts.len() < 2 {
        polyline(img, pts, width, colour);
        return;
    }
    polyline(img, pts, width, colour);
    thick_line(img, pts[pts.len() - 1], pts[0], width, colour);
}

/// A polygon filled with `colour` at `alpha` over what is already drawn.
pub fn fill_polygon_alpha(img: &mut RgbImage, pts: &[Px], colour: Rgb<u8>, alpha: f32) {
    if pts.len() < 3 || !pts.iter().all(|p| finite(*p) && p.0.abs() < FAR && p.1.abs() < FAR) {
        return;
    }
    let (x0, y0) = pts.iter().fold((f32::MAX, f32::MAX), |m, p| (m.0.min(p.0), m.1.min(p.1)));
    let (x1, y1) = pts.iter().fold((f32::MIN, f32::MIN), |m, p| (m.0.max(p.0), m.1.max(p.1)));
    let (x0, y0) = (x0.floor().max(0.0) as i32, y0.floor().max(0.0) as i32);
    let (x1, y1) = (x1.ceil().min(img.width() as f32 - 1.0) as i32, y1.ceil().min(img.height() as f32 - 1.0) as i32);
    if x1 < x0 || y1 < y0 {
        return;
    }
    // Rasterise into a mask of the bounding box, then blend.
    let mut mask = GrayImage::new((x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32);
    let mut local: Vec<Point<i32>> = pts.iter().map(|p| Point::new(p.0.round() as i32 - x0, p.1.round() as i32 - y0)).collect();
    local.dedup();
    if local.len() > 1 && local.first() == local.last() {
        local.pop();
    }
    if local.len() < 3 {
        return;
    }
    draw_polygon_mut(&mut mask, &local, Luma([255]));
    for (x, y, m) in mask.enumerate_pixels() {
        if m[0] > 0 {
            let (px, py) = (x + x0 as u32, y + y0 as u32);
            let p = *img.get_pixel(px, py);
            img.put_pixel(px, py, mix(p, colour, alpha));
        }
    }
}

/// A rectangle filled with `colour` at `alpha` (label and legend backgrounds).
pub fn fill_rect_alpha(img: &mut RgbImage, x: i32, y: i32, w: u32, h: u32, colour: Rgb<u8>, alpha: f32) {
    let (x1, y1) = ((x + w as i32).min(img.width() as i32), (y + h as i32).min(img.height() as i32));
    for py in y.max(0)..y1 {
        for px in x.max(0)..x1 {
            let p = *img.get_pixel(px as u32, py as u32);
            img.put_pixel(px as u32, py as u32, mix(p, colour, alpha));
        }
    }
}

/// A rectangle's outline, `width` pixels wide, inside the rectangle.
pub fn rect_outline(img: &mut RgbImage, x: i32, y: i32, w: u32, h: u32, width: u32, colour: Rgb<u8>) {
    let t = width.max(1).min(w.max(1)).min(h.max(1));
    fill_rect_alpha(img, x, y, w, t, colour, 1.0);
    fill_rect_alpha(img, x, y + h as i32 - t as i32, w, t, colour, 1.0);
    fill_rect_alpha(img, x, y, t, h, colour, 1.0);
    fill_rect_alpha(img, x + w as i32 - t as i32, y, t, h, colour, 1.0);
}

/// An X of half-size `half` pixels (a safety stop).
pub fn cross(img: &mut RgbImage, c: Px, half: f32, width: f32, colour: Rgb<u8>) {
    thick_line(img, (c.0 - half, c.1 - half), (c.0 + half, c.1 + half), width, colour);
    thick_line(img, (c.0 - half, c.1 + half), (c.0 + half, c.1 - half), width, colour);
}

/// An arrow from `a` to `b` with a head of `head` pixels.
pub fn arrow(img: &mut RgbImage, a: Px, b: Px, width: f32, head: f32, colour: Rgb<u8>) {
    thick_line(img, a, b, width, colour);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1.0 || !len.is_finite() {
        return;
    }
    let (ux, uy) = (dx / len, dy / len);
    for s in [-1.0f32, 1.0] {
        let (hx, hy) = (-ux * 0.866 - s * uy * 0.5, -uy * 0.866 + s * ux * 0.5);
        thick_line(img, b, (b.0 + hx * head, b.1 + hy * head), width, colour);
    }
}

/// The convex hull of plane points (Andrew's monotone chain), counter-clockwise
/// in a frame with x right and y up, without repeated or collinear points;
/// non-finite points are skipped, and fewer than three distinct points come
/// back as they are (sorted, deduplicated). World hulls (crowds) and pixel
/// hulls ([`convex_hull`]) share it.
pub fn convex_hull_xy(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.iter().copied().filter(|q| q[0].is_finite() && q[1].is_finite()).collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The convex hull of pixel points: [`convex_hull_xy`] in pixel coordinates.
pub fn convex_hull(points: &[Px]) -> Vec<Px> {
    let xy: Vec<[f64; 2]> = points.iter().map(|p| [f64::from(p.0), f64::from(p.1)]).collect();
    convex_hull_xy(&xy).into_iter().map(|q| (q[0] as f32, q[1] as f32)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BG: Rgb<u8> = Rgb([255, 255, 255]);
    const RED: Rgb<u8> = Rgb([220, 0, 0]);
    const INK: Rgb<u8> = Rgb([20, 20, 20]);

    #[test]
    fn thick_line_has_its_width() {
        let mut img = RgbImage::from_pixel(60, 40, BG);
        thick_line(&mut img, (10.0, 20.0), (50.0, 20.0), 6.0, RED);
        // Across the line at x = 30: rows 17..=23 red (6 px plus rounding), none beyond.
        let red: Vec<u32> = (0..40).filter(|&y| *img.get_pixel(30, y) == RED).collect();
        assert!(red.len() >= 6 && red.len() <= 8, "{red:?}");
        assert!(red.contains(&20) && !red.contains(&14) && !red.contains(&26));
        // Round caps: the disc at the end reaches x = 53 at most.
        assert_eq!(*img.get_pixel(55, 20), BG);
    }

    #[test]
    fn outlined_line_visible_even_when_its_ends_meet() {
        let mut img = RgbImage::from_pixel(40, 40, BG);
        outlined_line(&mut img, (20.0, 20.0), (21.0, 20.0), 5.0, RED, 2.0, INK);
        assert_eq!(*img.get_pixel(20, 20), RED);
        // The outline ring: 2.5 px of red then ink to 4.5 px.
        assert_eq!(*img.get_pixel(20, 24), INK);
        assert_eq!(*img.get_pixel(20, 30), BG);
    }

    #[test]
    fn far_and_nan_points_are_harmless() {
        let mut img = RgbImage::from_pixel(20, 20, BG);
        thick_line(&mut img, (f32::NAN, 0.0), (10.0, 10.0), 3.0, RED);
        thick_line(&mut img, (-1e9, 10.0), (1e9, 10.0), 3.0, RED);
        disc(&mut img, (1e12, 5.0), 3.0, RED);
        fill_polygon_alpha(&mut img, &[(0.0, 0.0), (1e9, 0.0), (0.0, 5.0)], RED, 0.5);
        assert_eq!(*img.get_pixel(5, 10), RED, "the clipped long line is drawn");
        assert_eq!(*img.get_pixel(5, 3), BG);
    }

    #[test]
    fn hull_of_a_square_and_its_fill() {
        let hull = convex_hull(&[(0.0, 0.0), (10.0, 0.0), (5.0, 5.0), (10.0, 10.0), (0.0, 10.0)]);
        assert_eq!(hull.len(), 4, "{hull:?}");
        let mut img = RgbImage::from_pixel(20, 20, BG);
        fill_polygon_alpha(&mut img, &hull, Rgb([0, 0, 0]), 0.5);
        assert_eq!(*img.get_pixel(5, 5), Rgb([128, 128, 128]));
        assert_eq!(*img.get_pixel(15, 15), BG);
    }

    #[test]
    fn hull_of_a_square_with_inner_and_edge_points() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0],
            [1.0, 0.0],
            [0.5, 1.5],
        ];
        let h = convex_hull_xy(&pts);
        assert_eq!(h, vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
        // counter-clockwise: positive shoelace area equal to the square's
        let area: f64 = (0..h.len())
            .map(|i| h[i][0] * h[(i + 1) % h.len()][1] - h[(i + 1) % h.len()][0] * h[i][1])
            .sum::<f64>()
            / 2.0;
        assert!((area - 4.0).abs() < 1e-12);
        assert_eq!(
            convex_hull_xy(&[[1.0, 1.0], [1.0, 1.0], [0.0, 3.0]]),
            vec![[0.0, 3.0], [1.0, 1.0]]
        );
    }
}
