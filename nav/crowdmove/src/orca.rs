//! ORCA (van den Berg et al., "Reciprocal n-body collision avoidance"):
//! the half-plane construction and the three linear programs of RVO2,
//! for disc agents. Static obstacles are discs with zero velocity that
//! take no share of the avoidance (`responsibility` 1 on the moving side).

use crate::geometry::{det, dot, norm, normalize, scale, sub, add, V2};

const EPS: f64 = 1e-5;

/// RVO2's agent parameters (CrowdNav's defaults for its humans).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrcaParams {
    pub neighbor_dist_m: f64,
    pub max_neighbors: usize,
    pub time_horizon_s: f64,
    /// Extra radius added to the agent's own for the avoidance only, metres.
    pub safety_m: f64,
}

impl Default for OrcaParams {
    fn default() -> Self {
        Self { neighbor_dist_m: 10.0, max_neighbors: 10, time_horizon_s: 5.0, safety_m: 0.01 }
    }
}

/// What one agent sees of another for ORCA.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbor {
    pub pos: V2,
    pub vel: V2,
    pub radius: f64,
    /// This agent's share of the avoidance: 0.5 when the other avoids too,
    /// 1.0 when it does not (a static obstacle, a human blind to the robot).
    pub responsibility: f64,
}

#[derive(Clone, Copy, Debug)]
struct Line {
    point: V2,
    direction: V2,
}

/// The ORCA velocity of an agent at `pos` moving with `vel`, preferring
/// `pref_vel`, with speed at most `max_speed`, one step of `dt` seconds.
pub fn orca_velocity(pos: V2, vel: V2, radius: f64, pref_vel: V2, max_speed: f64, neighbors: &[Neighbor], params: &OrcaParams, dt: f64) -> V2 {
    let mut near: Vec<(f64, &Neighbor)> = neighbors
        .iter()
        .map(|n| (norm(sub(n.pos, pos)) - n.radius, n))
        .filter(|(d, _)| *d < params.neighbor_dist_m)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.truncate(params.max_neighbors);
    let lines: Vec<Line> = near.iter().map(|(_, n)| orca_line(pos, vel, radius + params.safety_m, n, params.time_horizon_s, dt)).collect();
    let mut result = [0.0, 0.0];
    let fail = linear_program2(&lines, max_speed, pref_vel, false, &mut result);
    if fail < lines.len() {
        linear_program3(&lines, fail, max_speed, &mut result);
    }
    result
}

fn orca_line(pos: V2, vel: V2, radius: f64, other: &Neighbor, time_horizon: f64, dt: f64) -> Line {
    let rel_pos = sub(other.pos, pos);
    let rel_vel = sub(vel, other.vel);
    let dist_sq = dot(rel_pos, rel_pos);
    let r = radius + other.radius;
    let r_sq = r * r;
    let inv_th = 1.0 / time_horizon;
    let (direction, u);
    if dist_sq > r_sq {
        let w = sub(rel_vel, scale(rel_pos, inv_th));
        let w_len_sq = dot(w, w);
        let dot1 = dot(w, rel_pos);
        if dot1 < 0.0 && dot1 * dot1 > r_sq * w_len_sq {
            // Project on the cut-off circle.
            let w_len = w_len_sq.sqrt();
            let unit_w = scale(w, 1.0 / w_len);
            direction = [unit_w[1], -unit_w[0]];
            u = scale(unit_w, r * inv_th - w_len);
        } else {
            // Project on the legs.
            let leg = (dist_sq - r_sq).sqrt();
            direction = if det(rel_pos, w) > 0.0 {
                scale([rel_pos[0] * leg - rel_pos[1] * r, rel_pos[0] * r + rel_pos[1] * leg], 1.0 / dist_sq)
            } else {
                scale([rel_pos[0] * leg + rel_pos[1] * r, -rel_pos[0] * r + rel_pos[1] * leg], -1.0 / dist_sq)
            };
            u = sub(scale(direction, dot(rel_vel, direction)), rel_vel);
        }
    } else {
        // Already overlapping: leave within one step.
        let inv_dt = 1.0 / dt;
        let w = sub(rel_vel, scale(rel_pos, inv_dt));
        let w_len = norm(w).max(1e-12);
        let unit_w = scale(w, 1.0 / w_len);
        direction = [unit_w[1], -unit_w[0]];
        u = scale(unit_w, r * inv_dt - w_len);
    }
    Line { point: add(vel, scale(u, other.responsibility)), direction }
}

fn linear_program1(lines: &[Line], line_no: usize, radius: f64, opt: V2, direction_opt: bool, result: &mut V2) -> bool {
    let l = lines[line_no];
    let dot_p = dot(l.point, l.direction);
    let discriminant = dot_p * dot_p + radius * radius - dot(l.point, l.point);
    if discriminant < 0.0 {
        return false;
    }
    let s = discriminant.sqrt();
    let (mut t_left, mut t_right) = (-dot_p - s, -dot_p + s);
    for other in &lines[..line_no] {
        let denominator = det(l.direction, other.direction);
        let numerator = det(other.direction, sub(l.point, other.point));
        if denominator.abs() <= EPS {
            if numerator < 0.0 {
                return false;
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return false;
        }
    }
    let t = if direction_opt {
        if dot(opt, l.direction) > 0.0 { t_right } else { t_left }
    } else {
        dot(l.direction, sub(opt, l.point)).clamp(t_left, t_right)
    };
    *result = add(l.point, scale(l.direction, t));
    true
}

fn linear_program2(lines: &[Line], radius: f64, opt: V2, direction_opt: bool, result: &mut V2) -> usize {
    *result = if direction_opt {
        scale(opt, radius)
    } else if dot(opt, opt) > radius * radius {
        scale(normalize(opt), radius)
    } else {
        opt
    };
    for i in 0..lines.len() {
        if det(lines[i].direction, sub(lines[i].point, *result)) > 0.0 {
            let saved = *result;
            if !linear_program1(lines, i, radius, opt, direction_opt, result) {
                *result = saved;
                return i;
            }
        }
    }
    lines.len()
}

fn linear_program3(lines: &[Line], begin: usize, radius: f64, result: &mut V2) {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        if det(lines[i].direction, sub(lines[i].point, *result)) <= distance {
            continue;
        }
        let mut proj = Vec::with_capacity(i);
        for j in 0..i {
            let determinant = det(lines[i].direction, lines[j].direction);
            let point = if determinant.abs() <= EPS {
                if dot(lines[i].direction, lines[j].direction) > 0.0 {
                    continue;
                }
                scale(add(lines[i].point, lines[j].point), 0.5)
            } else {
                add(lines[i].point, scale(lines[i].direction, det(lines[j].direction, sub(lines[i].point, lines[j].point)) / determinant))
            };
            proj.push(Line { point, direction: normalize(sub(lines[j].direction, lines[i].direction)) });
        }
        let saved = *result;
        if linear_program2(&proj, radius, [-lines[i].direction[1], lines[i].direction[0]], true, result) < proj.len() {
            *result = saved;
        }
        distance = det(lines[i].direction, sub(lines[i].point, *result));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> OrcaParams {
        OrcaParams { safety_m: 0.0, ..Default::default() }
    }

    #[test]
    fn free_agent_takes_its_preferred_velocity() {
        let v = orca_velocity([0.0, 0.0], [0.0, 0.0], 0.3, [0.7, 0.2], 1.0, &[], &p(), 0.1);
        assert!((v[0] - 0.7).abs() < 1e-12 && (v[1] - 0.2).abs() < 1e-12);
        // Speed is capped at max_speed.
        let v = orca_velocity([0.0, 0.0], [0.0, 0.0], 0.3, [3.0, 4.0], 1.0, &[], &p(), 0.1);
        assert!((norm(v) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn head_on_pair_chooses_velocities_outside_the_velocity_obstacle() {
        // Two agents 4 m apart walking at each other at 1 m/s: the new
        // relative velocity must not lead to contact within the horizon.
        let a = Neighbor { pos: [4.0, 0.01], vel: [-1.0, 0.0], radius: 0.3, responsibility: 0.5 };
        let va = orca_velocity([0.0, 0.0], [1.0, 0.0], 0.3, [1.0, 0.0], 1.0, &[a], &p(), 0.1);
        let b = Neighbor { pos: [0.0, 0.0], vel: [1.0, 0.0], radius: 0.3, responsibility: 0.5 };
        let vb = orca_velocity([4.0, 0.01], [-1.0, 0.0], 0.3, [-1.0, 0.0], 1.0, &[b], &p(), 0.1);
        // Brute force: the closest approach over 5 s with these velocities.
        let rel_v = sub(va, vb);
        let min_d = (0..=500).map(|k| norm(add(sub([0.0, 0.0], [4.0, 0.01]), scale(rel_v, k as f64 * 0.01)))).fold(f64::INFINITY, f64::min);
        assert!(min_d >= 0.6 - 1e-3, "closest approach {min_d}");
        assert!(va[1] * vb[1] < 0.0, "they pass on opposite sides: {va:?} {vb:?}");
    }

    #[test]
    fn full_responsibility_avoids_a_blind_walker_alone() {
        let other = Neighbor { pos: [3.0, 0.05], vel: [-1.0, 0.0], radius: 0.3, responsibility: 1.0 };
        let v = orca_velocity([0.0, 0.0], [1.0, 0.0], 0.3, [1.0, 0.0], 1.0, &[other], &p(), 0.1);
        let rel_v = sub(v, other.vel);
        let min_d = (0..=500).map(|k| norm(add([-3.0, -0.05], scale(rel_v, k as f64 * 0.01)))).fold(f64::INFINITY, f64::min);
        assert!(min_d >= 0.6 - 1e-3, "closest approach {min_d}");
    }
}
