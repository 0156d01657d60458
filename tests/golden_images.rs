//! Golden-image tests: the letterbox kernel's output on both backends and
//! the pictures a person reads (detections as Ultralytics draws them, the
//! social graph in a bird's-eye view and over a camera frame, the occupancy
//! grid with its patrol graph), compared with reviewed PNGs in
//! `tests/golden/`. `SHEEPDOG_BLESS=1 cargo test --test golden_images`
//! rewrites the goldens (review them before committing); the drawing ones
//! were made that way once, on synthetic scenes defined here (no shared
//! image is copied into them), and looked at one by one.

#[path = "../engine/tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use image::{Rgb, RgbImage, Rgba, RgbaImage};
use sheepdog_engine::detect::Detection;
use sheepdog_engine::draw::draw_detections;
use sheepdog_localization::{Cell, OccupancyGrid};
use sheepdog_perception::draw::{draw_birds_eye, draw_camera_overlay, BirdsEyeView, OverlayBox};
use sheepdog_perception::geometry::BoxXyxy;
use sheepdog_perception::social_graph::{CrowdTracker, Person, SocialGraph, SocialGraphConfig};
use sheepdog_perception::Vec2;
use sheepdog_planning::{CostMap, CostMapConfig, PatrolGraph, PatrolGraphConfig};
use sheepdog_engine::graph::ImageSize;
use sheepdog_engine::paths::shared_file;
use sheepdog_engine::{BackendKind, Graph, Op, Shape};

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(name)
}

fn bless() -> bool {
    std::env::var_os("SHEEPDOG_BLESS").is_some()
}

/// A deterministic test card: colour ramps, a checkerboard and a diagonal,
/// so resampling errors show up as visible differences.
fn test_card(w: u32, h: u32) -> RgbaImage {
    RgbaImage::from_fn(w, h, |x, y| {
        let check = ((x / 6 + y / 6) % 2) as u8 * 60;
        let diag = if x.abs_diff(y * w / h) < 2 { 255 } else { 0 };
        Rgba([(x * 255 / (w - 1)) as u8, (y * 255 / (h - 1)) as u8 ^ check, diag, 255])
    })
}

/// Runs the letterbox op alone on `images`; returns the planar RGB output.
fn letterbox(kind: BackendKind, images: &[&RgbaImage], size: usize) -> Vec<f32> {
    let sizes: Vec<ImageSize> = images.iter().map(|i| ImageSize { width: i.width() as usize, height: i.height() as usize }).collect();
    let pixels: usize = sizes.iter().map(|s| s.width * s.height).sum();
    let mut g = Graph::new();
    let raw = g.input(Shape::new(1, 1, 1, pixels));
    let out = g.push(Op::Letterbox { images: sizes, size, pad_value: 114.0 / 255.0, stretch: false }, &[raw], "letterbox").expect("op");
    g.mark_output(out);
    let mut packed = Vec::new();
    for img in images {
        packed.extend_from_slice(img.as_raw());
    }
    common::device(kind).compile(&g).expect("compile").run(&[&packed]).expect("run").remove(0)
}

fn planar_to_rgb(planar: &[f32], size: usize) -> RgbImage {
    let plane = size * size;
    RgbImage::from_fn(size as u32, size as u32, |x, y| {
        let i = y as usize * size + x as usize;
        let px = |c: usize| (planar[c * plane + i] * 255.0).round().clamp(0.0, 255.0) as u8;
        Rgb([px(0), px(1), px(2)])
    })
}

fn check_letterbox_golden(kind: BackendKind) {
    let card = test_card(97, 61);
    let got = planar_to_rgb(&letterbox(kind, &[&card], 64), 64);
    let path = golden_path("letterbox-97x61-to-64.png");
    if bless() && kind == BackendKind::Cpu {
        got.save(&path).expect("write golden");
    }
    let want = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    assert_eq!(got.dimensions(), want.dimensions());
    let diffs: Vec<u8> = got.as_raw().iter().zip(want.as_raw()).map(|(a, b)| a.abs_diff(*b)).collect();
    let worst = diffs.iter().copied().max().unwrap_or(0);
    let off = diffs.iter().filter(|d| **d != 0).count();
    // A rounding flip of one 8-bit level is the only difference allowed.
    assert!(worst <= 1 && off * 200 <= diffs.len(), "worst {worst}, {off} of {} values differ", diffs.len());
}

/// Our letterbox of bus.jpg against the exact network input the golden
/// reference used (Pillow's bilinear resize; Pillow works in fixed point,
/// we in f32, and the two decode the JPEG with different libraries): the
/// padding exact, the image about 0.14 levels apart on average. For
/// scale: OpenCV's two-tap INTER_LINEAR differs by 4 levels on average, a
/// one-pixel shift by 12.
fn check_letterbox_matches_reference_input(kind: BackendKind) {
    let bus = image::open(shared_file("images/bus.jpg")).expect("bus.jpg").to_rgba8();
    let got = planar_to_rgb(&letterbox(kind, &[&bus], 640), 640);
    let want = image::open(shared_file("golden/yolov8n-bus-input640.png")).expect("golden input").to_rgb8();
    let (mut pad_diff, mut sum, mut n) = (0u64, 0u64, 0u64);
    for (x, y, p) in got.enumerate_pixels() {
        let q = want.get_pixel(x, y);
        let d: u64 = (0..3).map(|c| p[c].abs_diff(q[c]) as u64).sum();
        // bus.jpg (810x1080) lands at x in [80, 560).
        if !(80..560).contains(&x) {
            pad_diff += d;
        } else {
            sum += d;
            n += 3;
        }
    }
    let mean = sum as f64 / n as f64;
    eprintln!("letterbox vs reference input: padding diff {pad_diff}, image mean abs {mean:.3} levels");
    assert_eq!(pad_diff, 0, "padding differs");
    assert!(mean < 0.3, "image area mean abs difference {mean} levels");
}

#[test]
fn letterbox_golden_gpu() {
    check_letterbox_golden(BackendKind::Gpu);
}

#[test]
fn letterbox_golden_cpu() {
    check_letterbox_golden(BackendKind::Cpu);
}

#[test]
fn letterbox_matches_reference_input_gpu() {
    check_letterbox_matches_reference_input(BackendKind::Gpu);
}

#[test]
fn letterbox_matches_reference_input_cpu() {
    check_letterbox_matches_reference_input(BackendKind::Cpu);
}

/// Compares a drawing with its golden: same size, and at most 0.2 % of the
/// pixels more than 24 levels apart in any channel (room for a different
/// rounding of anti-aliased glyph edges, none for a moved or missing mark).
fn check_drawing_golden(got: &RgbImage, name: &str) {
    let path = golden_path(name);
    if bless() {
        got.save(&path).expect("write golden");
    }
    let want = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    assert_eq!(got.dimensions(), want.dimensions(), "{name}: size");
    let off = got.pixels().zip(want.pixels()).filter(|(a, b)| (0..3).any(|c| a[c].abs_diff(b[c]) > 24)).count();
    let allowed = (got.width() * got.height()) as usize / 500;
    if off > allowed {
        let seen = std::env::temp_dir().join(format!("sheepdog-got-{name}"));
        let _ = got.save(&seen);
        panic!("{name}: {off} pixels differ from {} (allowed {allowed}); this run's picture: {}", path.display(), seen.display());
    }
}

#[test]
fn draw_golden() {
    let mut canvas = RgbImage::from_pixel(320, 240, Rgb([40, 40, 40]));
    let det = |class_id: usize, class: &str, score: f32, b: [f32; 4]| Detection { class_id, class: class.into(), score, box_xyxy: b };
    let dets = [
        det(0, "person", 0.91, [20.0, 40.0, 110.0, 230.0]),
        // At the top edge: no room above, the tab goes inside the box.
        det(0, "person", 0.47, [150.0, 2.0, 200.0, 120.0]),
        det(5, "bus", 0.87, [120.0, 130.0, 315.0, 236.0]),
        // At the right edge: the tab shifts left to stay inside the image.
        det(2, "car", 0.66, [268.0, 60.0, 319.0, 100.0]),
        // The same top-left as the first person: its tab may not cover the first's.
        det(0, "person", 0.35, [20.0, 40.0, 80.0, 150.0]),
    ];
    draw_detections(&mut canvas, &dets);
    check_drawing_golden(&canvas, "draw-detections.png");
}

/// Eight people on a plaza: a danger pair, a warning pair, a crowd of
/// three, and loners; the crowd tracker's crowds of that graph.
fn plaza() -> (SocialGraph, Vec<sheepdog_perception::social_graph::Crowd>) {
    let cfg = SocialGraphConfig::default();
    let at = [(1, 0.0, 0.0), (2, 0.7, 0.2), (3, 0.3, 0.9), (4, 4.0, 1.0), (5, 5.6, 1.3), (6, -4.0, -2.0), (7, 2.0, -3.5), (8, -3.6, 2.5)];
    let people: Vec<Person> = at.iter().map(|&(id, x, y)| Person { id, position_world: Vec2::new(x, y) }).collect();
    let g = SocialGraph::build(&people, &cfg);
    let crowds = CrowdTracker::new(cfg).update(&g, 0.0).to_vec();
    (g, crowds)
}

#[test]
fn birds_eye_golden() {
    let (g, crowds) = plaza();
    assert!(g.edges.iter().any(|e| e.label == sheepdog_perception::social_graph::EdgeLabel::Danger), "the scene has a danger edge");
    assert!(!crowds.is_empty(), "the scene has a crowd");
    let view = BirdsEyeView { width_px: 640, height_px: 420, center_world: Vec2::new(0.5, -0.3), px_per_m: 45.0, draw_safe_edges: false };
    check_drawing_golden(&draw_birds_eye(&g, &crowds, &view), "birds-eye-graph.png");
}

#[test]
fn camera_overlay_golden() {
    // A synthetic frame (a vertical gradient with a floor line), three
    // people as a tracker would report them, their monocular graph by hand.
    let mut img = RgbImage::from_fn(640, 360, |_, y| if y > 300 { Rgb([120, 120, 110]) } else { Rgb([150 - (y / 6) as u8, 170 - (y / 6) as u8, 190]) });
    let cfg = SocialGraphConfig::default();
    let g = SocialGraph::build(
        &[
            Person { id: 3, position_world: Vec2::new(0.0, 0.0) },
            Person { id: 11, position_world: Vec2::new(0.8, 0.0) },
            Person { id: 12, position_world: Vec2::new(2.3, 0.0) },
            Person { id: 40, position_world: Vec2::new(7.0, 0.0) },
        ],
        &cfg,
    );
    let b = |id, x0: f64, y0: f64, w: f64, h: f64, score| OverlayBox { id, box_px: BoxXyxy::new(x0, y0, x0 + w, y0 + h), score };
    let boxes = [b(3, 60.0, 90.0, 70.0, 220.0, Some(0.91)), b(11, 150.0, 100.0, 60.0, 205.0, Some(0.84)), b(12, 290.0, 60.0, 80.0, 250.0, Some(0.77)), b(40, 520.0, 5.0, 70.0, 200.0, None)];
    draw_camera_overlay(&mut img, &boxes, &g, &["0011.jpg   t = 1.1 s", "4 tracked, 1 pair too close"], cfg.danger_m, cfg.warning_m);
    check_drawing_golden(&img, "camera-overlay.png");
}

#[test]
fn occupancy_picture_golden() {
    // A 40 m x 30 m courtyard at 0.1 m: a ring corridor and a cross, an unknown corner.
    let mut grid = OccupancyGrid::new(0.1, [0.0, 0.0], 400, 300, Cell::Occupied);
    for r in 0..grid.height {
        for c in 0..grid.width {
            let (x, y) = (c as f64 * 0.1, r as f64 * 0.1);
            let ring = (3.0..37.0).contains(&x) && (3.0..27.0).contains(&y) && !((6.0..34.0).contains(&x) && (6.0..24.0).contains(&y));
            let cross = ((18.5..21.5).contains(&x) && (3.0..27.0).contains(&y)) || ((3.0..37.0).contains(&x) && (13.5..16.5).contains(&y));
            if ring || cross {
                grid.set(c, r, Cell::Free);
            }
            if x > 34.0 && y > 24.0 {
                grid.set(c, r, Cell::Unknown);
            }
        }
    }
    let graph = PatrolGraph::from_costmap(&CostMap::from_grid(&grid, &CostMapConfig::default()), &PatrolGraphConfig::default());
    assert!(graph.nodes.len() >= 4, "{} nodes", graph.nodes.len());
    let mut img = sheepdog_planning::draw(&grid, &graph);
    sheepdog_planning::annotate(&mut img, &grid, &["occupancy grid of courtyard", "400 x 300 cells of 0.1 m"], &sheepdog_planning::grid_legend(&graph));
    check_drawing_golden(&img, "occupancy-patrol.png");
}
