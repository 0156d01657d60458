//! The one drawing module every sheepdog picture uses (bird's-eye views,
//! tracked frames, detections, occupancy grids, curves), so that they all
//! read the same way at a glance:
//!
//! - text in DejaVu Sans (embedded, [`font`]) at a size that grows with the
//!   picture, always on a filled box so it reads over any background;
//! - labels placed greedily around their anchor so they never overlap each
//!   other ([`LabelPlacer`]);
//! - a legend box, a metre scale bar and a title / time stamp line
//!   ([`furniture`]);
//! - thick, outlined lines for what must never be missed (danger edges)
//!   ([`shapes`]).
//!
//! Everything draws onto an [`image::RgbImage`] in pixel coordinates (x right,
//! y down); callers own their world-to-pixel mapping. Nothing here panics on
//! odd input: non-finite or far-away coordinates are skipped or clipped.

pub mod boxes;
pub mod font;
pub mod furniture;
pub mod labels;
pub mod palette;
pub mod shapes;

pub use boxes::draw_box_label;
pub use font::Weight;
pub use furniture::{legend, scale_bar, title, Corner, LegendEntry, Mark};
pub use labels::{draw_label, label_size, Label, LabelPlacer, PxRect};
pub use palette::{id_colour, text_colour_on, DANGER, SAFE, WARNING};

/// A text size in pixels for a picture of this size: about 1/45 of its mean
/// side, never below 12 px (the smallest DejaVu size that reads on screen).
pub fn text_px_for(width: u32, height: u32) -> f32 {
    (0.5 * (width + height) as f32 / 45.0).clamp(12.0, 28.0)
}
