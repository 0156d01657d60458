//! Golden-image tests: the letterbox kernel's output on both backends and
//! the `--draw` rendering, compared with reviewed PNGs in `tests/golden/`.
//! `SHEEPDOG_BLESS=1 cargo test --test golden_images` rewrites the goldens
//! (review them before committing).

#[path = "../engine/tests/common/mod.rs"]
mod common;

use std::path::PathBuf;

use image::{Rgb, RgbImage, Rgba, RgbaImage};
use sheepdog_engine::detect::Detection;
use sheepdog_engine::draw::draw_detections;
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

#[test]
fn draw_golden() {
    let mut canvas = RgbaImage::from_pixel(320, 240, Rgba([40, 40, 40, 255]));
    let det = |class_id: usize, class: &str, score: f32, b: [f32; 4]| Detection { class_id, class: class.into(), score, box_xyxy: b };
    let dets = [
        det(0, "person", 0.91, [20.0, 40.0, 110.0, 230.0]),
        det(0, "person", 0.47, [150.0, 2.0, 200.0, 120.0]),
        det(5, "bus", 0.87, [120.0, 130.0, 315.0, 236.0]),
        // At the right edge: the label shifts left to stay inside the image.
        det(2, "car", 0.66, [268.0, 60.0, 319.0, 100.0]),
    ];
    draw_detections(&mut canvas, &dets);
    let path = golden_path("draw-detections.png");
    if bless() {
        canvas.save(&path).expect("write golden");
    }
    let want = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    assert!(canvas == want, "rendering differs from {}", path.display());
}
