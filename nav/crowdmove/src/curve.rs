//! The learning curve as a PNG: success and collision rates of the
//! robot-episodes that ended in each round, against samples seen (text,
//! lines and legend through `sheepdog-viz`).

use std::path::Path;

use image::{Rgb, RgbImage};
use sheepdog_viz::font::{draw_text, Weight};
use sheepdog_viz::shapes::thick_line;
use sheepdog_viz::{legend, Corner, LegendEntry, Mark};

use crate::error::{CrowdMoveError, Result};
use crate::train::TrainReport;

const W: u32 = 800;
const H: u32 = 420;
const M: u32 = 50;
const PX: f32 = 14.0;

pub fn draw_curve(report: &TrainReport, path: &Path) -> Result<()> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let grey = Rgb([200, 200, 200]);
    let black = Rgb([0, 0, 0]);
    for k in 0..=4 {
        let y = H - M - k * (H - 2 * M) / 4;
        line(&mut img, (M as f64, y as f64), ((W - M) as f64, y as f64), grey);
        draw_text(&mut img, 8, y as i32 - 8, &format!("{:.2}", k as f64 / 4.0), PX, Weight::Regular, black);
    }
    let max_x = report.curve.iter().map(|p| p.samples).max().unwrap_or(1).max(1) as f64;
    let to_px = |s: usize, v: f64| (M as f64 + s as f64 / max_x * (W - 2 * M) as f64, (H - M) as f64 - v.clamp(0.0, 1.0) * (H - 2 * M) as f64);
    if let Some(end) = report.curve.iter().rev().find(|p| p.phase == "imitation") {
        let (x, _) = to_px(end.samples, 0.0);
        line(&mut img, (x, M as f64), (x, (H - M) as f64), Rgb([120, 120, 255]));
        draw_text(&mut img, x as i32 + 4, M as i32, "imitation | ppo", PX, Weight::Regular, black);
    }
    let series: [(&str, Rgb<u8>, fn(&crate::train::CurvePoint) -> f64); 2] = [("success", Rgb([0, 150, 0]), |p| p.success), ("collision", Rgb([200, 0, 0]), |p| p.collision)];
    for (_, colour, f) in series.iter() {
        let pts: Vec<(f64, f64)> = report.curve.iter().filter(|p| p.episodes > 0).map(|p| to_px(p.samples, f(p))).collect();
        for pair in pts.windows(2) {
            line(&mut img, pair[0], pair[1], *colour);
        }
    }
    let entries: Vec<LegendEntry> = series.iter().map(|(name, colour, _)| LegendEntry::new(Mark::Line(*colour, 2.0), *name)).collect();
    legend(&mut img, Corner::TopRight, &entries, PX);
    let title = format!("crowdmove stage {} seed {}: {} samples, {:.0} s", report.config.stage, report.config.seed, max_x as usize, report.wall_s);
    draw_text(&mut img, M as i32, 12, &title, 1.1 * PX, Weight::Bold, black);
    draw_text(&mut img, (W / 2) as i32 - 30, (H - 30) as i32, "samples", PX, Weight::Regular, black);
    img.save(path).map_err(|e| CrowdMoveError::Image { path: path.to_path_buf(), reason: e.to_string() })
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    thick_line(img, (a.0 as f32, a.1 as f32), (b.0 as f32, b.1 as f32), 2.0, c);
}
