//! Small 2D helpers shared by the LP, F-RVO and the tracker.

use crate::Vec2;

/// 2D cross product (z of the 3D cross): positive when `b` is counter-clockwise of `a`.
#[inline]
pub fn det(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Axis-aligned box in image pixels, `[x0, y0, x1, y1]` with `x0 <= x1`, `y0 <= y1`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoxXyxy {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl BoxXyxy {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self { x0: x0.min(x1), y0: y0.min(y1), x1: x0.max(x1), y1: y0.max(y1) }
    }
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }
    pub fn center(&self) -> Vec2 {
        Vec2::new(0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }
    /// Bottom centre: the foot point, the box's anchor for motion in the image.
    pub fn foot(&self) -> Vec2 {
        Vec2::new(0.5 * (self.x0 + self.x1), self.y1)
    }
    /// The same box widened symmetrically to at least `width` (unchanged if wider).
    pub fn widened_to(&self, width: f64) -> Self {
        let grow = 0.5 * (width - self.width()).max(0.0);
        Self { x0: self.x0 - grow, x1: self.x1 + grow, ..*self }
    }
    /// The same box moved so that its foot point is at `foot`.
    pub fn with_foot(&self, foot: Vec2) -> Self {
        let d = foot - self.foot();
        Self { x0: self.x0 + d.x, y0: self.y0 + d.y, x1: self.x1 + d.x, y1: self.y1 + d.y }
    }
    pub fn is_finite(&self) -> bool {
        self.x0.is_finite() && self.y0.is_finite() && self.x1.is_finite() && self.y1.is_finite()
    }
    /// Intersection over union; 0 for disjoint or degenerate boxes.
    pub fn iou(&self, other: &BoxXyxy) -> f64 {
        let ix = (self.x1.min(other.x1) - self.x0.max(other.x0)).max(0.0);
        let iy = (self.y1.min(other.y1) - self.y0.max(other.y0)).max(0.0);
        let inter = ix * iy;
        let union = self.area() + other.area() - inter;
        if union <= 0.0 {
            0.0
        } else {
            inter / union
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = BoxXyxy::new(0.0, 0.0, 2.0, 2.0);
        let b = BoxXyxy::new(1.0, 1.0, 3.0, 3.0);
        // intersection 1, union 4 + 4 - 1 = 7
        assert!((a.iou(&b) - 1.0 / 7.0).abs() < 1e-12);
        assert_eq!(a.iou(&BoxXyxy::new(5.0, 5.0, 6.0, 6.0)), 0.0);
        assert!((a.iou(&a) - 1.0).abs() < 1e-12);
        let moved = a.with_foot(Vec2::new(11.0, 12.0));
        assert_eq!(moved, BoxXyxy::new(10.0, 10.0, 12.0, 12.0));
    }

    #[test]
    fn det_sign() {
        assert_eq!(det(Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0)), 1.0);
        assert_eq!(det(Vec2::new(0.0, 1.0), Vec2::new(1.0, 0.0)), -1.0);
    }
}
