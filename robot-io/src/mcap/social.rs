//! The social-distancing result of one perception cycle as plain data: who
//! is where, how fast, in which camera box, who is too close to whom, and
//! which groups form crowds. The perception fills it in; the recording
//! turns it into Foxglove scene entities and image annotations, and the
//! command line prints it as JSON lines.
//!
//! Values are rounded to what the measurement supports (centimetres,
//! centimetres per second, tenths of a pixel, thousandths of a score), so
//! the JSON stays short and diffs stay readable.

use serde::{Deserialize, Serialize};

/// Distance class of a pair of people.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceLevel {
    Safe,
    Warning,
    Danger,
}

impl DistanceLevel {
    pub fn as_str(self) -> &'static str {
        match self {
            DistanceLevel::Safe => "safe",
            DistanceLevel::Warning => "warning",
            DistanceLevel::Danger => "danger",
        }
    }

    /// Display colour (RGBA 0..1): green, amber, red.
    pub fn rgba(self) -> [f64; 4] {
        match self {
            DistanceLevel::Safe => [0.2, 0.8, 0.3, 0.8],
            DistanceLevel::Warning => [1.0, 0.7, 0.0, 1.0],
            DistanceLevel::Danger => [1.0, 0.1, 0.1, 1.0],
        }
    }
}

/// One tracked person of the cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonRecord {
    pub id: u64,
    /// Ground position, world frame, metres.
    pub world_xy: [f64; 2],
    /// World frame, metres per second.
    pub velocity_xy: [f64; 2],
    /// The box this cycle, image pixels `[x1, y1, x2, y2]` (`None`: the
    /// person was not seen this cycle and the track coasts).
    pub box_xyxy: Option<[f64; 4]>,
    /// Name of the camera of the box.
    pub camera: Option<String>,
    /// Detector score of the box (1 for given boxes).
    pub score: Option<f64>,
    /// Whether the track is confirmed (only confirmed people enter the graphs).
    pub confirmed: bool,
}

/// A pair of confirmed people and their distance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EdgeRecord {
    pub a: u64,
    pub b: u64,
    pub distance_m: f64,
    pub level: DistanceLevel,
}

/// A crowd: a group of people standing too close together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrowdRecord {
    pub id: u64,
    pub members: Vec<u64>,
    pub centroid_xy: [f64; 2],
    pub size: usize,
    /// Convex hull of the members' positions, counter-clockwise, world frame.
    pub hull_xy: Vec<[f64; 2]>,
}

/// The social-distancing result of one perception cycle.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SocialFrame {
    /// The robot's clock at the cycle, seconds.
    pub t_s: f64,
    /// The robot's pose estimate, world frame `[x, y, yaw]`.
    pub robot_xy_yaw: [f64; 3],
    pub people: Vec<PersonRecord>,
    pub edges: Vec<EdgeRecord>,
    pub crowds: Vec<CrowdRecord>,
}

/// Rounds to `step` (e.g. 0.01 for centimetres); non-finite values become 0.
pub fn round_to(v: f64, step: f64) -> f64 {
    if !v.is_finite() {
        return 0.0;
    }
    let r = (v / step).round() * step;
    // strip the binary noise that `round() * step` leaves (0.30000000000000004)
    let digits = (-step.log10()).ceil().max(0.0) as i32;
    let p = 10f64.powi(digits);
    (r * p).round() / p
}

impl SocialFrame {
    /// The frame with every value rounded to what its measurement supports.
    pub fn rounded(mut self) -> Self {
        let cm = |v: f64| round_to(v, 0.01);
        self.t_s = round_to(self.t_s, 0.001);
        self.robot_xy_yaw = [
            cm(self.robot_xy_yaw[0]),
            cm(self.robot_xy_yaw[1]),
            round_to(self.robot_xy_yaw[2], 0.001),
        ];
        for p in &mut self.people {
            p.world_xy = p.world_xy.map(cm);
            p.velocity_xy = p.velocity_xy.map(cm);
            p.box_xyxy = p.box_xyxy.map(|b| b.map(|v| round_to(v, 0.1)));
            p.score = p.score.map(|s| round_to(s, 0.001));
        }
        for e in &mut self.edges {
            e.distance_m = cm(e.distance_m);
        }
        for c in &mut self.crowds {
            c.centroid_xy = c.centroid_xy.map(cm);
            for h in &mut c.hull_xy {
                *h = h.map(cm);
            }
        }
        self
    }

    /// The person with this id.
    pub fn person(&self, id: u64) -> Option<&PersonRecord> {
        self.people.iter().find(|p| p.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_keeps_what_the_measurement_supports() {
        assert_eq!(round_to(1.23456, 0.01), 1.23);
        assert_eq!(round_to(0.1 + 0.2, 0.1), 0.3);
        assert_eq!(round_to(f64::NAN, 0.01), 0.0);
        let f = SocialFrame {
            t_s: 1.00049,
            people: vec![PersonRecord {
                id: 3,
                world_xy: [1.004, -2.996],
                velocity_xy: [0.123, 0.0],
                box_xyxy: Some([10.04, 20.06, 30.0, 40.0]),
                camera: Some("front".into()),
                score: Some(0.87654),
                confirmed: true,
            }],
            ..Default::default()
        }
        .rounded();
        let json = serde_json::to_string(&f.people[0]).unwrap();
        assert_eq!(
            json,
            r#"{"id":3,"world_xy":[1.0,-3.0],"velocity_xy":[0.12,0.0],"box_xyxy":[10.0,20.1,30.0,40.0],"camera":"front","score":0.877,"confirmed":true}"#
        );
    }
}
