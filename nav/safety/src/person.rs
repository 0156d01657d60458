//! The person speed limit: near a tracked person the robot walks slowly, in
//! whatever direction the planner chose.

use crate::SafetyConfig;

/// Distance from the robot's centre to the nearest tracked person (robot
/// frame, metres); tracks with non-finite positions are skipped.
pub fn nearest_person_m(people_robot: &[[f64; 2]]) -> Option<f64> {
    people_robot.iter().map(|p| p[0].hypot(p[1])).filter(|d| d.is_finite()).min_by(f64::total_cmp)
}

/// The translation speed cap in force, if a person is within
/// `person_slow_distance_m`.
pub fn person_speed_cap(people_robot: &[[f64; 2]], config: &SafetyConfig) -> Option<f64> {
    nearest_person_m(people_robot).filter(|d| *d <= config.person_slow_distance_m).map(|_| config.person_speed_limit_mps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_person_skips_broken_tracks() {
        assert_eq!(nearest_person_m(&[]), None);
        assert_eq!(nearest_person_m(&[[3.0, 4.0], [f64::NAN, 0.0], [-1.2, 1.6]]), Some(2.0));
        assert_eq!(nearest_person_m(&[[f64::INFINITY, 0.0]]), None);
    }

    #[test]
    fn cap_applies_within_the_slow_distance() {
        let c = SafetyConfig::default();
        assert_eq!(person_speed_cap(&[[1.4, 0.0]], &c), Some(0.3));
        assert_eq!(person_speed_cap(&[[0.0, -1.5]], &c), Some(0.3));
        assert_eq!(person_speed_cap(&[[1.2, 1.0], [4.0, 0.0]], &c), None);
        assert_eq!(person_speed_cap(&[[-1.0, 0.0]], &c), Some(0.3), "behind counts too: people move");
    }
}
