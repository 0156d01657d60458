//! Camera sources. Replay from an image directory or sequence (sorted by
//! file name, a fixed frame rate); a bad image is counted, logged once and
//! skipped. Live cameras: [`crate::v4l2`] (feature `v4l2`).

use std::path::{Path, PathBuf};

use crate::error::{Result, RobotIoError};
use crate::types::{CameraFrame, CameraInfo, PixelFormat};

/// Frames from the images in a directory, in file-name order.
pub struct ImageDirSource {
    pub camera: CameraInfo,
    pub fps: f64,
    files: Vec<PathBuf>,
    next: usize,
    /// Images that could not be decoded (skipped).
    pub bad_images: u64,
}

const IMAGE_EXTENSIONS: [&str; 5] = ["jpg", "jpeg", "png", "bmp", "ppm"];

impl ImageDirSource {
    /// Lists the directory. The camera's intrinsics are rescaled to the first
    /// image's size when they differ (a replayed sequence has its own size).
    pub fn open(dir: &Path, camera: CameraInfo, fps: f64) -> Result<Self> {
        let rd = std::fs::read_dir(dir).map_err(|e| RobotIoError::file(dir, e))?;
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().and_then(|x| x.to_str()).is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.to_ascii_lowercase().as_str())))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(RobotIoError::malformed(dir, "no images (jpg, png, bmp, ppm) in the directory"));
        }
        if !(fps > 0.0 && fps.is_finite()) {
            return Err(RobotIoError::Config(format!("frame rate {fps} must be positive")));
        }
        Ok(Self { camera, fps, files, next: 0, bad_images: 0 })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The next decodable frame, or `None` at the end.
    pub fn next_frame(&mut self) -> Option<CameraFrame> {
        while self.next < self.files.len() {
            let i = self.next;
            self.next += 1;
            let path = &self.files[i];
            match image::open(path) {
                Ok(img) => {
                    let rgb = img.to_rgb8();
                    let mut camera = self.camera.clone();
                    let (w, h) = rgb.dimensions();
                    if camera.intrinsics.width != w || camera.intrinsics.height != h {
                        let sx = w as f64 / camera.intrinsics.width as f64;
                        let sy = h as f64 / camera.intrinsics.height as f64;
                        let k = &mut camera.intrinsics;
                        (k.fx, k.cx, k.fy, k.cy, k.width, k.height) = (k.fx * sx, k.cx * sx, k.fy * sy, k.cy * sy, w, h);
                    }
                    return Some(CameraFrame { stamp: i as f64 / self.fps, camera, format: PixelFormat::Rgb8, pixels: rgb.into_raw(), truth_boxes: Vec::new() });
                }
                Err(e) => {
                    if self.bad_images == 0 {
                        tracing::warn!(path = %path.display(), "skipping undecodable image: {e} (further ones counted silently)");
                    }
                    self.bad_images += 1;
                }
            }
        }
        None
    }
}
