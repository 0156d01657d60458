//! Plane vectors as `[f64; 2]` and the few operations the world needs.

pub type V2 = [f64; 2];

#[inline]
pub fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline]
pub fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}
#[inline]
pub fn scale(a: V2, s: f64) -> V2 {
    [a[0] * s, a[1] * s]
}
#[inline]
pub fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
/// The 2-D cross product (z of a x b).
#[inline]
pub fn det(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
#[inline]
pub fn norm(a: V2) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn normalize(a: V2) -> V2 {
    let n = norm(a);
    if n > 1e-12 { scale(a, 1.0 / n) } else { [0.0, 0.0] }
}

/// Angle wrapped to [-pi, pi).
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The smallest distance between two points moving linearly from `a0`/`b0`
/// with displacements `da`/`db` over one step: collisions between steps
/// are not missed.
pub fn closest_approach(a0: V2, da: V2, b0: V2, db: V2) -> f64 {
    let p = sub(a0, b0);
    let v = sub(da, db);
    let vv = dot(v, v);
    let t = if vv > 1e-12 { (-dot(p, v) / vv).clamp(0.0, 1.0) } else { 0.0 };
    norm(add(p, scale(v, t)))
}

/// Distance from point `p` to segment `a`-`b`.
pub fn point_segment_distance(p: V2, a: V2, b: V2) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 1e-12 { (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    norm(sub(p, add(a, scale(ab, t))))
}

/// Distance along the ray `origin + t * dir` (unit `dir`) to a disc, if hit.
pub fn ray_disc(origin: V2, dir: V2, centre: V2, radius: f64) -> Option<f64> {
    let oc = sub(origin, centre);
    let b = dot(oc, dir);
    let c = dot(oc, oc) - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t0 = -b - s;
    if t0 >= 0.0 {
        return Some(t0);
    }
    // Inside the disc: the sensor sees it at zero range.
    if -b + s >= 0.0 { Some(0.0) } else { None }
}

/// Distance along the ray `origin + t * dir` to the segment `a`-`b`, if hit.
pub fn ray_segment(origin: V2, dir: V2, a: V2, b: V2) -> Option<f64> {
    let e = sub(b, a);
    let denom = det(dir, e);
    if denom.abs() < 1e-12 {
        return None;
    }
    let ao = sub(a, origin);
    let t = det(ao, e) / denom;
    let u = det(ao, dir) / denom;
    (t >= 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_disc_at_its_near_edge() {
        let t = ray_disc([0.0, 0.0], [1.0, 0.0], [3.0, 0.0], 0.5).unwrap();
        assert!((t - 2.5).abs() < 1e-12);
        assert!(ray_disc([0.0, 0.0], [0.0, 1.0], [3.0, 0.0], 0.5).is_none());
        assert!(ray_disc([0.0, 0.0], [-1.0, 0.0], [3.0, 0.0], 0.5).is_none());
    }

    #[test]
    fn ray_hits_segment_where_lines_cross() {
        let t = ray_segment([0.0, 0.0], [1.0, 0.0], [2.0, -1.0], [2.0, 1.0]).unwrap();
        assert!((t - 2.0).abs() < 1e-12);
        assert!(ray_segment([0.0, 0.0], [1.0, 0.0], [2.0, 0.5], [2.0, 1.0]).is_none());
    }

    #[test]
    fn closest_approach_sees_a_crossing_between_steps() {
        // Two points swap places within one step: they met in the middle.
        let d = closest_approach([0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [-2.0, 0.0]);
        assert!(d < 1e-12);
        assert!((point_segment_distance([1.0, 1.0], [0.0, 0.0], [2.0, 0.0]) - 1.0).abs() < 1e-12);
    }
}
