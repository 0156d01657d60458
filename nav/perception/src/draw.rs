//! The social graph drawn as the seed paper draws it, in a bird's-eye PNG and
//! over a camera image: people as dots (or their boxes), safe / warning /
//! danger edges in green / yellow / red, crowds outlined.

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use crate::geometry::BoxXyxy;
use crate::social_graph::{Crowd, EdgeLabel, SocialGraph};
use crate::{NavError, Vec2};

pub const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
pub const GRID: Rgb<u8> = Rgb([225, 225, 225]);
pub const NODE: Rgb<u8> = Rgb([30, 60, 200]);
pub const SAFE: Rgb<u8> = Rgb([0, 170, 0]);
pub const WARNING: Rgb<u8> = Rgb([235, 190, 0]);
pub const DANGER: Rgb<u8> = Rgb([220, 0, 0]);
pub const CROWD: Rgb<u8> = Rgb([150, 60, 170]);

/// The colour of an edge label.
pub fn edge_colour(label: EdgeLabel) -> Rgb<u8> {
    match label {
        EdgeLabel::Safe => SAFE,
        EdgeLabel::Warning => WARNING,
        EdgeLabel::Danger => DANGER,
    }
}

/// Which part of the world the picture shows: x right, y up on the image.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct BirdsEyeView {
    pub width_px: u32,
    pub height_px: u32,
    /// World point at the image centre.
    pub center_world: Vec2,
    pub px_per_m: f64,
    /// Draw safe edges too (they clutter a dense scene).
    pub draw_safe_edges: bool,
}

impl Default for BirdsEyeView {
    fn default() -> Self {
        Self { width_px: 800, height_px: 600, center_world: Vec2::zeros(), px_per_m: 40.0, draw_safe_edges: true }
    }
}

impl BirdsEyeView {
    /// A view that frames all the graph's people with a 2 m margin.
    pub fn fit(graph: &SocialGraph, width_px: u32, height_px: u32) -> Self {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for p in &graph.people {
            lo = lo.inf(&p.position_world);
            hi = hi.sup(&p.position_world);
        }
        if graph.people.is_empty() {
            return Self { width_px, height_px, ..Self::default() };
        }
        let span = (hi - lo).add_scalar(4.0);
        let px_per_m = (width_px as f64 / span.x).min(height_px as f64 / span.y);
        Self { width_px, height_px, center_world: 0.5 * (lo + hi), px_per_m, draw_safe_edges: true }
    }

    /// Image coordinates (pixels, y down) of a world point.
    pub fn to_pixel(&self, p: Vec2) -> Vec2 {
        let d = (p - self.center_world) * self.px_per_m;
        Vec2::new(0.5 * self.width_px as f64 + d.x, 0.5 * self.height_px as f64 - d.y)
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u64) < img.width() as u64 && (y as u64) < img.height() as u64 {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Filled disc of radius `r` pixels.
pub fn disc(img: &mut RgbImage, center: Vec2, r: f64, c: Rgb<u8>) {
    if !(center.x.is_finite() && center.y.is_finite()) {
        return;
    }
    let ri = r.ceil() as i64;
    let (cx, cy) = (center.x.round() as i64, center.y.round() as i64);
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, cx + dx, cy + dy, c);
            }
        }
    }
}

/// Line of `thickness` pixels from `a` to `b` (a disc swept along it).
pub fn line(img: &mut RgbImage, a: Vec2, b: Vec2, thickness: f64, c: Rgb<u8>) {
    if !(a.iter().chain(b.iter()).all(|x| x.is_finite())) {
        return;
    }
    // Clip absurd lengths (a point far outside the view) to keep the cost bounded.
    let len = (b - a).norm().min(1e5);
    let steps = len.ceil().max(1.0) as usize;
    let dir = if len > 0.0 { (b - a).normalize() } else { Vec2::zeros() };
    for k in 0..=steps {
        let p = a + dir * (len * k as f64 / steps as f64);
        if thickness <= 1.0 {
            put(img, p.x.round() as i64, p.y.round() as i64, c);
        } else {
            disc(img, p, 0.5 * thickness, c);
        }
    }
}

/// Draws the graph (grid every metre, edges, crowd boxes, then people on top).
pub fn draw_birds_eye(graph: &SocialGraph, crowds: &[Crowd], view: &BirdsEyeView) -> RgbImage {
    let mut img = RgbImage::from_pixel(view.width_px.max(1), view.height_px.max(1), BACKGROUND);
    // Metre grid, only when lines would not merge into a grey wash.
    if view.px_per_m >= 8.0 {
        let half_w = 0.5 * view.width_px as f64 / view.px_per_m;
        let half_h = 0.5 * view.height_px as f64 / view.px_per_m;
        let c = view.center_world;
        let mut x = (c.x - half_w).floor();
        while x <= c.x + half_w {
            line(&mut img, view.to_pixel(Vec2::new(x, c.y - half_h)), view.to_pixel(Vec2::new(x, c.y + half_h)), 1.0, GRID);
            x += 1.0;
        }
        let mut y = (c.y - half_h).floor();
        while y <= c.y + half_h {
            line(&mut img, view.to_pixel(Vec2::new(c.x - half_w, y)), view.to_pixel(Vec2::new(c.x + half_w, y)), 1.0, GRID);
            y += 1.0;
        }
    }
    draw_graph(&mut img, graph, crowds, view);
    img
}

/// Draws the graph over an existing picture of the same view: edges (safe
/// first, so that warning and danger are drawn over them), crowd boxes, then
/// the people on top.
pub fn draw_graph(img: &mut RgbImage, graph: &SocialGraph, crowds: &[Crowd], view: &BirdsEyeView) {
    let pos = |id: u64| graph.people.iter().find(|p| p.id == id).map(|p| p.position_world);
    let mut edges: Vec<_> = graph.edges.iter().filter(|e| view.draw_safe_edges || e.label != EdgeLabel::Safe).collect();
    edges.sort_by_key(|e| e.label as u8);
    for e in edges {
        if let (Some(a), Some(b)) = (pos(e.a), pos(e.b)) {
            let t = if e.label == EdgeLabel::Safe { 1.0 } else { 3.0 };
            line(img, view.to_pixel(a), view.to_pixel(b), t, edge_colour(e.label));
        }
    }
    for c in crowds {
        // Box around the members with half a metre of margin.
        let lo = c.extent_min_world.add_scalar(-0.5);
        let hi = c.extent_max_world.add_scalar(0.5);
        let corners = [lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)];
        for k in 0..4 {
            line(img, view.to_pixel(corners[k]), view.to_pixel(corners[(k + 1) % 4]), 2.0, CROWD);
        }
    }
    let r = (0.25 * view.px_per_m).clamp(3.0, 12.0);
    for p in &graph.people {
        disc(img, view.to_pixel(p.position_world), r, NODE);
    }
}

/// Draws the social graph over a camera image: every person's box, outlined in
/// the colour of their closest edge (red if too close to someone, yellow if in
/// warning distance, else green), and the warning and danger edges between
/// foot points. `boxes` maps person IDs to their boxes in this image; edges to
/// people not in this image are not drawn.
pub fn draw_camera_overlay(img: &mut RgbImage, boxes: &[(u64, BoxXyxy)], graph: &SocialGraph) {
    let foot = |id: u64| boxes.iter().find(|(i, _)| *i == id).map(|(_, b)| b.foot());
    let worst = |id: u64| {
        graph
            .edges
            .iter()
            .filter(|e| e.a == id || e.b == id)
            .map(|e| e.label)
            .max_by_key(|l| *l as u8)
            .unwrap_or(EdgeLabel::Safe)
    };
    let mut edges: Vec<_> = graph.edges.iter().filter(|e| e.label != EdgeLabel::Safe).collect();
    edges.sort_by_key(|e| e.label as u8);
    for e in edges {
        if let (Some(a), Some(b)) = (foot(e.a), foot(e.b)) {
            line(img, a, b, 3.0, edge_colour(e.label));
        }
    }
    for (id, b) in boxes {
        if !b.is_finite() {
            continue;
        }
        let c = edge_colour(worst(*id));
        let corners = [Vec2::new(b.x0, b.y0), Vec2::new(b.x1, b.y0), Vec2::new(b.x1, b.y1), Vec2::new(b.x0, b.y1)];
        for k in 0..4 {
            line(img, corners[k], corners[(k + 1) % 4], 2.0, c);
        }
    }
}

/// Writes `img` as PNG.
pub fn save_png(img: &RgbImage, path: &Path) -> Result<(), NavError> {
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| NavError::Image { path: path.to_path_buf(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::social_graph::{CrowdTracker, Person, SocialGraphConfig};

    #[test]
    fn edges_nodes_and_background_where_expected() {
        let cfg = SocialGraphConfig::default();
        let people = [
            Person { id: 1, position_world: Vec2::new(0.0, 0.0) },
            Person { id: 2, position_world: Vec2::new(0.8, 0.0) },  // danger with 1
            Person { id: 3, position_world: Vec2::new(0.0, 1.6) },  // warning with 1
            Person { id: 4, position_world: Vec2::new(-4.0, 0.0) }, // safe with 1
        ];
        let g = SocialGraph::build(&people, &cfg);
        let mut t = CrowdTracker::new(cfg);
        let crowds = t.update(&g, 0.0).to_vec();
        let view = BirdsEyeView { width_px: 400, height_px: 400, center_world: Vec2::zeros(), px_per_m: 50.0, draw_safe_edges: true };
        let img = draw_birds_eye(&g, &crowds, &view);
        let at = |w: Vec2| {
            let p = view.to_pixel(w);
            *img.get_pixel(p.x.round() as u32, p.y.round() as u32)
        };
        assert_eq!(at(Vec2::new(0.0, 0.0)), NODE);
        assert_eq!(at(Vec2::new(0.4, 0.0)), DANGER);
        assert_eq!(at(Vec2::new(0.0, 0.8)), WARNING);
        assert_eq!(at(Vec2::new(-2.0, 0.0)), SAFE);
        // World y is up: person 3 (y = 1.6) is above the centre in the image.
        assert!(view.to_pixel(Vec2::new(0.0, 1.6)).y < 200.0);
        // The crowd {1, 2, 3} box edge at x = -0.5 (min x 0 minus margin).
        assert_eq!(at(Vec2::new(-0.5, 1.0)), CROWD);
        // Away from everything: background or grid.
        let far = at(Vec2::new(3.3, -3.3));
        assert!(far == BACKGROUND || far == GRID, "{far:?}");

        // PNG round trip.
        let path = std::env::temp_dir().join(format!("sheepdog-perception-draw-{}.png", std::process::id()));
        save_png(&img, &path).unwrap();
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!(back, img);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn camera_overlay_colours_boxes_by_closest_edge() {
        let cfg = SocialGraphConfig::default();
        let g = SocialGraph::build(
            &[
                Person { id: 1, position_world: Vec2::new(0.0, 0.0) },
                Person { id: 2, position_world: Vec2::new(0.5, 0.0) },
                Person { id: 3, position_world: Vec2::new(6.0, 0.0) },
            ],
            &cfg,
        );
        let mut img = RgbImage::from_pixel(300, 200, Rgb([0, 0, 0]));
        let boxes = [
            (1, BoxXyxy::new(20.0, 20.0, 60.0, 120.0)),
            (2, BoxXyxy::new(100.0, 20.0, 140.0, 120.0)),
            (3, BoxXyxy::new(200.0, 20.0, 240.0, 120.0)),
        ];
        draw_camera_overlay(&mut img, &boxes, &g);
        // Left edges of the boxes: 1 and 2 too close (red), 3 safe (green).
        assert_eq!(*img.get_pixel(20, 70), DANGER);
        assert_eq!(*img.get_pixel(100, 70), DANGER);
        assert_eq!(*img.get_pixel(200, 70), SAFE);
        // The danger edge between the foot points (40, 120) and (120, 120).
        assert_eq!(*img.get_pixel(80, 120), DANGER);
        // Inside a box: untouched.
        assert_eq!(*img.get_pixel(40, 70), Rgb([0, 0, 0]));
    }

    #[test]
    fn fit_frames_everyone() {
        let g = SocialGraph::build(
            &[Person { id: 1, position_world: Vec2::new(10.0, 5.0) }, Person { id: 2, position_world: Vec2::new(30.0, -5.0) }],
            &SocialGraphConfig::default(),
        );
        let v = BirdsEyeView::fit(&g, 640, 480);
        for p in &g.people {
            let q = v.to_pixel(p.position_world);
            assert!(q.x > 0.0 && q.x < 640.0 && q.y > 0.0 && q.y < 480.0, "{q}");
        }
    }
}
