//! People for the simulated cameras' pictures: cut-outs of the real
//! pedestrians of the PETS 2009 S2.L1 frames in the shared folder
//! (`data/vtest`: 200 frames of a fixed camera and their MOTChallenge
//! ground truth). The camera does not move, so the per-pixel median of the
//! frames is the empty scene; a person is what differs from it inside
//! their annotated box. One cut-out per annotated person, from the frame
//! where they are largest and no one else's box touches theirs.
//!
//! The detector the simulator then feeds was trained on COCO, not on these
//! frames, and nothing here is tuned to it: the cut-outs are the people as
//! the footage shows them.

use std::path::{Path, PathBuf};

use image::{GrayImage, Luma, Rgb, RgbImage, Rgba, RgbaImage};
use imageproc::distance_transform::Norm;
use imageproc::region_labelling::{connected_components, Connectivity};

use crate::error::{Result, RobotIoError};

/// Frames in the shared clip (`0000.jpg` .. `0199.jpg`).
const PETS_FRAMES: usize = 200;
/// Every this many frames go into the background median.
const BACKGROUND_STRIDE: usize = 5;
/// A pixel belongs to the person when a channel differs from the
/// background by more than this (JPEG noise and the overcast light's
/// flicker stay below about 15).
const FOREGROUND_DIFFERENCE: u8 = 28;
/// Cut-outs smaller than this (box height, pixels) are too coarse to scale up.
const MIN_SOURCE_HEIGHT_PX: f64 = 70.0;
/// A box must be this far (pixels) from every other annotated box.
const ISOLATION_MARGIN_PX: f64 = 4.0;
/// A cut-out whose mask fills less of its box than this failed (the
/// person stood still long enough to be part of the median, or matched it).
const MIN_FILL: f64 = 0.25;
/// At most this many people are cut (the clip annotates 8 in its first
/// 200 frames, each isolated somewhere).
pub const MAX_SPRITES: usize = 32;

/// One person's cut-out: colours with the mask in alpha (0 or 255), the box
/// height spanning the person from the top of the head to the feet, and
/// halved copies for drawing them small without aliasing.
#[derive(Debug, Clone)]
pub struct PersonSprite {
    /// The person's ID in the clip's ground truth, and the frame cut from.
    pub source_id: u32,
    pub source_frame: usize,
    /// Full size first, then each half the size of the one before.
    pub levels: Vec<RgbaImage>,
    /// Share of the box the mask covers.
    pub fill: f64,
    /// Drawn mirrored left to right (each person is kept both ways: twice
    /// the variety, and as real).
    pub mirrored: bool,
}

impl PersonSprite {
    /// Width over height of the cut-out's box.
    pub fn aspect(&self) -> f64 {
        let l = &self.levels[0];
        l.width() as f64 / l.height() as f64
    }

    /// The level for drawing `screen_height_px` tall: the smallest one still
    /// at least that tall.
    pub fn level_for(&self, screen_height_px: f64) -> &RgbaImage {
        let mut best = &self.levels[0];
        for l in &self.levels[1..] {
            if (l.height() as f64) < screen_height_px {
                break;
            }
            best = l;
        }
        best
    }
}

/// The cut-outs, shared by every camera of a run.
#[derive(Debug, Clone)]
pub struct PersonSprites {
    pub sprites: Vec<PersonSprite>,
    pub source: PathBuf,
}

/// One annotated box of the ground truth.
#[derive(Debug, Clone, Copy)]
struct AnnotatedBox {
    frame: usize,
    id: u32,
    xywh: [f64; 4],
    scored: bool,
}

impl PersonSprites {
    /// Cuts the people out of the PETS clip in `dir` (`gt.txt` and the
    /// frames); the error names the file that is missing or malformed.
    pub fn from_pets(dir: &Path) -> Result<Self> {
        let gt_path = dir.join("gt.txt");
        let text = std::fs::read_to_string(&gt_path).map_err(|e| RobotIoError::file(&gt_path, e))?;
        let boxes = parse_ground_truth(&text, &gt_path)?;
        let background = median_background(dir)?;
        let (w, h) = background.dimensions();
        let mut sprites = Vec::new();
        for chosen in choose_cutouts(&boxes, w as f64, h as f64) {
            let frame = load_frame(dir, chosen.frame)?;
            if let Some(sprite) = cut_out(&frame, &background, &chosen) {
                let levels = sprite.levels.iter().map(image::imageops::flip_horizontal).collect();
                let mirror = PersonSprite { levels, mirrored: true, ..sprite.clone() };
                sprites.push(sprite);
                sprites.push(mirror);
            }
            if sprites.len() >= 2 * MAX_SPRITES {
                break;
            }
        }
        if sprites.is_empty() {
            return Err(RobotIoError::malformed(&gt_path, "no person could be cut out of the clip (no isolated box of 70 px or more)".to_string()));
        }
        Ok(Self { sprites, source: dir.to_path_buf() })
    }

    /// The cut-out a simulated person wears: the same one for the same ID,
    /// spread over the set so that neighbours rarely share one.
    pub fn for_person(&self, id: u32) -> &PersonSprite {
        let k = (id as u64).wrapping_mul(0x9E37_79B9) >> 7;
        &self.sprites[(k % self.sprites.len() as u64) as usize]
    }
}

fn frame_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("{index:04}.jpg"))
}

fn load_frame(dir: &Path, index: usize) -> Result<RgbImage> {
    let path = frame_path(dir, index);
    let img = image::open(&path).map_err(|source| RobotIoError::Image { path: path.clone(), source })?;
    Ok(img.to_rgb8())
}

/// MOTChallenge rows `frame,id,left,top,width,height,conf,...` with the
/// frame column the JPEG's index (as the shared clip writes it).
fn parse_ground_truth(text: &str, path: &Path) -> Result<Vec<AnnotatedBox>> {
    let mut out = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = || RobotIoError::malformed(path, format!("line {}: expected `frame,id,left,top,width,height,conf,...`, got `{line}`", line_no + 1));
        let f: Vec<f64> = line.split(',').take(7).map(|v| v.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| bad())?;
        if f.len() < 7 || f.iter().any(|v| !v.is_finite()) || f[0] < 0.0 || f[1] < 0.0 || f[4] <= 0.0 || f[5] <= 0.0 {
            return Err(bad());
        }
        out.push(AnnotatedBox { frame: f[0] as usize, id: f[1] as u32, xywh: [f[2], f[3], f[4], f[5]], scored: f[6] != 0.0 });
    }
    Ok(out)
}

/// The empty scene: the per-pixel, per-channel median of every
/// [`BACKGROUND_STRIDE`]-th frame (people walk through; the ground stays).
fn median_background(dir: &Path) -> Result<RgbImage> {
    let frames: Vec<RgbImage> = (0..PETS_FRAMES).step_by(BACKGROUND_STRIDE).map(|i| load_frame(dir, i)).collect::<Result<_>>()?;
    let (w, h) = frames[0].dimensions();
    if let Some((i, _)) = frames.iter().enumerate().find(|(_, f)| f.dimensions() != (w, h)) {
        let path = frame_path(dir, i * BACKGROUND_STRIDE);
        return Err(RobotIoError::malformed(&path, format!("frame is {:?}, the clip's first is {w}x{h}", frames[i].dimensions())));
    }
    let mut bg = RgbImage::new(w, h);
    let mut samples = vec![0u8; frames.len()];
    for (x, y, px) in bg.enumerate_pixels_mut() {
        for c in 0..3 {
            for (s, f) in samples.iter_mut().zip(&frames) {
                *s = f.get_pixel(x, y)[c];
            }
            samples.sort_unstable();
            px[c] = samples[samples.len() / 2];
        }
    }
    Ok(bg)
}

fn intersects(a: [f64; 4], b: [f64; 4], margin: f64) -> bool {
    a[0] - margin < b[0] + b[2] && b[0] < a[0] + a[2] + margin && a[1] - margin < b[1] + b[3] && b[1] < a[1] + a[3] + margin
}

/// Per person: the frame where their box is tallest while inside the image,
/// scored (not a MOTChallenge don't-care region) and clear of every other
/// box. People in ID order.
fn choose_cutouts(boxes: &[AnnotatedBox], width: f64, height: f64) -> Vec<AnnotatedBox> {
    let mut best: std::collections::BTreeMap<u32, AnnotatedBox> = std::collections::BTreeMap::new();
    for b in boxes {
        let [x, y, w, h] = b.xywh;
        let inside = x >= 1.0 && y >= 1.0 && x + w <= width - 1.0 && y + h <= height - 1.0;
        if !b.scored || !inside || h < MIN_SOURCE_HEIGHT_PX {
            continue;
        }
        let alone = boxes.iter().filter(|o| o.frame == b.frame && o.id != b.id).all(|o| !intersects(b.xywh, o.xywh, ISOLATION_MARGIN_PX));
        if alone && best.get(&b.id).is_none_or(|cur| h > cur.xywh[3]) {
            best.insert(b.id, *b);
        }
    }
    best.into_values().collect()
}

/// The person inside `b`: pixels that differ from the background, closed
/// and opened to mend JPEG speckle, the largest connected piece kept.
fn cut_out(frame: &RgbImage, background: &RgbImage, b: &AnnotatedBox) -> Option<PersonSprite> {
    let [x, y, w, h] = b.xywh.map(|v| v.round() as u32);
    let mut mask = GrayImage::new(w, h);
    for (mx, my, m) in mask.enumerate_pixels_mut() {
        let (p, q) = (frame.get_pixel(x + mx, y + my), background.get_pixel(x + mx, y + my));
        let diff = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
        *m = Luma([if diff > FOREGROUND_DIFFERENCE { 255 } else { 0 }]);
    }
    let mask = imageproc::morphology::open(&imageproc::morphology::close(&mask, Norm::LInf, 2), Norm::LInf, 1);
    let labels = connected_components(&mask, Connectivity::Eight, Luma([0u8]));
    let mut sizes = std::collections::HashMap::<u32, usize>::new();
    for l in labels.pixels().filter(|l| l[0] != 0) {
        *sizes.entry(l[0]).or_default() += 1;
    }
    let (&largest, &size) = sizes.iter().max_by_key(|(label, n)| (**n, std::cmp::Reverse(**label)))?;
    let fill = size as f64 / (w * h) as f64;
    if fill < MIN_FILL {
        return None;
    }
    let mut rgba = RgbaImage::new(w, h);
    for (mx, my, px) in rgba.enumerate_pixels_mut() {
        let Rgb([r, g, bl]) = *frame.get_pixel(x + mx, y + my);
        let a = if labels.get_pixel(mx, my)[0] == largest { 255 } else { 0 };
        *px = Rgba([r, g, bl, a]);
    }
    Some(PersonSprite { source_id: b.id, source_frame: b.frame, levels: halvings(rgba), fill, mirrored: false })
}

/// The image and its halvings down to 16 px tall; colours are averaged
/// over the mask only (premultiplied), so the background never bleeds in.
fn halvings(full: RgbaImage) -> Vec<RgbaImage> {
    let mut levels = vec![full];
    loop {
        let last = levels.last().expect("at least the full image");
        let (w, h) = (last.width() / 2, last.height() / 2);
        if h < 16 || w < 4 {
            return levels;
        }
        let mut next = RgbaImage::new(w, h);
        for (x, y, px) in next.enumerate_pixels_mut() {
            let (mut sum, mut alpha) = ([0u32; 3], 0u32);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let p = last.get_pixel(2 * x + dx, 2 * y + dy);
                let a = p[3] as u32;
                for c in 0..3 {
                    sum[c] += p[c] as u32 * a;
                }
                alpha += a;
            }
            *px = if alpha == 0 {
                Rgba([0, 0, 0, 0])
            } else {
                // coverage of two of four or more counts as the person
                let a = if alpha >= 2 * 255 { 255 } else { 0 };
                Rgba([(sum[0] / alpha) as u8, (sum[1] / alpha) as u8, (sum[2] / alpha) as u8, a])
            };
        }
        levels.push(next);
    }
}
