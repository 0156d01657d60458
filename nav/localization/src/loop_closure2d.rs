//! Loop closure for the 2D mapper: when a new keyframe comes near an old
//! one (far back along the path), its scan is searched for by branch and
//! bound over the old keyframes' submap (Cartographer's fast correlative
//! matcher, [`crate::correlative`]), refined by point-to-line ICP against
//! the same submap, and kept only when every check passes:
//!
//! 1. the correlative score (mean likelihood-field value over the scan) is high;
//! 2. ICP agrees: most points have a correspondence, the RMS distance is
//!    small, and the refinement stays near the correlative pose;
//! 3. the match is not degenerate: the ICP Hessian's weakest translation
//!    direction still carries information (a corridor matches anywhere along its axis);
//! 4. the correction it makes to the current estimate is no larger than the
//!    drift the path since the old keyframe can explain.
//!
//! What passes becomes a graph edge under a robust kernel, the last guard.

use serde::Serialize;

use crate::correlative::{CorrelativeGrid, SearchWindow, DEFAULT_LEVELS};
use crate::icp2d::{self, IcpConfig, LineMap2d, LineMapConfig};
use crate::pose_graph::between;
use crate::slam2d::world_points;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    pub enabled: bool,
    /// An old keyframe is a candidate when at least this many keyframes and
    /// this much path lie between it and the new one, and it is within `radius_m`.
    pub min_gap_keyframes: usize,
    pub min_path_m: f64,
    pub radius_m: f64,
    /// The submap: the candidate's keyframes this many either side.
    pub neighbourhood: usize,
    pub window: SearchWindow,
    /// The submap's points farther than this from the new keyframe's estimate are left out
    /// (they could not be matched, and the field's size grows with their square).
    pub submap_radius_m: f64,
    /// The likelihood field's cells and blur.
    pub resolution_m: f64,
    pub field_sigma_m: f64,
    pub min_score: f64,
    pub min_inlier_fraction: f64,
    pub max_rms_m: f64,
    /// Largest distance between the correlative pose and ICP's (metres).
    pub max_refinement_m: f64,
    /// The weakest translation direction's information per inlier (the
    /// smaller eigenvalue of the Hessian's xy block over the inlier count):
    /// 0 in a corridor, about 0.5 where walls face every way.
    pub min_degeneracy: f64,
    /// Largest correction of the estimate: `drift_base_m + drift_fraction * path`.
    pub drift_base_m: f64,
    pub drift_fraction: f64,
    /// The edge's sigmas and the DCS kernel's Phi.
    pub sigma_m: f64,
    pub sigma_rad: f64,
    pub dcs_phi: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_gap_keyframes: 40,
            min_path_m: 8.0,
            // ACES's first loop (about 170 m) comes back 5 m and 10 degrees
            // off: the window must hold that (Cartographer searches 7 m / 30 degrees).
            radius_m: 10.0,
            neighbourhood: 25,
            window: SearchWindow { half_xy_m: 5.0, half_yaw_rad: 15f64.to_radians(), yaw_step_rad: 0.5f64.to_radians() },
            submap_radius_m: 25.0,
            resolution_m: 0.05,
            field_sigma_m: 0.05,
            min_score: 0.5,
            min_inlier_fraction: 0.7,
            max_rms_m: 0.05,
            max_refinement_m: 0.15,
            min_degeneracy: 0.05,
            drift_base_m: 0.3,
            drift_fraction: 0.05,
            sigma_m: 0.03,
            sigma_rad: 0.5f64.to_radians(),
            dcs_phi: 1.0,
        }
    }
}

/// Why a candidate was kept or refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum LoopOutcome {
    Accepted,
    LowScore,
    IcpDisagrees,
    Degenerate,
    TooLargeCorrection,
}

/// One candidate and its checks' figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopCheck {
    pub keyframe: usize,
    pub old: usize,
    pub score: f64,
    pub inlier_fraction: f64,
    pub rms_m: f64,
    pub refinement_m: f64,
    pub degeneracy: f64,
    /// The correction to the current estimate, and the most the path allows.
    pub correction_m: f64,
    pub correction_deg: f64,
    pub allowed_m: f64,
    /// The matched pose of keyframe `keyframe` in the world frame of the old keyframes' poses.
    pub pose: [f64; 3],
    pub outcome: LoopOutcome,
}

/// The candidate old keyframe for `k`: the nearest one far enough back, with the path length between them.
fn candidate(config: &LoopConfig, poses: &[[f64; 3]], k: usize) -> Option<(usize, f64)> {
    let last = k.checked_sub(config.min_gap_keyframes)?;
    // Path length from each keyframe to k, walking back.
    let mut path = vec![0.0; k + 1];
    for i in (0..k).rev() {
        path[i] = path[i + 1] + (poses[i + 1][0] - poses[i][0]).hypot(poses[i + 1][1] - poses[i][1]);
    }
    let here = poses[k];
    let dist = |i: usize| (poses[i][0] - here[0]).hypot(poses[i][1] - here[1]);
    (0..=last).filter(|&i| path[i] >= config.min_path_m && dist(i) < config.radius_m).min_by(|&a, &b| dist(a).total_cmp(&dist(b))).map(|i| (i, path[i]))
}

/// Searches keyframe `k`'s scan (`clouds[k]`, robot frame) against its
/// candidate's submap; None when there is no candidate. `poses` are the
/// keyframes' current estimates.
pub fn try_close(config: &LoopConfig, poses: &[[f64; 3]], clouds: &[&[[f32; 2]]], k: usize, line_map: &LineMapConfig, icp: &IcpConfig) -> Option<LoopCheck> {
    if !config.enabled {
        return None;
    }
    let (old, path_m) = candidate(config, poses, k)?;
    let last = k - config.min_gap_keyframes;
    let (lo, hi) = (old.saturating_sub(config.neighbourhood), (old + config.neighbourhood).min(last));
    let here = poses[k];
    let submap: Vec<[f64; 2]> = (lo..=hi).flat_map(|i| world_points(poses[i], clouds[i])).filter(|p| (p[0] - here[0]).hypot(p[1] - here[1]) <= config.submap_radius_m).collect();
    let grid = CorrelativeGrid::from_points(&submap, config.resolution_m, config.field_sigma_m, DEFAULT_LEVELS).ok()?;
    let scan = clouds[k];
    let mut check = LoopCheck { keyframe: k, old, score: 0.0, inlier_fraction: 0.0, rms_m: f64::NAN, refinement_m: f64::NAN, degeneracy: 0.0, correction_m: f64::NAN, correction_deg: f64::NAN, allowed_m: config.drift_base_m + config.drift_fraction * path_m, pose: here, outcome: LoopOutcome::LowScore };
    let Some(best) = grid.search(scan, here, &config.window, 1).first().copied() else { return Some(check) };
    check.score = best.score;
    if best.score < config.min_score {
        return Some(check);
    }
    let lines = LineMap2d::build(&submap, line_map);
    let r = icp2d::align(&lines, scan, best.pose, None, icp);
    check.inlier_fraction = r.inlier_fraction;
    check.rms_m = r.rms_m;
    check.refinement_m = (r.pose[0] - best.pose[0]).hypot(r.pose[1] - best.pose[1]);
    check.degeneracy = translation_degeneracy(&r.hessian, r.inliers);
    check.pose = r.pose;
    let d = between(here, r.pose);
    check.correction_m = d[0].hypot(d[1]);
    check.correction_deg = d[2].abs().to_degrees();
    check.outcome = if !r.converged || r.inlier_fraction < config.min_inlier_fraction || !(r.rms_m <= config.max_rms_m) || check.refinement_m > config.max_refinement_m {
        LoopOutcome::IcpDisagrees
    } else if check.degeneracy < config.min_degeneracy {
        LoopOutcome::Degenerate
    } else if check.correction_m > check.allowed_m {
        LoopOutcome::TooLargeCorrection
    } else {
        LoopOutcome::Accepted
    };
    Some(check)
}

/// The smaller eigenvalue of the Hessian's translation block per inlier (the
/// information along the direction the walls constrain least).
pub fn translation_degeneracy(h: &[[f64; 3]; 3], inliers: usize) -> f64 {
    if inliers == 0 {
        return 0.0;
    }
    let (a, b, c) = (h[0][0], h[0][1], h[1][1]);
    let small = 0.5 * (a + c) - (0.25 * (a - c).powi(2) + b * b).sqrt();
    small.max(0.0) / inliers as f64
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::pose_graph::compose;

    /// Points every 3 cm along the segment from `a` to `b`.
    pub(crate) fn segment(pts: &mut Vec<[f64; 2]>, a: [f64; 2], b: [f64; 2]) {
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.03) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            pts.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }

    /// A room with walls every way and an off-centre box.
    pub(crate) fn room() -> Vec<[f64; 2]> {
        let mut p = Vec::new();
        for (a, b) in [([-6.0, -4.0], [7.0, -4.0]), ([7.0, -4.0], [7.0, 5.0]), ([7.0, 5.0], [-6.0, 5.0]), ([-6.0, 5.0], [-6.0, -4.0]), ([2.0, 1.0], [3.0, 1.0]), ([3.0, 1.0], [3.0, 2.5]), ([3.0, 2.5], [2.0, 2.5]), ([2.0, 2.5], [2.0, 1.0])] {
            segment(&mut p, a, b);
        }
        p
    }

    fn corridor() -> Vec<[f64; 2]> {
        let mut p = Vec::new();
        segment(&mut p, [-30.0, -1.0], [30.0, -1.0]);
        segment(&mut p, [-30.0, 1.0], [30.0, 1.0]);
        p
    }

    /// Every fourth world point as a scan from `pose` sees it (robot frame).
    pub(crate) fn seen_from(world: &[[f64; 2]], pose: [f64; 3]) -> Vec<[f32; 2]> {
        let (s, c) = pose[2].sin_cos();
        world.iter().step_by(4).map(|p| {
            let (dx, dy) = (p[0] - pose[0], p[1] - pose[1]);
            [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32]
        }).collect()
    }

    /// A path of `n` keyframes out along x and back: keyframe n-1 is near keyframe 0.
    fn out_and_back(n: usize) -> Vec<[f64; 3]> {
        (0..n).map(|i| {
            let half = n / 2;
            let x = if i <= half { i as f64 * 0.4 } else { (n - 1 - i) as f64 * 0.4 };
            [x * 0.1, 0.0, 0.0]
        }).collect()
    }

    /// The estimate of the last keyframe is 0.4 m and 4 degrees off: the closure
    /// finds the truth within a centimetre and a tenth of a degree.
    #[test]
    fn a_return_to_a_room_is_closed_at_the_true_pose() {
        let world = room();
        let mut poses = out_and_back(120);
        let truth = [0.5, -0.3, 0.2];
        poses[0] = truth;
        let k = poses.len() - 1;
        poses[k] = compose(truth, [0.3, 0.25, 4f64.to_radians()]);
        let clouds_owned: Vec<Vec<[f32; 2]>> = poses.iter().enumerate().map(|(i, p)| if i == k { seen_from(&world, truth) } else { seen_from(&world, *p) }).collect();
        let clouds: Vec<&[[f32; 2]]> = clouds_owned.iter().map(|c| c.as_slice()).collect();
        let config = LoopConfig { min_path_m: 4.0, ..Default::default() };
        let check = try_close(&config, &poses, &clouds, k, &LineMapConfig::default(), &IcpConfig::default()).expect("a candidate");
        assert_eq!(check.outcome, LoopOutcome::Accepted, "{check:?}");
        assert!((check.pose[0] - truth[0]).abs() < 0.01 && (check.pose[1] - truth[1]).abs() < 0.01 && (check.pose[2] - truth[2]).abs() < 0.1f64.to_radians(), "{check:?}");
        assert!(check.score > 0.6 && check.degeneracy > 0.1, "{check:?}");
        // Too little path since the old keyframe: no candidate at all.
        let strict = LoopConfig { min_path_m: 1e3, ..config };
        assert!(try_close(&strict, &poses, &clouds, k, &LineMapConfig::default(), &IcpConfig::default()).is_none());
    }

    /// In a featureless corridor the match slides along the axis: refused as degenerate.
    #[test]
    fn a_corridor_closure_is_refused_as_degenerate() {
        let world = corridor();
        let mut poses = out_and_back(120);
        let k = poses.len() - 1;
        poses[k] = [0.3, 0.1, 0.01];
        let clouds_owned: Vec<Vec<[f32; 2]>> = poses.iter().map(|p| seen_from(&world, *p)).collect();
        let clouds: Vec<&[[f32; 2]]> = clouds_owned.iter().map(|c| c.as_slice()).collect();
        let config = LoopConfig { min_path_m: 4.0, ..Default::default() };
        let check = try_close(&config, &poses, &clouds, k, &LineMapConfig::default(), &IcpConfig::default()).expect("a candidate");
        assert_eq!(check.outcome, LoopOutcome::Degenerate, "{check:?}");
        assert!(check.degeneracy < 1e-3, "{check:?}");
    }
}
