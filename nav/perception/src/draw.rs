//! The social graph drawn as the seed paper draws it, in a bird's-eye PNG and
//! over a camera image: people as dots in their ID's colour with the ID on
//! a label, safe / warning / danger edges in green / yellow / red with their
//! distance in metres (danger thick and outlined, so it is never lost),
//! crowds as translucent hulls, a legend and a metre scale bar. All drawing
//! goes through `sheepdog-viz` (one font, labels that avoid each other).

use std::path::Path;

use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use sheepdog_viz::boxes::draw_box_label;
use sheepdog_viz::shapes::{convex_hull, fill_polygon_alpha, outlined_disc, outlined_line, polygon_outline, thick_line};
use sheepdog_viz::{id_colour, legend, scale_bar, title, Corner, Label, LabelPlacer, LegendEntry, Mark, PxRect};

use crate::geometry::BoxXyxy;
use crate::social_graph::{Crowd, EdgeLabel, SocialGraph};
use crate::{NavError, Vec2};

pub const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
pub const GRID: Rgb<u8> = Rgb([225, 225, 225]);
pub const SAFE: Rgb<u8> = sheepdog_viz::SAFE;
pub const WARNING: Rgb<u8> = sheepdog_viz::WARNING;
pub const DANGER: Rgb<u8> = sheepdog_viz::DANGER;
pub const CROWD: Rgb<u8> = Rgb([150, 60, 170]);
/// Outline of people's dots and of warning / danger edges.
pub const INK: Rgb<u8> = Rgb([25, 25, 25]);
/// Margin around a crowd's members in its hull, metres.
const HULL_MARGIN_M: f64 = 0.5;

/// The colour of an edge label.
pub fn edge_colour(label: EdgeLabel) -> Rgb<u8> {
    match label {
        EdgeLabel::Safe => SAFE,
        EdgeLabel::Warning => WARNING,
        EdgeLabel::Danger => DANGER,
    }
}

/// An edge's line width and outline, pixels, for text of `px`: danger the
/// widest, over an ink outline.
fn edge_stroke(label: EdgeLabel, px: f32) -> (f32, f32) {
    let s = (px / 14.0).max(1.0);
    match label {
        EdgeLabel::Safe => (1.5 * s, 0.0),
        EdgeLabel::Warning => (3.0 * s, 1.0 * s),
        EdgeLabel::Danger => (5.0 * s, 1.5 * s),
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

fn px(p: Vec2) -> (f32, f32) {
    (p.x as f32, p.y as f32)
}

/// The legend of the social graph's marks, with the configured distances.
pub fn legend_entries(danger_m: f64, warning_m: f64, safe_drawn: bool) -> Vec<LegendEntry> {
    let mut e = vec![
        LegendEntry::new(Mark::Disc(sheepdog_viz::id_colour(1)), "tracked person (ID)"),
        LegendEntry::new(Mark::OutlinedLine(DANGER, 5.0), format!("danger: under {danger_m:.1} m")),
        LegendEntry::new(Mark::OutlinedLine(WARNING, 3.0), format!("warning: under {warning_m:.1} m")),
    ];
    if safe_drawn {
        e.push(LegendEntry::new(Mark::Line(SAFE, 1.5), "safe"));
    }
    e.push(LegendEntry::new(Mark::Area(CROWD), "crowd"));
    e
}

/// Draws the graph alone on a blank view: a metre grid, the graph, the
/// legend (default distances) and a scale bar.
pub fn draw_birds_eye(graph: &SocialGraph, crowds: &[Crowd], view: &BirdsEyeView) -> RgbImage {
    let mut img = RgbImage::from_pixel(view.width_px.max(1), view.height_px.max(1), BACKGROUND);
    draw_metre_grid(&mut img, view);
    let text = sheepdog_viz::text_px_for(img.width(), img.height());
    let mut placer = LabelPlacer::new(img.width(), img.height());
    let cfg = crate::social_graph::SocialGraphConfig::default();
    placer.reserve(legend(&mut img, Corner::TopRight, &legend_entries(cfg.danger_m, cfg.warning_m, view.draw_safe_edges), text));
    placer.reserve(scale_bar(&mut img, Corner::BottomLeft, view.px_per_m, text));
    draw_graph(&mut img, graph, crowds, view, &mut placer, text);
    img
}

/// A light line every metre, only when lines would not merge into a grey wash.
pub fn draw_metre_grid(img: &mut RgbImage, view: &BirdsEyeView) {
    if view.px_per_m < 8.0 {
        return;
    }
    let half_w = 0.5 * view.width_px as f64 / view.px_per_m;
    let half_h = 0.5 * view.height_px as f64 / view.px_per_m;
    let c = view.center_world;
    let mut x = (c.x - half_w).floor();
    while x <= c.x + half_w {
        thick_line(img, px(view.to_pixel(Vec2::new(x, c.y - half_h))), px(view.to_pixel(Vec2::new(x, c.y + half_h))), 1.0, GRID);
        x += 1.0;
    }
    let mut y = (c.y - half_h).floor();
    while y <= c.y + half_h {
        thick_line(img, px(view.to_pixel(Vec2::new(c.x - half_w, y))), px(view.to_pixel(Vec2::new(c.x + half_w, y))), 1.0, GRID);
        y += 1.0;
    }
}

/// The radius of a person's dot in this view, pixels.
pub fn person_radius_px(view: &BirdsEyeView, text_px: f32) -> f32 {
    ((0.25 * view.px_per_m) as f32).clamp(0.3 * text_px, 0.6 * text_px)
}

/// Draws the graph over a picture of the same view: crowd hulls, edges
/// (safe first, so that warning and danger are drawn over them), the
/// people on top; then the labels, each where it overlaps no other and
/// nothing `placer` holds: IDs first, then the danger and warning
/// distances, then the crowds. `text_px`: the labels' size.
pub fn draw_graph(img: &mut RgbImage, graph: &SocialGraph, crowds: &[Crowd], view: &BirdsEyeView, placer: &mut LabelPlacer, text_px: f32) {
    let pos = |id: u64| graph.people.iter().find(|p| p.id == id).map(|p| p.position_world);
    let (iw, ih) = (img.width() as f32, img.height() as f32);
    let inside = move |q: (f32, f32)| q.0 >= 0.0 && q.1 >= 0.0 && q.0 < iw && q.1 < ih;
    // Crowd hulls: the convex hull of a margin circle around every member.
    let mut hull_tops = Vec::new();
    for c in crowds {
        let mut ring = Vec::new();
        for m in c.members.iter().filter_map(|&m| pos(m)) {
            for k in 0..12 {
                let a = k as f64 / 12.0 * std::f64::consts::TAU;
                ring.push(px(view.to_pixel(m + Vec2::new(a.cos(), a.sin()) * HULL_MARGIN_M)));
            }
        }
        let hull = convex_hull(&ring);
        fill_polygon_alpha(img, &hull, CROWD, 0.18);
        polygon_outline(img, &hull, 2.0 * (text_px / 14.0).max(1.0), CROWD);
        if let Some(top) = hull.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)) {
            hull_tops.push((c, top));
        }
    }
    let mut edges: Vec<_> = graph.edges.iter().filter(|e| view.draw_safe_edges || e.label != EdgeLabel::Safe).collect();
    edges.sort_by_key(|e| e.label as u8);
    let mut drawn = Vec::new();
    for e in edges {
        if let (Some(a), Some(b)) = (pos(e.a), pos(e.b)) {
            let (pa, pb) = (px(view.to_pixel(a)), px(view.to_pixel(b)));
            let (w, o) = edge_stroke(e.label, text_px);
            if o > 0.0 {
                outlined_line(img, pa, pb, w, edge_colour(e.label), o, INK);
                placer.reserve_line(pa, pb, w + 2.0 * o);
            } else {
                thick_line(img, pa, pb, w, edge_colour(e.label));
            }
            drawn.push((e, pa, pb));
        }
    }
    let r = person_radius_px(view, text_px);
    let dots: Vec<(u64, (f32, f32))> = graph.people.iter().map(|p| (p.id, px(view.to_pixel(p.position_world)))).collect();
    for &(id, q) in &dots {
        outlined_disc(img, q, r, id_colour(id), 1.5, INK);
        if inside(q) {
            placer.reserve(PxRect::around(q, r + 1.0));
        }
    }
    for &(id, q) in &dots {
        if inside(q) {
            placer.label(img, q, &Label::new(id.to_string(), text_px, id_colour(id)), r + 2.0);
        }
    }
    for (e, pa, pb) in drawn.iter().rev().filter(|(e, _, _)| e.label != EdgeLabel::Safe) {
        let mid = (0.5 * (pa.0 + pb.0), 0.5 * (pa.1 + pb.1));
        if inside(mid) {
            placer.label(img, mid, &Label::new(format!("{:.1} m", e.distance_m), 0.9 * text_px, edge_colour(e.label)), 3.0);
        }
    }
    for (c, top) in hull_tops {
        if inside(top) {
            placer.label(img, top, &Label::new(format!("crowd {} ({})", c.id, c.members.len()), 0.9 * text_px, CROWD), 2.0);
        }
    }
}

/// A person's box in a camera image, for [`draw_camera_overlay`].
#[derive(Debug, Clone, Copy)]
pub struct OverlayBox {
    pub id: u64,
    pub box_px: BoxXyxy,
    /// The detector's score of the box, when known.
    pub score: Option<f32>,
}

/// Draws the social graph over a camera image: every person's box as
/// Ultralytics draws a track (colour per ID, `id:N person 0.87` on a filled
/// tab), a dot at the foot point in the colour of the person's closest edge
/// (red if too close to someone, yellow within warning distance, else
/// green), the warning and danger edges between foot points with their
/// distance, the `title` lines top left and a legend bottom right. Edges to
/// people not in this image are not drawn.
pub fn draw_camera_overlay(img: &mut RgbImage, boxes: &[OverlayBox], graph: &SocialGraph, title_lines: &[&str], danger_m: f64, warning_m: f64) {
    let text_px = sheepdog_viz::boxes::tab_px_for(img.width(), img.height());
    let mut placer = LabelPlacer::new(img.width(), img.height());
    if !title_lines.is_empty() {
        placer.reserve(title(img, Corner::TopLeft, title_lines, text_px));
    }
    let entries = [
        LegendEntry::new(Mark::OutlinedLine(DANGER, 5.0), format!("danger: under {danger_m:.1} m")),
        LegendEntry::new(Mark::OutlinedLine(WARNING, 3.0), format!("warning: under {warning_m:.1} m")),
        LegendEntry::new(Mark::Disc(SAFE), "foot point: closest level"),
    ];
    placer.reserve(legend(img, Corner::BottomRight, &entries, 0.8 * text_px));
    let foot = |id: u64| boxes.iter().find(|b| b.id == id).map(|b| b.box_px.foot());
    let worst = |id: u64| graph.edges.iter().filter(|e| e.a == id || e.b == id).map(|e| e.label).max_by_key(|l| *l as u8).unwrap_or(EdgeLabel::Safe);
    for b in boxes.iter().filter(|b| b.box_px.is_finite()) {
        let text = match b.score {
            Some(s) => format!("id:{} person {s:.2}", b.id),
            None => format!("id:{} person", b.id),
        };
        let bx = b.box_px;
        draw_box_label(img, &mut placer, [bx.x0 as f32, bx.y0 as f32, bx.x1 as f32, bx.y1 as f32], &text, id_colour(b.id));
    }
    let mut edges: Vec<_> = graph.edges.iter().filter(|e| e.label != EdgeLabel::Safe).collect();
    edges.sort_by_key(|e| e.label as u8);
    let mut labelled = Vec::new();
    for e in edges {
        if let (Some(a), Some(b)) = (foot(e.a), foot(e.b)) {
            let (w, o) = edge_stroke(e.label, text_px);
            outlined_line(img, px(a), px(b), w, edge_colour(e.label), o, INK);
            placer.reserve_line(px(a), px(b), w + 2.0 * o);
            labelled.push((e, 0.5 * (a + b)));
        }
    }
    let r = 0.35 * text_px;
    for b in boxes.iter().filter(|b| b.box_px.is_finite()) {
        outlined_disc(img, px(b.box_px.foot()), r, edge_colour(worst(b.id)), 1.5, INK);
    }
    for (e, mid) in labelled.iter().rev() {
        placer.label(img, px(*mid), &Label::new(format!("{:.1} m", e.distance_m), 0.9 * text_px, edge_colour(e.label)), 3.0);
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
        assert_eq!(at(Vec2::new(0.0, 0.0)), id_colour(1));
        assert_eq!(at(Vec2::new(0.8, 0.0)), id_colour(2));
        // The danger edge at 1/4 of its length (its middle holds the distance label).
        assert_eq!(at(Vec2::new(0.3, 0.0)), DANGER);
        // Its ink outline: 2.5 px of red, then 1.5 px of ink above it (image y down).
        let q = view.to_pixel(Vec2::new(0.3, 0.0));
        assert_eq!(*img.get_pixel(q.x.round() as u32, q.y.round() as u32 - 3), INK);
        assert_eq!(at(Vec2::new(0.0, 0.3)), WARNING);
        assert_eq!(at(Vec2::new(-1.0, 0.0)), SAFE);
        // World y is up: person 3 (y = 1.6) is above the centre in the image.
        assert!(view.to_pixel(Vec2::new(0.0, 1.6)).y < 200.0);
        // The crowd {1, 2, 3} hull: its outline 0.5 m left of persons 1 and 3
        // and a translucent purple inside, below person 3.
        assert_eq!(at(Vec2::new(-0.5, 0.8)), CROWD);
        let inside = at(Vec2::new(0.45, 1.0));
        assert!(inside != BACKGROUND && inside != GRID && inside[0] > inside[1], "{inside:?}");
        // Away from everything: background or grid.
        let far = at(Vec2::new(3.3, -2.3));
        assert!(far == BACKGROUND || far == GRID, "{far:?}");
        // The legend (top right) and the 2 m scale bar (bottom left) are there.
        assert_eq!(*img.get_pixel(400 - 7 - 1, 20), Rgb([150, 150, 150]), "legend frame, 7 px from the right");

        // PNG round trip.
        let path = std::env::temp_dir().join(format!("sheepdog-perception-draw-{}.png", std::process::id()));
        save_png(&img, &path).unwrap();
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!(back, img);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn labels_of_close_people_do_not_overlap() {
        let cfg = SocialGraphConfig::default();
        let people: Vec<Person> = (0..6).map(|k| Person { id: 10 + k, position_world: Vec2::new(0.3 * k as f64, 0.1 * (k % 2) as f64) }).collect();
        let g = SocialGraph::build(&people, &cfg);
        let view = BirdsEyeView { width_px: 300, height_px: 200, center_world: Vec2::new(0.75, 0.0), px_per_m: 40.0, draw_safe_edges: false };
        let mut img = RgbImage::from_pixel(300, 200, BACKGROUND);
        let mut placer = LabelPlacer::new(300, 200);
        draw_graph(&mut img, &g, &[], &view, &mut placer, 14.0);
        // Place one more label at the centre: the placer still finds a free spot, and
        // every label it placed so far is disjoint (what `place` guarantees).
        let r = placer.place((150.0, 100.0), (30, 14), 2.0);
        assert!(r.inside(300, 200));
        // Six IDs in the id colours are each present.
        for p in &people {
            let c = id_colour(p.id);
            assert!(img.pixels().filter(|q| **q == c).count() > 30, "id {} colour", p.id);
        }
    }

    #[test]
    fn camera_overlay_boxes_per_id_and_foot_points_by_closest_edge() {
        let cfg = SocialGraphConfig::default();
        let g = SocialGraph::build(
            &[
                Person { id: 1, position_world: Vec2::new(0.0, 0.0) },
                Person { id: 2, position_world: Vec2::new(0.5, 0.0) },
                Person { id: 3, position_world: Vec2::new(6.0, 0.0) },
            ],
            &cfg,
        );
        let mut img = RgbImage::from_pixel(400, 300, Rgb([0, 0, 0]));
        let b = |id, x0: f64| OverlayBox { id, box_px: BoxXyxy::new(x0, 60.0, x0 + 40.0, 200.0), score: Some(0.8) };
        let boxes = [b(1, 20.0), b(2, 140.0), b(3, 260.0)];
        draw_camera_overlay(&mut img, &boxes, &g, &["frame 1"], 1.0, 2.0);
        // Left edges of the boxes in the ID colours.
        assert_eq!(*img.get_pixel(20, 130), id_colour(1));
        assert_eq!(*img.get_pixel(140, 130), id_colour(2));
        assert_eq!(*img.get_pixel(260, 130), id_colour(3));
        // Foot points: 1 and 2 in danger (red), 3 safe (green).
        assert_eq!(*img.get_pixel(40, 200), DANGER);
        assert_eq!(*img.get_pixel(280, 200), SAFE);
        // The danger edge between the foot points (40, 200) and (160, 200), left of its label.
        assert_eq!(*img.get_pixel(62, 200), DANGER);
        // Inside a box: untouched.
        assert_eq!(*img.get_pixel(40, 130), Rgb([0, 0, 0]));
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
