//! A pure-pursuit path follower for the quadruped until CrowdMove lands:
//! steer for a point a lookahead ahead along the path, slow down towards
//! its end, turn in place when that point is far off the nose, and side-step
//! against the cross-track error (the legs can).

use serde::{Deserialize, Serialize};

use crate::costmap::dist2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PurePursuitConfig {
    pub lookahead_m: f64,
    pub max_forward_m_s: f64,
    pub max_side_m_s: f64,
    pub max_yaw_rate_rad_s: f64,
    /// Past this heading error to the lookahead point, turn in place, radians.
    pub turn_in_place_rad: f64,
    /// Yaw rate per radian of heading error when turning in place, 1/s.
    pub yaw_gain: f64,
    /// Side speed per metre of cross-track error, 1/s.
    pub side_gain: f64,
    /// Speed falls linearly to `min_forward_m_s` over this distance before the end, metres.
    pub slow_down_m: f64,
    pub min_forward_m_s: f64,
    /// Within this of the path's end the follower stops, metres.
    pub goal_tolerance_m: f64,
    /// With a progress hint, the closest point is looked for this far along the path, metres.
    pub search_window_m: f64,
}

impl Default for PurePursuitConfig {
    fn default() -> Self {
        Self {
            lookahead_m: 0.8,
            max_forward_m_s: 0.8,
            max_side_m_s: 0.3,
            max_yaw_rate_rad_s: 1.0,
            turn_in_place_rad: 0.9,
            yaw_gain: 1.5,
            side_gain: 1.0,
            slow_down_m: 1.0,
            min_forward_m_s: 0.1,
            goal_tolerance_m: 0.15,
            search_window_m: 5.0,
        }
    }
}

/// A body-frame velocity command and where the robot stands on the path.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowCommand {
    /// m/s along body x.
    pub forward_m_s: f64,
    /// m/s along body y (left positive).
    pub side_m_s: f64,
    /// rad/s about body z (counter-clockwise positive).
    pub yaw_rate_rad_s: f64,
    /// The path's end is reached: the command is zero.
    pub done: bool,
    /// Distance from the robot to the path (left of the path positive), metres.
    pub cross_track_m: f64,
    /// Path length from the closest point to the end, metres.
    pub remaining_m: f64,
    /// Index of the path segment the closest point lies on (a progress hint for the next call).
    pub segment: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PurePursuit {
    pub config: PurePursuitConfig,
}

impl PurePursuit {
    pub fn new(config: PurePursuitConfig) -> Self {
        Self { config }
    }

    /// The command for a robot at `pose_world` (x, y, yaw) following
    /// `path_world`; the closest point is searched over the whole path.
    pub fn command(&self, pose_world: [f64; 3], path_world: &[[f64; 2]]) -> FollowCommand {
        self.command_from(pose_world, path_world, None)
    }

    /// As [`PurePursuit::command`], the closest point searched from segment
    /// `progress` on (the last command's `segment`), so that a path that
    /// passes near itself is followed in order.
    pub fn command_from(&self, pose_world: [f64; 3], path_world: &[[f64; 2]], progress: Option<usize>) -> FollowCommand {
        let c = &self.config;
        let pos = [pose_world[0], pose_world[1]];
        let Some(&end) = path_world.last() else { return FollowCommand { done: true, ..Default::default() } };
        if pose_world.iter().any(|v| !v.is_finite()) {
            return FollowCommand::default();
        }
        let (segment, s_closest, cross_track) = closest_on_path(path_world, pos, progress, c.search_window_m);
        let total = cumulative(path_world).last().copied().unwrap_or(0.0);
        let remaining = (total - s_closest).max(0.0);
        let to_end = dist2(pos, end);
        let base = FollowCommand { cross_track_m: cross_track, remaining_m: remaining, segment, ..Default::default() };
        if to_end <= c.goal_tolerance_m && remaining <= c.lookahead_m {
            return FollowCommand { done: true, ..base };
        }
        // The lookahead point: along the path, or the end itself once it is nearer than that.
        let target = if remaining <= c.lookahead_m { end } else { point_at(path_world, s_closest + c.lookahead_m) };
        let (sy, cy) = pose_world[2].sin_cos();
        let (dx, dy) = (target[0] - pos[0], target[1] - pos[1]);
        let (tx, ty) = (cy * dx + sy * dy, -sy * dx + cy * dy);
        let alpha = ty.atan2(tx);
        if alpha.abs() > c.turn_in_place_rad {
            return FollowCommand { yaw_rate_rad_s: (c.yaw_gain * alpha).clamp(-c.max_yaw_rate_rad_s, c.max_yaw_rate_rad_s), ..base };
        }
        let ld = tx.hypot(ty).max(1e-6);
        let left = if remaining <= c.lookahead_m { to_end } else { remaining };
        let slow = (left / c.slow_down_m).min(1.0);
        let mut forward = (c.max_forward_m_s * slow * alpha.cos()).max(c.min_forward_m_s.min(c.max_forward_m_s));
        let curvature = 2.0 * alpha.sin() / ld;
        let mut yaw_rate = forward * curvature;
        if yaw_rate.abs() > c.max_yaw_rate_rad_s {
            forward *= c.max_yaw_rate_rad_s / yaw_rate.abs();
            yaw_rate = yaw_rate.signum() * c.max_yaw_rate_rad_s;
        }
        // Back onto the path sideways: the cross-track error seen in the body frame.
        let side = (-c.side_gain * cross_track * alpha.cos()).clamp(-c.max_side_m_s, c.max_side_m_s);
        FollowCommand { forward_m_s: forward, side_m_s: side, yaw_rate_rad_s: yaw_rate, ..base }
    }
}

fn cumulative(path: &[[f64; 2]]) -> Vec<f64> {
    let mut acc = Vec::with_capacity(path.len());
    let mut s = 0.0;
    for (i, p) in path.iter().enumerate() {
        if i > 0 {
            s += dist2(path[i - 1], *p);
        }
        acc.push(s);
    }
    acc
}

/// (segment, arc length, signed distance, left positive) of the point of
/// the path closest to `pos`.
fn closest_on_path(path: &[[f64; 2]], pos: [f64; 2], progress: Option<usize>, window_m: f64) -> (usize, f64, f64) {
    if path.len() == 1 {
        return (0, 0.0, 0.0);
    }
    let acc = cumulative(path);
    let first = progress.unwrap_or(0).min(path.len() - 2);
    let mut best = (f64::INFINITY, 0usize, 0.0f64, 0.0f64);
    for i in first..path.len() - 1 {
        if progress.is_some() && acc[i] > acc[first] + window_m {
            break;
        }
        let (a, b) = (path[i], path[i + 1]);
        let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = ux * ux + uy * uy;
        let t = if len2 > 0.0 { (((pos[0] - a[0]) * ux + (pos[1] - a[1]) * uy) / len2).clamp(0.0, 1.0) } else { 0.0 };
        let q = [a[0] + t * ux, a[1] + t * uy];
        let d = dist2(pos, q);
        if d < best.0 {
            let side = ux * (pos[1] - a[1]) - uy * (pos[0] - a[0]);
            best = (d, i, acc[i] + t * len2.sqrt(), if side >= 0.0 { d } else { -d });
        }
    }
    (best.1, best.2, best.3)
}

/// The point at arc length `s` along the path (clamped to its ends).
fn point_at(path: &[[f64; 2]], s: f64) -> [f64; 2] {
    let mut acc = 0.0;
    for w in path.windows(2) {
        let l = dist2(w[0], w[1]);
        if acc + l >= s && l > 0.0 {
            let t = (s - acc) / l;
            return [w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1])];
        }
        acc += l;
    }
    *path.last().unwrap_or(&[0.0, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Drives a kinematic robot (body-frame velocities, 20 Hz) until done or
    /// `max_s`; returns the poses and the commands.
    fn simulate(f: &PurePursuit, mut pose: [f64; 3], path: &[[f64; 2]], max_s: f64) -> (Vec<[f64; 3]>, Vec<FollowCommand>) {
        let dt = 0.05;
        let (mut poses, mut cmds, mut hint) = (vec![pose], Vec::new(), None);
        for _ in 0..(max_s / dt) as usize {
            let c = f.command_from(pose, path, hint);
            hint = Some(c.segment);
            cmds.push(c);
            if c.done {
                break;
            }
            let (s, co) = pose[2].sin_cos();
            pose = [pose[0] + (c.forward_m_s * co - c.side_m_s * s) * dt, pose[1] + (c.forward_m_s * s + c.side_m_s * co) * dt, pose[2] + c.yaw_rate_rad_s * dt];
            poses.push(pose);
        }
        (poses, cmds)
    }

    fn distance_to_path(path: &[[f64; 2]], p: [f64; 3]) -> f64 {
        closest_on_path(path, [p[0], p[1]], None, 0.0).2.abs()
    }

    fn within_limits(cmds: &[FollowCommand], c: &PurePursuitConfig) {
        for k in cmds {
            assert!(k.forward_m_s.abs() <= c.max_forward_m_s + 1e-9 && k.side_m_s.abs() <= c.max_side_m_s + 1e-9 && k.yaw_rate_rad_s.abs() <= c.max_yaw_rate_rad_s + 1e-9, "{k:?}");
        }
    }

    #[test]
    fn follows_a_straight_path_and_stops_at_its_end() {
        let f = PurePursuit::default();
        let path: Vec<[f64; 2]> = (0..=100).map(|i| [0.1 * i as f64, 0.0]).collect();
        let (poses, cmds) = simulate(&f, [0.0, 0.0, 0.0], &path, 60.0);
        assert!(cmds.last().unwrap().done, "reached the end");
        let last = poses.last().unwrap();
        assert!(dist2([last[0], last[1]], [10.0, 0.0]) <= 0.15 + 1e-9, "{last:?}");
        assert!(poses.iter().all(|&p| distance_to_path(&path, p) < 0.2));
        within_limits(&cmds, &f.config);
        // Cruising at the top speed mid-path, slower at the end.
        assert!(cmds[40].forward_m_s > 0.79);
        assert!(cmds[cmds.len() - 2].forward_m_s < 0.3);
        // Starting half a metre off the path and 0.3 rad off: back on it within 4 m.
        let (poses, _) = simulate(&f, [0.0, 0.5, 0.3], &path, 60.0);
        assert!(poses.iter().filter(|p| p[0] > 4.0).all(|&p| distance_to_path(&path, p) < 0.05), "converged");
    }

    #[test]
    fn follows_a_curve_within_twenty_centimetres() {
        let f = PurePursuit::default();
        // A 3 m radius half circle, then a straight.
        let mut path: Vec<[f64; 2]> = (0..=60).map(|i| {
            let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 60.0;
            [3.0 * a.cos(), 3.0 + 3.0 * a.sin()]
        }).collect();
        path.extend((1..=30).map(|i| [-0.1 * i as f64, 6.0]));
        let (poses, cmds) = simulate(&f, [0.0, 0.0, 0.0], &path, 120.0);
        assert!(cmds.last().unwrap().done);
        let worst = poses.iter().map(|&p| distance_to_path(&path, p)).fold(0.0, f64::max);
        assert!(worst < 0.2, "worst {worst}");
        within_limits(&cmds, &f.config);
        eprintln!("pure pursuit on a 3 m radius curve: worst deviation {worst:.3} m, {} steps", cmds.len());
    }

    #[test]
    fn turns_in_place_when_facing_away() {
        let f = PurePursuit::default();
        let path: Vec<[f64; 2]> = (0..=50).map(|i| [0.1 * i as f64, 0.0]).collect();
        let (poses, cmds) = simulate(&f, [0.0, 0.0, 3.0], &path, 60.0);
        assert!(cmds[0].forward_m_s == 0.0 && cmds[0].side_m_s == 0.0 && cmds[0].yaw_rate_rad_s < 0.0, "{:?}", cmds[0]);
        assert!(cmds.last().unwrap().done);
        assert!(poses.iter().all(|&p| distance_to_path(&path, p) < 0.2));
        // No path, no motion.
        assert!(f.command([0.0, 0.0, 0.0], &[]).done);
        assert_eq!(f.command([f64::NAN, 0.0, 0.0], &path).forward_m_s, 0.0);
    }

    #[test]
    fn follows_a_lattice_path_through_the_campus_without_touching_walls() {
        use crate::costmap::{CostMap, CostMapConfig, LETHAL};
        use crate::lattice::{LatticeConfig, LatticePlanner};
        let cm = CostMap::from_grid(&crate::test_maps::campus_like_grid(), &CostMapConfig::default());
        let mut planner = LatticePlanner::new(LatticeConfig::default());
        let plan = planner.plan(&cm, [15.0, 10.0, 0.0], [60.0, 40.0]).unwrap();
        let path = plan.points_world();
        let f = PurePursuit::default();
        let (poses, cmds) = simulate(&f, [15.0, 10.0, 0.0], &path, 400.0);
        assert!(cmds.last().unwrap().done, "reached the goal");
        let worst = poses.iter().map(|&p| distance_to_path(&path, p)).fold(0.0, f64::max);
        assert!(poses.iter().all(|p| cm.cost_at_world([p[0], p[1]]) < LETHAL), "never in the lethal zone");
        assert!(worst < 0.35, "worst {worst}");
        eprintln!("pure pursuit on the 75 m campus path: worst deviation {worst:.3} m, {:.0} s", cmds.len() as f64 * 0.05);
    }
}
