//! A picture of a 2D mapping run: the map's points in grey, the estimated
//! trajectory in red, an optional second trajectory (the odometry) in
//! blue, loop-closure edges in green; north up, one pixel per `resolution_m`.

use std::path::Path;

use crate::error::{LocalizationError, Result};

pub struct MapPicture<'a> {
    pub map_points: &'a [[f64; 2]],
    pub trajectory: &'a [[f64; 2]],
    pub reference: &'a [[f64; 2]],
    pub loop_edges: &'a [([f64; 2], [f64; 2])],
    pub resolution_m: f64,
}

impl MapPicture<'_> {
    /// Renders the picture to an RGB image of at most `max_pixels` on a side (the resolution coarsened to fit).
    pub fn render(&self, max_pixels: u32) -> Result<image::RgbImage> {
        let all = self.map_points.iter().chain(self.trajectory).filter(|p| p[0].is_finite() && p[1].is_finite());
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in all {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if !(lo[0].is_finite() && hi[0] >= lo[0]) || !(self.resolution_m > 0.0) {
            return Err(LocalizationError::Input("map picture: nothing to draw".into()));
        }
        let margin = 1.0;
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * margin;
        let res = self.resolution_m.max(span / max_pixels.max(16) as f64);
        let w = ((hi[0] - lo[0] + 2.0 * margin) / res).ceil() as u32 + 1;
        let h = ((hi[1] - lo[1] + 2.0 * margin) / res).ceil() as u32 + 1;
        let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
        let px = |p: [f64; 2]| -> (i64, i64) { (((p[0] - lo[0] + margin) / res) as i64, h as i64 - 1 - ((p[1] - lo[1] + margin) / res) as i64) };
        let mut put = |img: &mut image::RgbImage, (x, y): (i64, i64), c: [u8; 3]| {
            if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                img.put_pixel(x as u32, y as u32, image::Rgb(c));
            }
        };
        for p in self.map_points {
            put(&mut img, px(*p), [90, 90, 90]);
        }
        let line = |img: &mut image::RgbImage, put: &mut dyn FnMut(&mut image::RgbImage, (i64, i64), [u8; 3]), a: [f64; 2], b: [f64; 2], c: [u8; 3]| {
            let n = (((b[0] - a[0]).hypot(b[1] - a[1]) / res).ceil() as usize).clamp(1, 100_000);
            for i in 0..=n {
                let t = i as f64 / n as f64;
                put(img, px([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]), c);
            }
        };
        for (points, colour) in [(self.reference, [60, 90, 230]), (self.trajectory, [220, 30, 30])] {
            for seg in points.windows(2) {
                line(&mut img, &mut put, seg[0], seg[1], colour);
            }
        }
        for (a, b) in self.loop_edges {
            line(&mut img, &mut put, *a, *b, [20, 170, 40]);
        }
        Ok(img)
    }

    pub fn write_png(&self, path: &Path, max_pixels: u32) -> Result<()> {
        let img = self.render(max_pixels)?;
        img.save(path).map_err(|e| LocalizationError::Image { path: path.to_path_buf(), reason: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_and_paths_land_where_they_should() {
        let map = [[0.0, 0.0], [10.0, 5.0]];
        let traj = [[1.0, 1.0], [9.0, 1.0]];
        let pic = MapPicture { map_points: &map, trajectory: &traj, reference: &[], loop_edges: &[], resolution_m: 0.1 };
        let img = pic.render(4000).unwrap();
        // 10 m + 2 m of margin at 0.1 m: 121 x 71 pixels; (0, 0) is 1 m in from the bottom left.
        assert_eq!((img.width(), img.height()), (121, 71));
        assert_eq!(img.get_pixel(10, 60).0, [90, 90, 90]);
        assert_eq!(img.get_pixel(50, 50).0, [220, 30, 30]);
        assert_eq!(img.get_pixel(50, 20).0, [255, 255, 255]);
        assert!(MapPicture { map_points: &[], trajectory: &[], reference: &[], loop_edges: &[], resolution_m: 0.1 }.render(100).is_err());
    }
}
