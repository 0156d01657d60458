//! The learning curve as a PNG: success and collision rates of the
//! robot-episodes that ended in each round, against samples seen.

use std::path::Path;

use image::{Rgba, RgbaImage};
use sheepdog_engine::draw::draw_text;

use crate::error::{CrowdMoveError, Result};
use crate::train::TrainReport;

const W: u32 = 800;
const H: u32 = 420;
const M: u32 = 50;

pub fn draw_curve(report: &TrainReport, path: &Path) -> Result<()> {
    let mut img = RgbaImage::from_pixel(W, H, Rgba([255, 255, 255, 255]));
    let grey = Rgba([200, 200, 200, 255]);
    let black = Rgba([0, 0, 0, 255]);
    for k in 0..=4 {
        let y = H - M - k * (H - 2 * M) / 4;
        line(&mut img, (M as f64, y as f64), ((W - M) as f64, y as f64), grey);
        draw_text(&mut img, 8, y.saturating_sub(4), &format!("{:.2}", k as f64 / 4.0), 1, black);
    }
    let max_x = report.curve.iter().map(|p| p.samples).max().unwrap_or(1).max(1) as f64;
    let to_px = |s: usize, v: f64| (M as f64 + s as f64 / max_x * (W - 2 * M) as f64, (H - M) as f64 - v.clamp(0.0, 1.0) * (H - 2 * M) as f64);
    if let Some(end) = report.curve.iter().rev().find(|p| p.phase == "imitation") {
        let (x, _) = to_px(end.samples, 0.0);
        line(&mut img, (x, M as f64), (x, (H - M) as f64), Rgba([120, 120, 255, 255]));
        draw_text(&mut img, x as u32 + 4, M, "imitation | ppo", 1, black);
    }
    let series: [(&str, Rgba<u8>, fn(&crate::train::CurvePoint) -> f64); 2] = [("success", Rgba([0, 150, 0, 255]), |p| p.success), ("collision", Rgba([200, 0, 0, 255]), |p| p.collision)];
    for (k, (name, colour, f)) in series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = report.curve.iter().filter(|p| p.episodes > 0).map(|p| to_px(p.samples, f(p))).collect();
        for pair in pts.windows(2) {
            line(&mut img, pair[0], pair[1], *colour);
        }
        draw_text(&mut img, W - M - 140, M + 4 + 14 * k as u32, name, 1, *colour);
    }
    let title = format!("crowdmove stage {} seed {}: {} samples, {:.0} s", report.config.stage, report.config.seed, max_x as usize, report.wall_s);
    draw_text(&mut img, M, 16, &title, 1, black);
    draw_text(&mut img, W / 2 - 40, H - 24, "samples", 1, black);
    img.save(path).map_err(|e| CrowdMoveError::Image { path: path.to_path_buf(), reason: e.to_string() })
}

fn line(img: &mut RgbaImage, a: (f64, f64), b: (f64, f64), c: Rgba<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            let (px, py) = (x as i64 + dx, y as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
    }
}
