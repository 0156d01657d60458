//! The obstacle stop and slow zones, from the safety layer's own quick scan
//! of the latest sweep (no map, no tracker: nothing that can lag or be wrong
//! upstream). The robot is a disc; it sweeps a corridor of half-width
//! `robot_radius + lateral_margin` along the direction of the commanded
//! translation. Only returns in that corridor, in the height band and ahead of
//! the robot count; returns behind never stop it, so it can always back away.

use crate::SafetyConfig;

/// Unit direction of the translation `(forward, side)` in the robot frame;
/// `None` when the robot is not asked to translate (or the numbers are not
/// finite).
pub fn travel_direction(forward: f64, side: f64) -> Option<[f64; 2]> {
    let speed = forward.hypot(side);
    (speed > 0.0 && speed.is_finite()).then(|| [forward / speed, side / speed])
}

/// How far a return at `p_robot` is ahead of the footprint's edge along the
/// unit direction `dir`, when it is relevant: finite, within the height band,
/// in the corridor and ahead of the robot's centre. A return already inside
/// the footprint's front gives 0.
///
/// The distance is measured from the disc's foremost point (centre plus the
/// radius), which is never more than the true distance the disc can travel
/// before touching the return: conservative.
pub fn distance_ahead(p_robot: [f32; 3], dir: [f64; 2], config: &SafetyConfig) -> Option<f64> {
    let [x, y, z] = p_robot.map(f64::from);
    let in_band = z >= config.min_obstacle_height_m && z <= config.max_obstacle_height_m;
    if !(x.is_finite() && y.is_finite() && in_band) {
        return None;
    }
    let along = x * dir[0] + y * dir[1];
    let lateral = (x * dir[1] - y * dir[0]).abs();
    (along > 0.0 && lateral <= config.corridor_half_width_m()).then(|| (along - config.robot_radius_m).max(0.0))
}

/// The nearest relevant return ahead along `dir`, metres from the footprint's
/// edge; `None` when the corridor is clear.
pub fn clearance_ahead(sweep_robot: &[[f32; 3]], dir: [f64; 2], config: &SafetyConfig) -> Option<f64> {
    sweep_robot.iter().filter_map(|p| distance_ahead(*p, dir, config)).min_by(f64::total_cmp)
}

/// The factor on the translation for a clearance: 0 closer than the stop
/// distance, 1 beyond the slow distance (or with a clear corridor), linear in
/// between. Written so that a NaN distance in the config stops the robot.
pub fn obstacle_scale(clearance_m: Option<f64>, config: &SafetyConfig) -> f64 {
    let Some(d) = clearance_m else { return 1.0 };
    let (stop, slow) = (config.stop_distance_m, config.slow_distance_m);
    // False for a NaN anywhere: the robot stops.
    let beyond_stop = d >= stop;
    if !beyond_stop {
        0.0
    } else if d >= slow {
        1.0
    } else {
        ((d - stop) / (slow - stop)).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FWD: [f64; 2] = [1.0, 0.0];

    #[test]
    fn direction_is_the_commanded_translation() {
        assert_eq!(travel_direction(0.0, 0.0), None);
        assert_eq!(travel_direction(f64::NAN, 0.0), None);
        assert_eq!(travel_direction(0.3, 0.0), Some([1.0, 0.0]));
        assert_eq!(travel_direction(-0.3, 0.0), Some([-1.0, 0.0]));
        let d = travel_direction(0.3, 0.4).unwrap();
        assert!((d[0] - 0.6).abs() < 1e-12 && (d[1] - 0.8).abs() < 1e-12);
    }

    #[test]
    fn distance_is_from_the_footprint_edge_in_corridor_and_band() {
        let c = SafetyConfig::default();
        let d = distance_ahead([1.35, 0.0, 0.5], FWD, &c).unwrap();
        assert!((d - 1.0).abs() < 1e-6, "{d}");
        // Corridor half-width 0.45: 0.44 in, 0.46 out.
        assert!(distance_ahead([1.0, 0.44, 0.5], FWD, &c).is_some());
        assert!(distance_ahead([1.0, -0.46, 0.5], FWD, &c).is_none());
        // Height band 0.30..1.0: a kerb and an overhang are ignored.
        assert!(distance_ahead([1.0, 0.0, 0.2], FWD, &c).is_none());
        assert!(distance_ahead([1.0, 0.0, 1.2], FWD, &c).is_none());
        // Behind the direction of travel: ignored; inside the front: 0.
        assert!(distance_ahead([-0.6, 0.0, 0.5], FWD, &c).is_none());
        assert_eq!(distance_ahead([0.2, 0.0, 0.5], FWD, &c), Some(0.0));
        assert!(distance_ahead([f32::NAN, 0.0, 0.5], FWD, &c).is_none());
        assert!(distance_ahead([1.0, f32::INFINITY, 0.5], FWD, &c).is_none());
        assert!(distance_ahead([1.0, 0.0, f32::NAN], FWD, &c).is_none());
    }

    #[test]
    fn corridor_follows_a_sideways_or_backward_command() {
        let c = SafetyConfig::default();
        let left = travel_direction(0.0, 0.3).unwrap();
        let d = distance_ahead([0.0, 1.35, 0.5], left, &c).unwrap();
        assert!((d - 1.0).abs() < 1e-6);
        assert!(distance_ahead([1.35, 0.0, 0.5], left, &c).is_none(), "ahead of the body but not of the travel");
        let back = travel_direction(-0.3, 0.0).unwrap();
        assert!(distance_ahead([0.6, 0.0, 0.5], back, &c).is_none());
        assert!(distance_ahead([-0.6, 0.0, 0.5], back, &c).is_some());
    }

    #[test]
    fn clearance_is_the_nearest_relevant_return() {
        let c = SafetyConfig::default();
        let sweep = [[3.0, 0.0, 0.5], [1.85, 0.1, 0.6], [0.9, 0.0, 0.1], [1.0, 2.0, 0.5], [f32::NAN; 3], [-0.5, 0.0, 0.5]];
        let d = clearance_ahead(&sweep, FWD, &c).unwrap();
        assert!((d - 1.5).abs() < 1e-6, "{d}");
        assert_eq!(clearance_ahead(&sweep[2..], FWD, &c), None);
        assert_eq!(clearance_ahead(&[], FWD, &c), None);
    }

    #[test]
    fn scale_is_linear_between_stop_and_slow() {
        let c = SafetyConfig::default();
        assert_eq!(obstacle_scale(None, &c), 1.0);
        assert_eq!(obstacle_scale(Some(0.0), &c), 0.0);
        assert_eq!(obstacle_scale(Some(0.49), &c), 0.0);
        assert_eq!(obstacle_scale(Some(0.5), &c), 0.0);
        assert_eq!(obstacle_scale(Some(1.0), &c), 0.5);
        assert_eq!(obstacle_scale(Some(1.25), &c), 0.75);
        assert_eq!(obstacle_scale(Some(1.5), &c), 1.0);
        assert_eq!(obstacle_scale(Some(7.0), &c), 1.0);
        let step = SafetyConfig { slow_distance_m: 0.5, ..c.clone() };
        assert_eq!((obstacle_scale(Some(0.49), &step), obstacle_scale(Some(0.5), &step)), (0.0, 1.0));
        let broken = SafetyConfig { stop_distance_m: f64::NAN, ..c };
        assert_eq!(obstacle_scale(Some(5.0), &broken), 0.0);
    }
}
