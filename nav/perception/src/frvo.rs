//! Frontal RVO (F-RVO) pedestrian motion model, after DensePeds (Chandra et al.,
//! IROS 2019): every pedestrian is `[position, velocity, preferred velocity along
//! the facing direction, shoulder length, shoulder width]`; the neighbours in range
//! *in front* of a pedestrian (people do not react to those behind them) give
//! reciprocal velocity obstacles (ORCA half-planes); the new velocity is the
//! admissible velocity nearest the preferred one, found by [`crate::lp::solve`].
//!
//! The body is an ellipse: half the shoulder length across, half the shoulder
//! width (chest depth) along the facing direction. Two people passing shoulder to
//! shoulder therefore need more room than two walking in single file, which is
//! what the frontal shape is for.

use serde::{Deserialize, Serialize};

use crate::geometry::det;
use crate::lp::{self, Line};
use crate::Vec2;

/// One pedestrian's F-RVO state, world frame, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pedestrian {
    pub position: Vec2,
    pub velocity: Vec2,
    /// Where the pedestrian wants to go; its direction is the facing direction.
    pub preferred_velocity: Vec2,
    /// Shoulder to shoulder (across the body), metres.
    pub shoulder_length: f64,
    /// Chest to back (along the facing direction), metres.
    pub shoulder_width: f64,
}

/// Typical adult shoulder breadth, used when nothing better is known.
pub const DEFAULT_SHOULDER_LENGTH_M: f64 = 0.45;
/// Typical adult chest depth.
pub const DEFAULT_SHOULDER_WIDTH_M: f64 = 0.28;

impl Pedestrian {
    /// A pedestrian with average shoulders.
    pub fn new(position: Vec2, velocity: Vec2, preferred_velocity: Vec2) -> Self {
        Self {
            position,
            velocity,
            preferred_velocity,
            shoulder_length: DEFAULT_SHOULDER_LENGTH_M,
            shoulder_width: DEFAULT_SHOULDER_WIDTH_M,
        }
    }

    /// Unit facing direction: that of the preferred velocity, else of the velocity;
    /// `None` for someone standing still (who then watches all around).
    pub fn facing(&self, min_speed: f64) -> Option<Vec2> {
        [self.preferred_velocity, self.velocity]
            .into_iter()
            .find(|v| v.norm() > min_speed)
            .map(|v| v.normalize())
    }

    /// Distance from the centre to the body ellipse's edge in unit direction `u`.
    pub fn radius_towards(&self, u: Vec2, facing: Option<Vec2>) -> f64 {
        let across = 0.5 * self.shoulder_length;
        let along = 0.5 * self.shoulder_width;
        let Some(f) = facing else {
            // Unknown orientation: the circle that contains the ellipse.
            return across.max(along);
        };
        let cos = u.dot(&f);
        let sin = det(f, u);
        across * along / ((across * cos).powi(2) + (along * sin).powi(2)).sqrt().max(1e-12)
    }
}

/// F-RVO parameters. Defaults are the shipped values, tuned on all of ETH/UCY
/// for deployment (see `predict_tuning`; the reported figures are held out),
/// with configuration files overriding any of them.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct FrvoConfig {
    /// Neighbours further than this are ignored, metres.
    pub neighbor_range_m: f64,
    /// At most this many (nearest) neighbours give constraints.
    pub max_neighbors: usize,
    /// Velocity obstacles look this far ahead, seconds.
    pub time_horizon_s: f64,
    /// Speed limit of the linear program, metres per second.
    pub max_speed_mps: f64,
    /// Neighbours within this angle of the facing direction are "in front"
    /// (pi/2 = the frontal half-plane, pi = all around), radians.
    pub front_half_angle_rad: f64,
    /// Added to the two bodies' radii: the personal space people keep, metres.
    /// Negative values let people pass closer than their full shoulder breadth,
    /// as they do in a crowd by turning their shoulders.
    pub personal_space_m: f64,
    /// People already closer than their bodies plus personal space (friends
    /// walking together, a group chatting) accept that distance: the combined
    /// radius is capped at this fraction of the current distance instead of
    /// pushing them apart. 0 disables the cap.
    pub accepted_closeness: f64,
    /// Below this speed a pedestrian has no facing direction, metres per second.
    pub min_facing_speed_mps: f64,
    /// Velocity relaxes towards the preferred one with this time constant; the LP
    /// is aimed at the relaxed velocity (inertia of walking), seconds.
    pub relaxation_time_s: f64,
}

impl Default for FrvoConfig {
    fn default() -> Self {
        Self {
            neighbor_range_m: 3.0,
            max_neighbors: 10,
            time_horizon_s: 0.5,
            max_speed_mps: 3.0,
            front_half_angle_rad: std::f64::consts::FRAC_PI_2,
            personal_space_m: -0.1,
            accepted_closeness: 0.8,
            min_facing_speed_mps: 0.2,
            relaxation_time_s: 1.0,
        }
    }
}

/// Whether `other` is in front of `me` (or `me` has no facing and sees all round).
fn sees(me: &Pedestrian, facing: Option<Vec2>, other: &Pedestrian, cfg: &FrvoConfig) -> bool {
    let Some(f) = facing else { return true };
    let rel = other.position - me.position;
    let dist = rel.norm();
    if dist <= 1e-9 {
        return true;
    }
    rel.dot(&f) / dist >= cfg.front_half_angle_rad.cos() - 1e-12
}

/// The ORCA half-plane that agent `a` must respect because of `b`, where `a`
/// takes the share `responsibility` of the avoidance (0.5 reciprocal, 1 alone).
/// `dt` is the integration step, used for the in-collision case.
pub fn orca_line(
    a: &Pedestrian,
    b: &Pedestrian,
    combined_radius: f64,
    responsibility: f64,
    time_horizon: f64,
    dt: f64,
) -> Line {
    let rel_pos = b.position - a.position;
    let rel_vel = a.velocity - b.velocity;
    let dist_sq = rel_pos.norm_squared();
    let r = combined_radius;
    let r_sq = r * r;
    let inv_t = 1.0 / time_horizon;
    let (direction, u);
    if dist_sq > r_sq {
        // w: from the cut-off disc's centre to the relative velocity.
        let w = rel_vel - inv_t * rel_pos;
        let w_len_sq = w.norm_squared();
        let dot1 = w.dot(&rel_pos);
        if dot1 < 0.0 && dot1 * dot1 > r_sq * w_len_sq {
            // Nearest boundary point is on the cut-off disc.
            let w_len = w_len_sq.sqrt();
            let unit_w = w / w_len;
            direction = Vec2::new(unit_w.y, -unit_w.x);
            u = (r * inv_t - w_len) * unit_w;
        } else {
            // Nearest boundary point is on a leg of the cone.
            let leg = (dist_sq - r_sq).sqrt();
            direction = if det(rel_pos, w) > 0.0 {
                Vec2::new(rel_pos.x * leg - rel_pos.y * r, rel_pos.x * r + rel_pos.y * leg) / dist_sq
            } else {
                -Vec2::new(rel_pos.x * leg + rel_pos.y * r, -rel_pos.x * r + rel_pos.y * leg) / dist_sq
            };
            u = rel_vel.dot(&direction) * direction - rel_vel;
        }
    } else {
        // Already overlapping: resolve within one step.
        let inv_dt = 1.0 / dt;
        let w = rel_vel - inv_dt * rel_pos;
        let w_len = w.norm().max(1e-12);
        let unit_w = w / w_len;
        direction = Vec2::new(unit_w.y, -unit_w.x);
        u = (r * inv_dt - w_len) * unit_w;
    }
    Line { point: a.velocity + responsibility * u, direction }
}

/// Unit direction from `a` to `b` at their closest approach within `horizon`
/// (current velocities). The body ellipses are compared along this direction,
/// because that is where they would touch: two people walking head-on meet
/// shoulder to shoulder, not chest to chest.
fn closest_approach_direction(a: &Pedestrian, b: &Pedestrian, horizon: f64) -> Vec2 {
    let rel_pos = b.position - a.position;
    let rel_vel = a.velocity - b.velocity;
    let speed_sq = rel_vel.norm_squared();
    let t = if speed_sq > 1e-12 { (rel_pos.dot(&rel_vel) / speed_sq).clamp(0.0, horizon) } else { 0.0 };
    let at = rel_pos - rel_vel * t;
    let n = at.norm();
    if n > 1e-6 {
        at / n
    } else {
        rel_pos / rel_pos.norm().max(1e-12)
    }
}

/// The F-RVO velocity of pedestrian `i` among `peds` for a step of `dt` seconds.
pub fn new_velocity(i: usize, peds: &[Pedestrian], cfg: &FrvoConfig, dt: f64) -> Vec2 {
    let me = &peds[i];
    let my_facing = me.facing(cfg.min_facing_speed_mps);
    let range_sq = cfg.neighbor_range_m * cfg.neighbor_range_m;
    let mut neighbors: Vec<(f64, usize)> = peds
        .iter()
        .enumerate()
        .filter(|&(j, other)| {
            j != i
                && (other.position - me.position).norm_squared() <= range_sq
                && sees(me, my_facing, other, cfg)
        })
        .map(|(j, other)| ((other.position - me.position).norm_squared(), j))
        .collect();
    neighbors.sort_by(|a, b| a.0.total_cmp(&b.0));
    neighbors.truncate(cfg.max_neighbors);

    let lines: Vec<Line> = neighbors
        .iter()
        .filter_map(|&(d_sq, j)| {
            let other = &peds[j];
            if d_sq <= 1e-18 {
                // Same spot (duplicate detection): no defined direction to avoid.
                return None;
            }
            let u = closest_approach_direction(me, other, cfg.time_horizon_s);
            let other_facing = other.facing(cfg.min_facing_speed_mps);
            let r = me.radius_towards(u, my_facing)
                + other.radius_towards(-u, other_facing)
                + cfg.personal_space_m;
            let dist = d_sq.sqrt();
            let r = if cfg.accepted_closeness > 0.0 { r.min(cfg.accepted_closeness * dist) } else { r };
            // Reciprocal only if the other sees me too; otherwise I avoid alone.
            let responsibility = if sees(other, other_facing, me, cfg) { 0.5 } else { 1.0 };
            Some(orca_line(me, other, r, responsibility, cfg.time_horizon_s, dt))
        })
        .collect();

    let blend = if cfg.relaxation_time_s > 0.0 { (dt / cfg.relaxation_time_s).min(1.0) } else { 1.0 };
    let target = me.velocity + blend * (me.preferred_velocity - me.velocity);
    lp::solve(&lines, cfg.max_speed_mps, target)
}

/// One F-RVO step of every pedestrian (all decide on the same snapshot, then move).
pub fn step(peds: &[Pedestrian], cfg: &FrvoConfig, dt: f64) -> Vec<Pedestrian> {
    let velocities: Vec<Vec2> = (0..peds.len()).map(|i| new_velocity(i, peds, cfg, dt)).collect();
    peds.iter()
        .zip(velocities)
        .map(|(p, v)| Pedestrian { position: p.position + v * dt, velocity: v, ..*p })
        .collect()
}

/// Multi-step prediction: `steps` steps of `dt` seconds, each integrated in
/// `substeps` F-RVO sub-steps. Returns, per pedestrian, the position at the end of
/// every step (`[ped][step]`).
pub fn predict(
    peds: &[Pedestrian],
    cfg: &FrvoConfig,
    dt: f64,
    steps: usize,
    substeps: usize,
) -> Vec<Vec<Vec2>> {
    let substeps = substeps.max(1);
    let h = dt / substeps as f64;
    let mut state = peds.to_vec();
    let mut out = vec![Vec::with_capacity(steps); peds.len()];
    for _ in 0..steps {
        for _ in 0..substeps {
            state = step(&state, cfg, h);
        }
        for (track, p) in out.iter_mut().zip(&state) {
            track.push(p.position);
        }
    }
    out
}

/// How the velocity and preferred velocity are estimated from an observed track.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct HistoryConfig {
    /// Number of most recent displacements averaged into the preferred velocity.
    pub preferred_window: usize,
    /// Weight ratio between one displacement and the next older one (1 = plain mean).
    pub preferred_decay: f64,
    /// Number of most recent displacements averaged into the current velocity.
    pub velocity_window: usize,
    /// Preferred speed is the weighted mean *speed* (not the mean velocity's length,
    /// which shrinks on a curve): keeps the walker's pace when turning.
    pub keep_speed: bool,
    /// Choose the averaging window per pedestrian (1..=`preferred_window`): the
    /// one whose constant-velocity extrapolation from the earlier part of the
    /// observed track best predicts its last `adaptive_holdout` observed positions.
    /// Noisy tracks then get smoothed, smooth curving ones follow their latest motion.
    pub adaptive: bool,
    /// Observed positions held out to choose the window.
    pub adaptive_holdout: usize,
    /// Population prior of the preferred walking speed (crowd simulation uses
    /// about 1.3 m/s): walkers' preferred speed is pulled towards it by
    /// `speed_prior_weight` (0 = observed speed only). Applied only to those
    /// walking faster than `speed_prior_min_mps`, whose heading is reliable.
    pub speed_prior_mps: f64,
    pub speed_prior_weight: f64,
    pub speed_prior_min_mps: f64,
    /// Someone currently slower than this keeps their *current* velocity as the
    /// preferred one: slowing down is usually stopping (at a shop window, to
    /// join a group), and the older, faster steps would carry them on. 0 = off.
    pub slow_follow_mps: f64,
    /// ...but only if their last three displacements keep their direction (cosine
    /// between successive ones at least this): slow *consistent* motion is
    /// walking, slow zig-zag is annotation or detection jitter of someone
    /// standing (-1 = always follow).
    pub slow_follow_min_cos: f64,
    /// Someone whose preferred speed is below this stands still (annotation jitter
    /// is not walking), metres per second.
    pub stand_speed_mps: f64,
    /// Tracks smoother than this keep their latest velocity as the preferred one
    /// instead of the averaged one (0 = off). Smoothness is the [`roughness`] of
    /// the observed track: mean |second difference| over mean |first difference|.
    /// Averaging displacements only pays where they are noisy (hand-clicked or
    /// detected positions, zig-zag of a standing person); on a smooth track the
    /// averaged velocity lags behind a real, persistent change of pace or heading,
    /// and the latest displacement is the better estimate.
    pub smooth_track_roughness: f64,
    /// Positions (the latest ones) in the least-squares straight-line fit that
    /// gives the current velocity of a *rough* track (roughness at least
    /// `smooth_track_roughness`): its slope. 2 (or less) = the last displacement.
    /// Smooth tracks always take the last displacement.
    pub velocity_fit_positions: usize,
    /// If at least 3: the preferred velocity of a rough track is the slope of a
    /// least-squares line through its last this many positions instead of the
    /// decaying mean of displacements (`preferred_window`, `preferred_decay`).
    pub preferred_fit_positions: usize,
}

impl Default for HistoryConfig {
    fn default() -> Self {
        Self {
            preferred_window: 7,
            preferred_decay: 0.55,
            velocity_window: 1,
            keep_speed: false,
            adaptive: false,
            adaptive_holdout: 3,
            stand_speed_mps: 0.2,
            speed_prior_mps: 1.3,
            speed_prior_weight: 0.5,
            speed_prior_min_mps: 1.3,
            slow_follow_mps: 0.5,
            slow_follow_min_cos: 0.5,
            smooth_track_roughness: 0.15,
            velocity_fit_positions: 2,
            preferred_fit_positions: 0,
        }
    }
}

/// How rough an observed track is: the mean length of its second differences
/// (changes of displacement) over the mean length of its displacements (the
/// latter floored at 1 mm, so a standing person's jitter counts as very rough).
/// Dimensionless and independent of the frame rate's units; `None` with fewer
/// than three positions. Pure measurement noise of std `s` on a walk of `d` per
/// frame gives about `2.2 s / d`; a smooth curve of turn rate `w` rad per frame
/// gives `w`.
pub fn roughness(history: &[Vec2]) -> Option<f64> {
    let n = history.len();
    if n < 3 {
        return None;
    }
    let d1: f64 = history.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>() / (n - 1) as f64;
    let d2: f64 = history.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).norm()).sum::<f64>() / (n - 2) as f64;
    Some(d2 / d1.max(1e-3))
}

/// Least-squares straight-line fit of the last `positions` points of `history`
/// (oldest first, `dt` apart): the slope, a velocity. With two points it is the
/// finite difference; with more, white position noise of variance `s^2` gives a
/// velocity error of variance `s^2 / (dt^2 sum (t_k - mean t)^2)` instead of
/// `2 s^2 / dt^2`.
pub fn least_squares_velocity(history: &[Vec2], dt: f64, positions: usize) -> Vec2 {
    let m = positions.min(history.len());
    if m < 2 {
        return Vec2::zeros();
    }
    let pts = &history[history.len() - m..];
    let mean_t = (m - 1) as f64 / 2.0;
    let mean_p = pts.iter().fold(Vec2::zeros(), |a, p| a + p) / m as f64;
    let (mut num, mut den) = (Vec2::zeros(), 0.0);
    for (k, p) in pts.iter().enumerate() {
        let t = k as f64 - mean_t;
        num += t * (p - mean_p);
        den += t * t;
    }
    num / (den * dt)
}

/// Weighted mean of the last `window` displacements of `history` (oldest first),
/// newest weighted 1, the one before `decay`, then `decay^2`, ...; per second.
fn weighted_velocity(history: &[Vec2], dt: f64, window: usize, decay: f64) -> Vec2 {
    let n = history.len();
    if n < 2 || window == 0 {
        return Vec2::zeros();
    }
    let mut sum = Vec2::zeros();
    let mut weights = 0.0;
    let mut w = 1.0;
    for k in 0..window.min(n - 1) {
        let d = history[n - 1 - k] - history[n - 2 - k];
        sum += w * d;
        weights += w;
        w *= decay;
    }
    sum / (weights * dt)
}

/// Velocity and preferred velocity of a pedestrian observed at `history`
/// (positions `dt` seconds apart, oldest first).
pub fn estimate_from_history(history: &[Vec2], dt: f64, cfg: &HistoryConfig) -> (Vec2, Vec2) {
    let smooth = cfg.smooth_track_roughness > 0.0
        && roughness(history).is_some_and(|r| r < cfg.smooth_track_roughness);
    let velocity = if !smooth && cfg.velocity_fit_positions > 2 {
        least_squares_velocity(history, dt, cfg.velocity_fit_positions)
    } else {
        weighted_velocity(history, dt, cfg.velocity_window, 1.0)
    };
    let window = if smooth {
        1
    } else if cfg.adaptive {
        self_validated_window(history, cfg)
    } else {
        cfg.preferred_window
    };
    let mut preferred = if !smooth && cfg.preferred_fit_positions >= 3 {
        least_squares_velocity(history, dt, cfg.preferred_fit_positions)
    } else {
        weighted_velocity(history, dt, window, cfg.preferred_decay)
    };
    if cfg.keep_speed {
        let speed = weighted_speed(history, dt, cfg.preferred_window, cfg.preferred_decay);
        let n = preferred.norm();
        if n > 1e-9 {
            preferred *= speed / n;
        }
    }
    let following = velocity.norm() < cfg.slow_follow_mps && direction_consistent(history, 3, cfg.slow_follow_min_cos);
    if following {
        preferred = velocity;
    }
    let speed = preferred.norm();
    if following {
        // Keep the slow walker's own velocity: neither stand-still nor speed prior.
    } else if speed < cfg.stand_speed_mps {
        preferred = Vec2::zeros();
    } else if cfg.speed_prior_weight > 0.0 && speed >= cfg.speed_prior_min_mps {
        let target = speed + cfg.speed_prior_weight * (cfg.speed_prior_mps - speed);
        preferred *= target / speed;
    }
    (velocity, preferred)
}

/// Whether the last `n` pairs of successive displacements turn by no more than
/// `acos(min_cos)` each (a zero-length displacement counts as inconsistent).
fn direction_consistent(history: &[Vec2], n: usize, min_cos: f64) -> bool {
    let len = history.len();
    if len < 3 {
        return min_cos <= -1.0;
    }
    (0..n.min(len - 2)).all(|k| {
        let d1 = history[len - 1 - k] - history[len - 2 - k];
        let d0 = history[len - 2 - k] - history[len - 3 - k];
        let norms = d0.norm() * d1.norm();
        if norms <= 1e-12 {
            return min_cos <= -1.0;
        }
        d0.dot(&d1) / norms >= min_cos
    })
}

/// The averaging window that best predicts the held-out end of the history.
fn self_validated_window(history: &[Vec2], cfg: &HistoryConfig) -> usize {
    let holdout = cfg.adaptive_holdout.max(1);
    if history.len() < holdout + 2 {
        return cfg.preferred_window;
    }
    let (train, test) = history.split_at(history.len() - holdout);
    let last = train[train.len() - 1];
    let mut best = (f64::INFINITY, cfg.preferred_window);
    for window in 1..=cfg.preferred_window.max(1) {
        let v = weighted_velocity(train, 1.0, window, cfg.preferred_decay);
        let err: f64 = test.iter().enumerate().map(|(k, p)| (last + v * (k + 1) as f64 - p).norm()).sum();
        // Ties go to the shorter window (strict <): the latest motion wins.
        if err < best.0 - 1e-12 {
            best = (err, window);
        }
    }
    best.1
}

/// Weighted mean speed of the last `window` displacements (weights as in
/// [`weighted_velocity`]).
fn weighted_speed(history: &[Vec2], dt: f64, window: usize, decay: f64) -> f64 {
    let n = history.len();
    if n < 2 || window == 0 {
        return 0.0;
    }
    let (mut sum, mut weights, mut w) = (0.0, 0.0, 1.0);
    for k in 0..window.min(n - 1) {
        sum += w * (history[n - 1 - k] - history[n - 2 - k]).norm();
        weights += w;
        w *= decay;
    }
    sum / (weights * dt)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plain ORCA-like settings, independent of the defaults tuned on ETH/UCY.
    fn cfg() -> FrvoConfig {
        FrvoConfig {
            neighbor_range_m: 5.0,
            max_neighbors: 10,
            time_horizon_s: 2.0,
            max_speed_mps: 3.0,
            front_half_angle_rad: std::f64::consts::FRAC_PI_2,
            personal_space_m: 0.0,
            accepted_closeness: 0.0,
            min_facing_speed_mps: 0.2,
            relaxation_time_s: 0.0,
        }
    }

    fn plain_history(window: usize, decay: f64) -> HistoryConfig {
        HistoryConfig {
            preferred_window: window,
            preferred_decay: decay,
            velocity_window: 1,
            keep_speed: false,
            adaptive: false,
            adaptive_holdout: 3,
            speed_prior_mps: 1.3,
            speed_prior_weight: 0.0,
            speed_prior_min_mps: 1.3,
            slow_follow_mps: 0.0,
            slow_follow_min_cos: -1.0,
            stand_speed_mps: 0.0,
            smooth_track_roughness: 0.0,
            velocity_fit_positions: 2,
            preferred_fit_positions: 0,
        }
    }

    #[test]
    fn lone_walker_keeps_preferred_velocity() {
        let p = Pedestrian::new(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.2, 0.3));
        let v = new_velocity(0, &[p], &cfg(), 0.1);
        assert!((v - Vec2::new(1.2, 0.3)).norm() < 1e-12);
        let traj = predict(&[p], &cfg(), 0.4, 3, 4);
        // No neighbours: straight line at the preferred velocity.
        for (k, pos) in traj[0].iter().enumerate() {
            let t = 0.4 * (k + 1) as f64;
            assert!((pos - Vec2::new(1.2 * t, 0.3 * t)).norm() < 1e-9, "{k}: {pos}");
        }
    }

    #[test]
    fn ellipse_radius_across_and_along() {
        let p = Pedestrian::new(Vec2::zeros(), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0));
        let f = p.facing(0.1);
        assert!((p.radius_towards(Vec2::new(1.0, 0.0), f) - 0.14).abs() < 1e-12);
        assert!((p.radius_towards(Vec2::new(0.0, 1.0), f) - 0.225).abs() < 1e-12);
        assert!((p.radius_towards(Vec2::new(0.0, 1.0), None) - 0.225).abs() < 1e-12);
    }

    /// Two people walking head-on: without avoidance they would collide; with
    /// F-RVO they pass each other and never overlap.
    #[test]
    fn head_on_pair_passes_without_overlap() {
        let a = Pedestrian::new(Vec2::new(-4.0, 0.05), Vec2::new(1.3, 0.0), Vec2::new(1.3, 0.0));
        let b = Pedestrian::new(Vec2::new(4.0, -0.05), Vec2::new(-1.3, 0.0), Vec2::new(-1.3, 0.0));
        let config = cfg();
        let mut state = vec![a, b];
        let mut min_clearance = f64::INFINITY;
        for _ in 0..80 {
            state = step(&state, &config, 0.1);
            // Clearance between the two body ellipses along the line of centres.
            let rel = state[1].position - state[0].position;
            let u = rel.normalize();
            let r = state[0].radius_towards(u, state[0].facing(0.2))
                + state[1].radius_towards(-u, state[1].facing(0.2));
            min_clearance = min_clearance.min(rel.norm() - r);
        }
        // Never overlapping, up to the step error of a 0.1 s step (a few cm).
        assert!(min_clearance > -0.03, "closest clearance {min_clearance}");
        // Both got past each other and kept going their way.
        assert!(state[0].position.x > 3.0 && state[1].position.x < -3.0, "{:?}", state);
        assert!(state[0].velocity.x > 1.0 && state[1].velocity.x < -1.0);
    }

    /// Someone behind me is not in my frontal half-plane: I do not react to them.
    #[test]
    fn ignores_neighbour_behind() {
        let me = Pedestrian::new(Vec2::zeros(), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0));
        let behind = Pedestrian::new(Vec2::new(-0.6, 0.0), Vec2::new(1.5, 0.0), Vec2::new(1.5, 0.0));
        let v = new_velocity(0, &[me, behind], &cfg(), 0.1);
        assert!((v - Vec2::new(1.0, 0.0)).norm() < 1e-12, "{v}");
        // The one behind sees me and slows or swerves (it would hit me within the horizon).
        let w = new_velocity(1, &[me, behind], &cfg(), 0.1);
        assert!((w - Vec2::new(1.5, 0.0)).norm() > 0.05, "{w}");
    }

    /// The ORCA line of a converging pair forbids the current relative velocity
    /// and is exactly reciprocal: the two half-planes mirror each other.
    #[test]
    fn orca_lines_are_reciprocal() {
        let a = Pedestrian::new(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0));
        let b = Pedestrian::new(Vec2::new(2.0, 0.2), Vec2::new(-1.0, 0.0), Vec2::new(-1.0, 0.0));
        let la = orca_line(&a, &b, 0.5, 0.5, 2.0, 0.1);
        let lb = orca_line(&b, &a, 0.5, 0.5, 2.0, 0.1);
        assert!(la.violation(a.velocity) > 0.0, "current velocity must be forbidden");
        assert!(lb.violation(b.velocity) > 0.0);
        // u_b = -u_a, hence the points sit symmetrically about the velocities.
        let ua = la.point - a.velocity;
        let ub = lb.point - b.velocity;
        assert!((ua + ub).norm() < 1e-12, "{ua} {ub}");
        assert!((la.direction + lb.direction).norm() < 1e-12);
    }

    #[test]
    fn history_estimates() {
        // Constant 1 m/s along x, sampled every 0.4 s.
        let h: Vec<Vec2> = (0..8).map(|k| Vec2::new(0.4 * k as f64, 2.0)).collect();
        let (v, p) = estimate_from_history(&h, 0.4, &plain_history(4, 0.7));
        assert!((v - Vec2::new(1.0, 0.0)).norm() < 1e-12);
        assert!((p - Vec2::new(1.0, 0.0)).norm() < 1e-12);
        // Weighted mean with decay 0.5 over the last two displacements (1 and 3 m/s):
        // (1 * 3 + 0.5 * 1) / 1.5 = 7/3.
        let h = vec![Vec2::zeros(), Vec2::new(1.0, 0.0), Vec2::new(4.0, 0.0)];
        let c = plain_history(2, 0.5);
        let (v, p) = estimate_from_history(&h, 1.0, &c);
        assert_eq!(v, Vec2::new(3.0, 0.0));
        assert!((p.x - 7.0 / 3.0).abs() < 1e-12);
        // Speed prior: halfway from 7/3 towards 1.3 m/s, direction kept.
        let c = HistoryConfig { speed_prior_weight: 0.5, ..plain_history(2, 0.5) };
        let (_, p) = estimate_from_history(&h, 1.0, &c);
        assert!((p.x - 0.5 * (7.0 / 3.0 + 1.3)).abs() < 1e-12 && p.y == 0.0, "{p}");
        // Below the stand-still speed the preferred velocity is zero.
        let slow: Vec<Vec2> = (0..8).map(|k| Vec2::new(0.02 * k as f64, 0.0)).collect();
        let c = HistoryConfig { stand_speed_mps: 0.2, ..plain_history(4, 0.7) };
        assert_eq!(estimate_from_history(&slow, 0.4, &c).1, Vec2::zeros());
        // A single observation has no velocity.
        let (v, p) = estimate_from_history(&h[..1], 1.0, &c);
        assert_eq!((v, p), (Vec2::zeros(), Vec2::zeros()));
    }

    #[test]
    fn slow_consistent_walkers_keep_their_velocity_jitter_stands() {
        let c = HistoryConfig {
            stand_speed_mps: 0.2,
            slow_follow_mps: 0.5,
            slow_follow_min_cos: 0.5,
            ..plain_history(4, 1.0)
        };
        // Was walking at 1 m/s, now slowing to 0.25 m/s in a straight line: keep 0.25 m/s.
        let mut slowing: Vec<Vec2> = (0..5).map(|k| Vec2::new(0.4 * k as f64, 0.0)).collect();
        for k in 1..=3 {
            slowing.push(Vec2::new(1.6 + 0.1 * k as f64, 0.0));
        }
        let (v, p) = estimate_from_history(&slowing, 0.4, &c);
        assert!((v - Vec2::new(0.25, 0.0)).norm() < 1e-12);
        assert_eq!(p, v);
        // Standing with zig-zag jitter (0.1 m/s steps back and forth): stands still.
        let jitter: Vec<Vec2> = (0..8).map(|k| Vec2::new(if k % 2 == 0 { 0.0 } else { 0.04 }, 0.0)).collect();
        let (_, p) = estimate_from_history(&jitter, 0.4, &c);
        assert_eq!(p, Vec2::zeros());
        assert!(!direction_consistent(&jitter, 3, 0.8));
        assert!(direction_consistent(&slowing, 3, 0.8));
    }

    #[test]
    fn least_squares_velocity_on_known_tracks() {
        // Exact straight walk (0.5, -0.25) m/s sampled every 0.4 s: every fit length
        // recovers it, the two-point fit is the finite difference.
        let walk: Vec<Vec2> = (0..8).map(|k| Vec2::new(1.0 + 0.2 * k as f64, 3.0 - 0.1 * k as f64)).collect();
        for m in 2..=8 {
            let v = least_squares_velocity(&walk, 0.4, m);
            assert!((v - Vec2::new(0.5, -0.25)).norm() < 1e-12, "{m}: {v}");
        }
        // Zig-zag noise +-0.05 m across a 1 m/s walk along x over 4 points
        // (y = +e, -e, +e, -e): slope in y = sum t y / sum t^2 with t = -1.5..1.5
        // = -2 e / 5 = -0.4 e per frame; the last difference is -2 e.
        let e = 0.05;
        let zig: Vec<Vec2> =
            (0..4).map(|k| Vec2::new(0.4 * k as f64, if k % 2 == 0 { e } else { -e })).collect();
        let v = least_squares_velocity(&zig, 0.4, 4);
        assert!((v - Vec2::new(1.0, -0.4 * e / 0.4)).norm() < 1e-12, "{v}");
        let d = least_squares_velocity(&zig, 0.4, 2);
        assert!((d - Vec2::new(1.0, -2.0 * e / 0.4)).norm() < 1e-12, "{d}");
        // Too few points: no velocity.
        assert_eq!(least_squares_velocity(&zig[..1], 0.4, 4), Vec2::zeros());
    }

    #[test]
    fn roughness_values() {
        // Straight constant walk: no second differences at all.
        let walk: Vec<Vec2> = (0..8).map(|k| Vec2::new(0.4 * k as f64, 0.0)).collect();
        assert!(roughness(&walk).unwrap() < 1e-12);
        // A circle arc turning 0.1 rad per frame: |d2| / |d1| = 2 sin(0.05) ~ 0.1.
        let arc: Vec<Vec2> = (0..8).map(|k| 4.0 * Vec2::new((0.1 * k as f64).cos(), (0.1 * k as f64).sin())).collect();
        let r = roughness(&arc).unwrap();
        assert!((r - 2.0 * 0.05f64.sin()).abs() < 1e-12, "{r}");
        // Walk with +-2 cm zig-zag across it (0.4 m per frame): every second
        // difference is 8 cm across; displacements are sqrt(0.4^2 + 0.04^2).
        let zig: Vec<Vec2> =
            (0..8).map(|k| Vec2::new(0.4 * k as f64, if k % 2 == 0 { 0.02 } else { -0.02 })).collect();
        let r = roughness(&zig).unwrap();
        assert!((r - 0.08 / (0.4f64.powi(2) + 0.04f64.powi(2)).sqrt()).abs() < 1e-12, "{r}");
        assert_eq!(roughness(&zig[..2]), None);
    }

    #[test]
    fn smooth_tracks_keep_their_latest_velocity_rough_ones_are_averaged() {
        let c = HistoryConfig { smooth_track_roughness: 0.15, ..plain_history(4, 1.0) };
        // Smooth acceleration from 1.0 to 1.35 m/s (0.05 m/s per frame): roughness
        // 0.02 / ~0.47 ~ 0.04 -> preferred = the latest displacement, 1.35 m/s.
        let mut x = 0.0;
        let mut accel = vec![Vec2::zeros()];
        for k in 0..7 {
            x += 0.4 * (1.05 + 0.05 * k as f64);
            accel.push(Vec2::new(x, 0.0));
        }
        assert!(roughness(&accel).unwrap() < 0.15);
        let (v, p) = estimate_from_history(&accel, 0.4, &c);
        assert!((v - Vec2::new(1.35, 0.0)).norm() < 1e-12, "{v}");
        assert_eq!(p, v);
        // Without the gate the 4-step mean (1.275 m/s) lags behind.
        let (_, p) = estimate_from_history(&accel, 0.4, &plain_history(4, 1.0));
        assert!((p - Vec2::new(1.275, 0.0)).norm() < 1e-12, "{p}");
        // A zig-zag (roughness ~0.2) is averaged: the 4-step mean cancels it.
        let zig: Vec<Vec2> =
            (0..8).map(|k| Vec2::new(0.4 * k as f64, if k % 2 == 0 { 0.02 } else { -0.02 })).collect();
        let (v, p) = estimate_from_history(&zig, 0.4, &c);
        assert!((p - Vec2::new(1.0, 0.0)).norm() < 1e-12, "{p}");
        assert!((v - Vec2::new(1.0, -0.1)).norm() < 1e-12, "{v}");
        // ... and with a 4-point least-squares fit its current velocity is smoothed too.
        let c4 = HistoryConfig { velocity_fit_positions: 4, ..c.clone() };
        let (v, _) = estimate_from_history(&zig, 0.4, &c4);
        assert!((v - Vec2::new(1.0, -0.4 * 0.02 / 0.4)).norm() < 1e-12, "{v}");
    }

    /// Two friends walking side by side, 0.6 m apart (closer than their bodies
    /// plus the personal space would allow strangers), neither converging nor
    /// diverging: F-RVO must not push them apart or slow them down.
    #[test]
    fn side_by_side_group_walkers_keep_their_spacing() {
        let config = FrvoConfig::default();
        let a = Pedestrian::new(Vec2::new(0.0, 0.0), Vec2::new(1.2, 0.0), Vec2::new(1.2, 0.0));
        let b = Pedestrian::new(Vec2::new(0.0, 0.6), Vec2::new(1.2, 0.0), Vec2::new(1.2, 0.0));
        let traj = predict(&[a, b], &config, 0.4, 12, 4);
        for (k, (pa, pb)) in traj[0].iter().zip(&traj[1]).enumerate() {
            let gap = pb - pa;
            assert!((gap - Vec2::new(0.0, 0.6)).norm() < 1e-9, "step {k}: gap {gap}");
            let t = 0.4 * (k + 1) as f64;
            assert!((pa - Vec2::new(1.2 * t, 0.0)).norm() < 1e-9, "step {k}: {pa}");
        }
        // Also the plain settings (no accepted closeness): their velocities are
        // parallel, so the relative velocity is zero and outside every obstacle.
        let traj = predict(&[a, b], &cfg(), 0.4, 12, 4);
        assert!((traj[1][11] - traj[0][11] - Vec2::new(0.0, 0.6)).norm() < 1e-9);
    }

    #[test]
    fn adaptive_window_smooths_jitter_and_follows_turns() {
        let c = HistoryConfig { adaptive: true, ..plain_history(4, 1.0) };
        // Zig-zag jitter around a straight 1 m/s walk: an even window (which
        // cancels the zig-zag) wins, and the estimate is the true walk.
        let jitter: Vec<Vec2> =
            (0..8).map(|k| Vec2::new(0.4 * k as f64, if k % 2 == 0 { 0.1 } else { -0.1 })).collect();
        assert_eq!(self_validated_window(&jitter, &c) % 2, 0);
        let (_, p) = estimate_from_history(&jitter, 0.4, &c);
        assert!((p - Vec2::new(1.0, 0.0)).norm() < 1e-12, "{p}");
        // A clean turn: the latest motion predicts best.
        let mut turn: Vec<Vec2> = (0..5).map(|k| Vec2::new(0.4 * k as f64, 0.0)).collect();
        for k in 1..=3 {
            turn.push(Vec2::new(1.6, 0.4 * k as f64));
        }
        assert_eq!(self_validated_window(&turn, &c), 1);
    }
}
