//! The relations metric of Kuemmerle et al. (2009), "On measuring the
//! accuracy of SLAM algorithms": for every relation (t1, t2, the true pose
//! at t2 seen from t1) the estimated relative pose `x(t1)^-1 x(t2)` is
//! compared with the true one; the error is `truth^-1 estimate`, whose
//! translation norm and rotation angle are averaged over the relations.

use serde::Serialize;

use crate::carmen::Relation;
use crate::pose_graph::{between, wrap};

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self { mean: f64::NAN, std: f64::NAN };
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Self { mean, std: var.sqrt() }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelationsScore {
    pub translation_error_m: MeanStd,
    pub rotation_error_deg: MeanStd,
    /// Relations scored (both ends found in the trajectory).
    pub relations: usize,
    /// Relations whose time stamps matched no estimated pose.
    pub unmatched: usize,
}

/// Scores a trajectory (time-sorted `(time_s, [x, y, yaw])`) against the
/// relations; an end matches the estimate within `tolerance_s` of its time.
pub fn score_relations(trajectory: &[(f64, [f64; 3])], relations: &[Relation], tolerance_s: f64) -> RelationsScore {
    let at = |t: f64| -> Option<[f64; 3]> {
        let i = trajectory.partition_point(|(s, _)| *s < t);
        [i.checked_sub(1), Some(i)].into_iter().flatten().filter_map(|k| trajectory.get(k)).filter(|(s, _)| (s - t).abs() <= tolerance_s).min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs())).map(|(_, p)| *p)
    };
    let (mut trans, mut rot, mut unmatched) = (Vec::new(), Vec::new(), 0);
    for r in relations {
        let (Some(a), Some(b)) = (at(r.t1), at(r.t2)) else {
            unmatched += 1;
            continue;
        };
        let estimate = between(a, b);
        let e = between(r.pose, estimate);
        trans.push(e[0].hypot(e[1]));
        rot.push(wrap(e[2]).abs().to_degrees());
    }
    RelationsScore { translation_error_m: MeanStd::of(&trans), rotation_error_deg: MeanStd::of(&rot), relations: trans.len(), unmatched }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand: the estimate moves 1 m forward and turns 90 degrees; the
    /// truth says 1.1 m and 90.5 degrees. The error pose is the estimate
    /// seen from the truth: 0.1 m, 0.5 degrees. A second relation is exact.
    #[test]
    fn the_metric_matches_a_hand_computed_case() {
        let q = std::f64::consts::FRAC_PI_2;
        let traj = vec![(0.0, [0.0, 0.0, 0.0]), (1.0, [1.0, 0.0, q]), (2.0, [1.0, 2.0, q])];
        let rels = vec![
            Relation { t1: 0.0, t2: 1.0, pose: [1.1, 0.0, q + 0.5f64.to_radians()] },
            Relation { t1: 1.0, t2: 2.0, pose: [2.0, 0.0, 0.0] },
            Relation { t1: 1.0, t2: 7.0, pose: [0.0, 0.0, 0.0] },
        ];
        let s = score_relations(&traj, &rels, 1e-3);
        assert_eq!((s.relations, s.unmatched), (2, 1));
        assert!((s.translation_error_m.mean - 0.05).abs() < 1e-12 && (s.translation_error_m.std - 0.05).abs() < 1e-12, "{s:?}");
        assert!((s.rotation_error_deg.mean - 0.25).abs() < 1e-9 && (s.rotation_error_deg.std - 0.25).abs() < 1e-9, "{s:?}");
        // Time stamps match within the tolerance only.
        let shifted = vec![Relation { t1: 0.0004, t2: 0.9996, pose: [1.0, 0.0, q] }];
        assert_eq!(score_relations(&traj, &shifted, 1e-3).relations, 1);
        assert_eq!(score_relations(&traj, &shifted, 1e-4).relations, 0);
    }
}
