//! The 2D mapper's last pass, once its graph is optimised with the loop
//! closures found on the way: the map is now consistent to a few decimetres,
//! so every keyframe that comes near older ones (far back along the path)
//! can be matched against their submap by point-to-line ICP straight from
//! its optimised pose, without a search. On the way only one candidate per
//! keyframe is tried, with a wide correlative search and checks strict
//! enough for a map metres off; here several old places per keyframe are
//! tried and many more constraints pass, which ties every revisit to the
//! first visit (global consistency: the long relations of Kuemmerle et
//! al.'s metric). The edges join the graph under the same robust kernel.
//! Off by default: with the front end's point-to-point fallback the
//! closures found on the way already tie the map (see [`RefineConfig`]'s
//! default for the measurement).

use std::collections::HashMap;

use serde::Serialize;

use crate::correlative::{CorrelativeGrid, SearchWindow};
use crate::icp2d::{self, IcpConfig, LineMap2d, LineMapConfig};
use crate::loop_closure2d::translation_degeneracy;
use crate::pose_graph::between;
use crate::slam2d::world_points;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineConfig {
    /// Passes of (match every keyframe, re-optimise); 0: no refinement.
    pub rounds: usize,
    /// An old keyframe is a candidate when it lies within `radius_m` of the
    /// new one and at least `min_gap_keyframes` and `min_path_m` of path back.
    pub radius_m: f64,
    pub min_gap_keyframes: usize,
    pub min_path_m: f64,
    /// Old places tried per keyframe, at least `neighbourhood` keyframes apart.
    pub max_candidates: usize,
    /// A submap is the keyframes `neighbourhood` either side of a centre;
    /// centres are multiples of `block` so that submaps are built once per round.
    pub neighbourhood: usize,
    pub block: usize,
    /// A correlative search around the optimised pose before ICP (None:
    /// ICP from the pose): where the map is still decimetres off, ICP's
    /// correspondences alone would lock onto the wrong wall. The field
    /// covers the submap's points within `field_radius_m` of the keyframe.
    pub window: Option<SearchWindow>,
    pub field_radius_m: f64,
    pub field_resolution_m: f64,
    pub field_sigma_m: f64,
    /// ICP's correspondence distance (the map's remaining error must lie within it).
    pub max_distance_m: f64,
    /// Largest distance between the searched pose and ICP's.
    pub max_refinement_m: f64,
    pub min_inlier_fraction: f64,
    pub max_rms_m: f64,
    pub min_degeneracy: f64,
    /// Largest correction of the optimised pose a match may make.
    pub max_correction_m: f64,
    pub max_correction_rad: f64,
    /// The edges' sigmas and DCS Phi.
    pub sigma_m: f64,
    pub sigma_rad: f64,
    pub dcs_phi: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self {
            // Off: measured on ACES (full log, default front end with its
            // point-to-point fallback), two rounds gave 0.0373 m / 0.341
            // degrees on the relations before 400.79 s, the same as none,
            // and 1.7 times the mapping's time. With the front end that
            // dropped unlined points (before the fallback) two rounds
            // took all relations from 0.0572 m / 0.452 degrees to 0.0553 m
            // / 0.438: a pass for a front end that misses closures.
            rounds: 0,
            radius_m: 3.0,
            min_gap_keyframes: 40,
            min_path_m: 8.0,
            max_candidates: 3,
            neighbourhood: 20,
            block: 10,
            // With a +-1 m / 5 degree search first: 0.0374 m / 0.343 degrees on
            // ACES's relations before 400.79 s, against 0.0373 m / 0.341
            // without (full log mapped, those relations scored): not worth its time.
            window: None,
            field_radius_m: 15.0,
            field_resolution_m: 0.05,
            field_sigma_m: 0.05,
            max_distance_m: 0.3,
            max_refinement_m: 0.15,
            min_inlier_fraction: 0.5,
            max_rms_m: 0.06,
            min_degeneracy: 0.03,
            max_correction_m: 0.5,
            max_correction_rad: 5f64.to_radians(),
            sigma_m: 0.03,
            sigma_rad: 0.5f64.to_radians(),
            dcs_phi: 1.0,
        }
    }
}

/// One match tried: keyframe `keyframe` seen from the submap centred on keyframe `centre`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RefineMatch {
    pub keyframe: usize,
    pub centre: usize,
    /// `keyframe`'s pose in `centre`'s frame (the edge's measurement).
    pub measurement: [f64; 3],
    pub converged: bool,
    pub inlier_fraction: f64,
    pub rms_m: f64,
    pub degeneracy: f64,
    pub correction_m: f64,
    pub correction_deg: f64,
    /// The correlative search's score and the distance ICP moved from its pose (0 without a search).
    pub search_score: f64,
    pub refinement_m: f64,
    pub accepted: bool,
}

/// Counts of one round.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RefineRound {
    pub tried: usize,
    pub accepted: usize,
}

/// The old places keyframe `k` is matched against: submap centres, nearest first.
fn candidates(config: &RefineConfig, poses: &[[f64; 3]], path: &[f64], k: usize) -> Vec<usize> {
    let Some(last) = k.checked_sub(config.min_gap_keyframes + config.neighbourhood) else { return Vec::new() };
    let here = poses[k];
    let dist = |i: usize| (poses[i][0] - here[0]).hypot(poses[i][1] - here[1]);
    let mut near: Vec<(f64, usize)> = (0..=last).filter(|&i| path[k] - path[i] >= config.min_path_m).map(|i| (dist(i), i)).filter(|(d, _)| *d < config.radius_m).collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut picked: Vec<usize> = Vec::new();
    for (_, i) in near {
        if picked.len() >= config.max_candidates {
            break;
        }
        if picked.iter().all(|&p| p.abs_diff(i) > config.neighbourhood) {
            picked.push(i);
        }
    }
    // Snap to a block centre that keeps the whole submap old enough.
    picked.into_iter().map(|i| ((i + config.block / 2) / config.block * config.block).min(last / config.block * config.block)).collect()
}

/// Matches every keyframe against its old places at the current `poses`
/// (`clouds`: the keyframes' scans, robot frame): every match tried, the
/// accepted ones marked.
pub fn find_matches(config: &RefineConfig, poses: &[[f64; 3]], clouds: &[&[[f32; 2]]], line_map: &LineMapConfig, icp: &IcpConfig) -> (Vec<RefineMatch>, RefineRound) {
    let mut path = vec![0.0; poses.len()];
    for i in 1..poses.len() {
        path[i] = path[i - 1] + (poses[i][0] - poses[i - 1][0]).hypot(poses[i][1] - poses[i - 1][1]);
    }
    let icp = IcpConfig { max_distance_m: config.max_distance_m, ..*icp };
    let mut submaps: HashMap<usize, LineMap2d> = HashMap::new();
    let mut out = Vec::new();
    let mut round = RefineRound::default();
    for k in 0..poses.len() {
        let mut centres = candidates(config, poses, &path, k);
        centres.dedup();
        for c in centres {
            let map = submaps.entry(c).or_insert_with(|| {
                let (lo, hi) = (c.saturating_sub(config.neighbourhood), (c + config.neighbourhood).min(poses.len() - 1));
                let points: Vec<[f64; 2]> = (lo..=hi).flat_map(|i| world_points(poses[i], clouds[i])).collect();
                LineMap2d::build(&points, line_map)
            });
            round.tried += 1;
            let (start, search_score) = match &config.window {
                None => (poses[k], 0.0),
                Some(w) => {
                    let (lo, hi) = (c.saturating_sub(config.neighbourhood), (c + config.neighbourhood).min(poses.len() - 1));
                    let here = poses[k];
                    let near: Vec<[f64; 2]> = (lo..=hi).flat_map(|i| world_points(poses[i], clouds[i])).filter(|p| (p[0] - here[0]).hypot(p[1] - here[1]) <= config.field_radius_m).collect();
                    let best = CorrelativeGrid::from_points(&near, config.field_resolution_m, config.field_sigma_m, crate::correlative::DEFAULT_LEVELS).ok().and_then(|g| g.search(clouds[k], here, w, 1).first().copied());
                    best.map_or((here, 0.0), |b| (b.pose, b.score))
                }
            };
            let r = icp2d::align(map, clouds[k], start, None, &icp);
            let refinement_m = (r.pose[0] - start[0]).hypot(r.pose[1] - start[1]);
            let d = between(poses[k], r.pose);
            let correction_m = d[0].hypot(d[1]);
            let degeneracy = translation_degeneracy(&r.hessian, r.inliers);
            // Not `converged`: under the Huber kernel the last steps often
            // dither above ICP's epsilon though the pose has settled.
            let accepted = r.inlier_fraction >= config.min_inlier_fraction
                && (config.window.is_none() || refinement_m <= config.max_refinement_m)
                && r.rms_m <= config.max_rms_m
                && degeneracy >= config.min_degeneracy
                && correction_m <= config.max_correction_m
                && d[2].abs() <= config.max_correction_rad;
            round.accepted += accepted as usize;
            out.push(RefineMatch { keyframe: k, centre: c, measurement: between(poses[c], r.pose), converged: r.converged, inlier_fraction: r.inlier_fraction, rms_m: r.rms_m, degeneracy, correction_m, correction_deg: d[2].abs().to_degrees(), search_score, refinement_m, accepted });
        }
    }
    (out, round)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loop_closure2d::tests::{room, seen_from};
    use crate::pose_graph::{compose, wrap};

    /// Out along x and back (120 keyframes); the return's estimates have
    /// drifted 0.25 m and 2 degrees. Every accepted match measures the
    /// true relative pose (within a centimetre and a tenth of a degree),
    /// and the drifted keyframes near the old ones find matches.
    #[test]
    fn drifted_returns_are_matched_to_their_true_relative_pose() {
        let world = room();
        let n = 120;
        let truth: Vec<[f64; 3]> = (0..n).map(|i| {
            let x = if i <= n / 2 { i as f64 * 0.08 } else { (n - 1 - i) as f64 * 0.08 };
            [x - 2.0, 0.3 * (i as f64 * 0.1).sin(), 0.05 * (i as f64 * 0.07).cos()]
        }).collect();
        let drift = [0.25, -0.15, 2f64.to_radians()];
        let poses: Vec<[f64; 3]> = truth.iter().enumerate().map(|(i, t)| if i >= 90 { compose(*t, drift) } else { *t }).collect();
        let owned: Vec<Vec<[f32; 2]>> = truth.iter().map(|t| seen_from(&world, *t)).collect();
        let clouds: Vec<&[[f32; 2]]> = owned.iter().map(|c| c.as_slice()).collect();
        let window = SearchWindow { half_xy_m: 1.0, half_yaw_rad: 5f64.to_radians(), yaw_step_rad: 0.5f64.to_radians() };
        for search in [None, Some(window)] {
            let config = RefineConfig { min_path_m: 2.0, window: search, ..Default::default() };
            let (matches, round) = find_matches(&config, &poses, &clouds, &LineMapConfig::default(), &IcpConfig::default());
            assert_eq!(round.tried, matches.len());
            let accepted: Vec<&RefineMatch> = matches.iter().filter(|m| m.accepted).collect();
            assert!(accepted.iter().filter(|m| m.keyframe >= 90).count() >= 20, "{round:?}");
            for m in &accepted {
                let want = between(truth[m.centre], truth[m.keyframe]);
                let e = between(want, m.measurement);
                assert!(e[0].hypot(e[1]) < 0.01 && wrap(e[2]).abs() < 0.1f64.to_radians(), "{m:?} against {want:?}");
            }
        }
    }
}
