//! The small 2D linear program of RVO2 / ORCA (van den Berg et al., "Reciprocal
//! n-body collision avoidance", 2011), written from the paper's algorithm.
//!
//! Each constraint is a directed [`Line`]; the admissible half-plane lies to the
//! *left* of its direction. The velocity must also lie inside the disc of radius
//! `max_speed`. [`solve`] returns the admissible velocity nearest the preferred
//! one; when the constraints have no common point it falls back to the velocity
//! that minimises the largest violation (the 3D program of the paper), because a
//! pedestrian in a crowd still moves, it does not freeze.
//!
//! The solver is incremental (Seidel-style): constraints are added one by one and
//! only when the current optimum violates a new constraint is the optimum moved
//! onto that constraint's line, solving a 1D program there.

use crate::geometry::det;
use crate::Vec2;

/// Numerical tolerance for parallel lines, in the units of the direction vectors.
const EPSILON: f64 = 1e-9;

/// A constraint line: admissible velocities `v` satisfy `det(direction, v - point) >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    pub point: Vec2,
    /// Unit direction.
    pub direction: Vec2,
}

impl Line {
    /// How far `v` lies on the wrong (right) side of the line; negative when admissible.
    pub fn violation(&self, v: Vec2) -> f64 {
        det(self.direction, self.point - v)
    }
}

/// Which objective the 1D and 2D programs optimise.
#[derive(Clone, Copy)]
enum Objective {
    /// Nearest point to the given velocity.
    Closest(Vec2),
    /// Furthest along the given unit direction (used by the 3D fallback).
    Direction(Vec2),
}

/// Optimum on line `lines[line_no]`, subject to lines `0..line_no` and the disc.
/// `None` when that part of the line is empty.
fn program_1d(lines: &[Line], line_no: usize, radius: f64, objective: Objective) -> Option<Vec2> {
    let line = lines[line_no];
    let dot = line.point.dot(&line.direction);
    let discriminant = dot * dot + radius * radius - line.point.norm_squared();
    if discriminant < 0.0 {
        // The speed disc does not reach this line at all.
        return None;
    }
    let sqrt_d = discriminant.sqrt();
    let mut t_left = -dot - sqrt_d;
    let mut t_right = -dot + sqrt_d;

    for other in &lines[..line_no] {
        let denominator = det(line.direction, other.direction);
        let numerator = det(other.direction, line.point - other.point);
        if denominator.abs() <= EPSILON {
            // Parallel: either this whole line is admissible for `other`, or none of it.
            if numerator < 0.0 {
                return None;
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
            return None;
        }
    }

    let t = match objective {
        Objective::Direction(d) => {
            if d.dot(&line.direction) > 0.0 {
                t_right
            } else {
                t_left
            }
        }
        Objective::Closest(opt) => line.direction.dot(&(opt - line.point)).clamp(t_left, t_right),
    };
    Some(line.point + t * line.direction)
}

/// The 2D program. Returns the optimum and the index of the first line that could
/// not be satisfied (`lines.len()` when all were); on failure the returned point is
/// the optimum over the lines before that index.
fn program_2d(lines: &[Line], radius: f64, objective: Objective) -> (Vec2, usize) {
    let mut result = match objective {
        Objective::Direction(d) => d * radius,
        Objective::Closest(opt) => {
            if opt.norm_squared() > radius * radius {
                opt.normalize() * radius
            } else {
                opt
            }
        }
    };
    for i in 0..lines.len() {
        if lines[i].violation(result) > 0.0 {
            match program_1d(lines, i, radius, objective) {
                Some(r) => result = r,
                None => return (result, i),
            }
        }
    }
    (result, lines.len())
}

/// The 3D fallback: minimise the largest violation over lines `begin..`, starting
/// from `result`, keeping inside the disc. Lines `..n_hard` are never relaxed.
fn program_3d(lines: &[Line], n_hard: usize, begin: usize, radius: f64, mut result: Vec2) -> Vec2 {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        if lines[i].violation(result) <= distance {
            continue;
        }
        // Project every earlier soft line onto line i: the bisector of the two
        // lines is where both are violated equally.
        let mut projected: Vec<Line> = lines[..n_hard].to_vec();
        for j in n_hard..i {
            let determinant = det(lines[i].direction, lines[j].direction);
            let point = if determinant.abs() <= EPSILON {
                if lines[i].direction.dot(&lines[j].direction) > 0.0 {
                    // Same direction: line j adds nothing beyond line i.
                    continue;
                }
                0.5 * (lines[i].point + lines[j].point)
            } else {
                lines[i].point
                    + (det(lines[j].direction, lines[i].point - lines[j].point) / determinant)
                        * lines[i].direction
            };
            let diff = lines[j].direction - lines[i].direction;
            let norm = diff.norm();
            if norm <= EPSILON {
                continue;
            }
            projected.push(Line { point, direction: diff / norm });
        }
        let previous = result;
        let towards = Vec2::new(-lines[i].direction.y, lines[i].direction.x);
        let (r, failed) = program_2d(&projected, radius, Objective::Direction(towards));
        // Failure can only come from rounding (the previous result is admissible by
        // construction); keep the previous result then.
        result = if failed < projected.len() { previous } else { r };
        distance = lines[i].violation(result);
    }
    result
}

/// Admissible velocity nearest `preferred` under `lines` and `|v| <= max_speed`;
/// if the lines have no common admissible point, the velocity in the disc that
/// minimises the largest violation.
pub fn solve(lines: &[Line], max_speed: f64, preferred: Vec2) -> Vec2 {
    let (result, failed) = program_2d(lines, max_speed, Objective::Closest(preferred));
    if failed < lines.len() {
        program_3d(lines, 0, failed, max_speed, result)
    } else {
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn line_through(point: Vec2, direction: Vec2) -> Line {
        Line { point, direction: direction.normalize() }
    }

    /// Exact optimum by enumeration: the nearest admissible point to `opt` over a
    /// convex region bounded by lines and a circle is `opt` itself, a projection
    /// onto one boundary piece, or a vertex (line-line or line-circle).
    fn brute_force_closest(lines: &[Line], radius: f64, opt: Vec2) -> Option<Vec2> {
        let tol = 1e-7;
        let admissible = |v: Vec2| {
            v.norm() <= radius + tol && lines.iter().all(|l| l.violation(v) <= tol)
        };
        let mut candidates = vec![opt];
        if opt.norm() > 0.0 {
            candidates.push(opt.normalize() * radius);
        }
        for (i, a) in lines.iter().enumerate() {
            let t = a.direction.dot(&(opt - a.point));
            candidates.push(a.point + t * a.direction);
            // Line-circle intersections.
            let dot = a.point.dot(&a.direction);
            let disc = dot * dot + radius * radius - a.point.norm_squared();
            if disc >= 0.0 {
                candidates.push(a.point + (-dot - disc.sqrt()) * a.direction);
                candidates.push(a.point + (-dot + disc.sqrt()) * a.direction);
            }
            for b in &lines[i + 1..] {
                let d = det(a.direction, b.direction);
                if d.abs() > 1e-12 {
                    let t = det(b.direction, a.point - b.point) / d;
                    candidates.push(a.point + t * a.direction);
                }
            }
        }
        candidates
            .into_iter()
            .filter(|&v| admissible(v))
            .min_by(|a, b| (a - opt).norm().total_cmp(&(b - opt).norm()))
    }

    #[test]
    fn no_constraints_clips_to_speed_disc() {
        assert_eq!(solve(&[], 2.0, Vec2::new(1.0, 0.5)), Vec2::new(1.0, 0.5));
        let v = solve(&[], 1.0, Vec2::new(3.0, 4.0));
        assert!((v - Vec2::new(0.6, 0.8)).norm() < 1e-12);
    }

    #[test]
    fn single_line_projects_preferred_velocity() {
        // Admissible: y >= 1 (left of a line pointing +x through (0, 1)).
        let line = line_through(Vec2::new(0.0, 1.0), Vec2::new(1.0, 0.0));
        let v = solve(&[line], 5.0, Vec2::new(2.0, 0.0));
        assert!((v - Vec2::new(2.0, 1.0)).norm() < 1e-12, "{v}");
    }

    #[test]
    fn corner_of_two_lines() {
        // y >= 1 and x <= -1 (left of a line pointing +y through (-1, 0) is x <= -1).
        let a = line_through(Vec2::new(0.0, 1.0), Vec2::new(1.0, 0.0));
        let b = line_through(Vec2::new(-1.0, 0.0), Vec2::new(0.0, 1.0));
        let v = solve(&[a, b], 5.0, Vec2::new(0.0, 0.0));
        assert!((v - Vec2::new(-1.0, 1.0)).norm() < 1e-12, "{v}");
    }

    #[test]
    fn infeasible_parallel_strips_meet_in_the_middle() {
        // y >= 1 and y <= -1 cannot both hold: the least-violation velocity has y = 0.
        let a = line_through(Vec2::new(0.0, 1.0), Vec2::new(1.0, 0.0));
        let b = line_through(Vec2::new(0.0, -1.0), Vec2::new(-1.0, 0.0));
        let v = solve(&[a, b], 3.0, Vec2::new(0.0, 0.0));
        assert!(v.y.abs() < 1e-9, "{v}");
        assert!((a.violation(v) - 1.0).abs() < 1e-9);
    }

    fn vec2() -> impl Strategy<Value = Vec2> {
        (-3.0f64..3.0, -3.0f64..3.0).prop_map(|(x, y)| Vec2::new(x, y))
    }
    fn angle() -> impl Strategy<Value = f64> {
        0.0f64..std::f64::consts::TAU
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        /// Feasible programs: constraints built around a known admissible point.
        /// The solver must return an admissible velocity exactly as near the
        /// preferred one as the enumerated optimum.
        #[test]
        fn feasible_matches_brute_force(
            inside in (-1.0f64..1.0, -1.0f64..1.0),
            constraints in prop::collection::vec((angle(), 0.0f64..1.5), 0..7),
            opt in vec2(),
        ) {
            let radius = 2.0;
            let inside = Vec2::new(inside.0, inside.1);
            // Each line passes at distance `slack` from `inside`, with `inside` on its left.
            let lines: Vec<Line> = constraints.iter().map(|&(theta, slack)| {
                let d = Vec2::new(theta.cos(), theta.sin());
                let right = Vec2::new(d.y, -d.x);
                Line { point: inside + slack * right, direction: d }
            }).collect();
            let v = solve(&lines, radius, opt);
            prop_assert!(v.norm() <= radius + 1e-7);
            for l in &lines {
                prop_assert!(l.violation(v) <= 1e-7, "violation {}", l.violation(v));
            }
            let best = brute_force_closest(&lines, radius, opt).expect("inside is admissible");
            prop_assert!(((v - opt).norm() - (best - opt).norm()).abs() < 1e-6,
                "solver {} at {}, brute force {} at {}", v, (v - opt).norm(), best, (best - opt).norm());
        }

        /// Any program: the result never violates any line by more than the best
        /// point of a fine grid over the disc (minimax optimality, up to the grid).
        #[test]
        fn least_violation_not_worse_than_grid(
            constraints in prop::collection::vec((angle(), vec2()), 1..6),
            opt in vec2(),
        ) {
            let radius = 2.0;
            let lines: Vec<Line> = constraints.iter().map(|&(theta, p)| Line {
                point: p, direction: Vec2::new(theta.cos(), theta.sin()) }).collect();
            let worst = |v: Vec2| lines.iter().map(|l| l.violation(v)).fold(f64::NEG_INFINITY, f64::max);
            let v = solve(&lines, radius, opt);
            prop_assert!(v.norm() <= radius + 1e-7);
            let n = 80;
            let step = 2.0 * radius / n as f64;
            let mut grid_best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n {
                    let g = Vec2::new(-radius + i as f64 * step, -radius + j as f64 * step);
                    if g.norm() <= radius {
                        grid_best = grid_best.min(worst(g));
                    }
                }
            }
            if grid_best <= 0.0 {
                // Feasible: the result must be admissible.
                prop_assert!(worst(v) <= 1e-7, "worst {}", worst(v));
            } else {
                prop_assert!(worst(v) <= grid_best + 1e-7, "worst {} grid {}", worst(v), grid_best);
            }
        }
    }
}
