//! The robot's 2-D laser scan in the training world, in the policy's
//! layout: `beams` ranges, beam 0 at `angle_min_rad` from the heading,
//! counter-clockwise, clipped to the range and normalised as the paper
//! does (`range / range_max - 0.5`, so -0.5 is contact and 0.5 free).

use crate::geometry::{norm, ray_disc, ray_segment, sub, V2};
use crate::world::{Disc, Wall};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanConfig {
    pub beams: usize,
    pub range_max_m: f64,
    /// Angle of beam 0 from the heading, radians.
    pub angle_min_rad: f64,
    /// Angle covered by the beams, radians (the RS-16's scan is all round).
    pub fov_rad: f64,
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self { beams: 512, range_max_m: 4.0, angle_min_rad: -std::f64::consts::PI, fov_rad: std::f64::consts::TAU }
    }
}

impl ScanConfig {
    pub fn increment(&self) -> f64 {
        self.fov_rad / self.beams as f64
    }
}

/// Ranges in metres (clipped at `range_max_m`) from `pos` heading `yaw`.
pub fn raw_ranges(pos: V2, yaw: f64, discs: &[Disc], walls: &[Wall], cfg: &ScanConfig) -> Vec<f64> {
    let mut ranges = vec![cfg.range_max_m; cfg.beams];
    let inc = cfg.increment();
    let dir_of = |i: usize| {
        let a = yaw + cfg.angle_min_rad + (i as f64 + 0.5) * inc;
        [a.cos(), a.sin()]
    };
    // Only the beams within a disc's angular extent can hit it.
    for d in discs {
        let rel = sub(d.pos, pos);
        let dist = norm(rel);
        if dist - d.radius > cfg.range_max_m {
            continue;
        }
        let beams: Vec<usize> = if dist <= d.radius {
            (0..cfg.beams).collect()
        } else {
            let half = (d.radius / dist).asin() + inc;
            let centre = crate::geometry::wrap_angle(rel[1].atan2(rel[0]) - yaw - cfg.angle_min_rad).rem_euclid(std::f64::consts::TAU);
            let lo = ((centre - half) / inc).floor() as i64;
            let hi = ((centre + half) / inc).ceil() as i64;
            (lo..=hi).filter_map(|k| beam_index(k, cfg)).collect()
        };
        for i in beams {
            if let Some(t) = ray_disc(pos, dir_of(i), d.pos, d.radius) {
                ranges[i] = ranges[i].min(t);
            }
        }
    }
    for w in walls {
        if crate::geometry::point_segment_distance(pos, w.a, w.b) > cfg.range_max_m {
            continue;
        }
        for (i, r) in ranges.iter_mut().enumerate() {
            if let Some(t) = ray_segment(pos, dir_of(i), w.a, w.b) {
                *r = r.min(t);
            }
        }
    }
    ranges
}

/// A beam index `k` (possibly outside `[0, beams)`) wrapped for an
/// all-round scan or dropped for a partial one.
fn beam_index(k: i64, cfg: &ScanConfig) -> Option<usize> {
    let n = cfg.beams as i64;
    if (cfg.fov_rad - std::f64::consts::TAU).abs() < 1e-9 {
        Some(k.rem_euclid(n) as usize)
    } else {
        (0..n).contains(&k).then_some(k as usize)
    }
}

/// The normalised scan the policy reads.
pub fn laser_scan(pos: V2, yaw: f64, discs: &[Disc], walls: &[Wall], cfg: &ScanConfig) -> Vec<f32> {
    normalise(&raw_ranges(pos, yaw, discs, walls, cfg), cfg.range_max_m)
}

/// `range / range_max - 0.5` with ranges clipped to `[0, range_max]`;
/// NaN (no return) reads as free.
pub fn normalise(ranges_m: &[f64], range_max_m: f64) -> Vec<f32> {
    ranges_m.iter().map(|&r| (if r.is_nan() { range_max_m } else { r.clamp(0.0, range_max_m) } / range_max_m - 0.5) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: every beam against every object.
    fn brute(pos: V2, yaw: f64, discs: &[Disc], walls: &[Wall], cfg: &ScanConfig) -> Vec<f64> {
        (0..cfg.beams)
            .map(|i| {
                let a = yaw + cfg.angle_min_rad + (i as f64 + 0.5) * cfg.increment();
                let dir = [a.cos(), a.sin()];
                let d = discs.iter().filter_map(|d| ray_disc(pos, dir, d.pos, d.radius));
                let w = walls.iter().filter_map(|w| ray_segment(pos, dir, w.a, w.b));
                d.chain(w).fold(cfg.range_max_m, f64::min)
            })
            .collect()
    }

    #[test]
    fn culled_scan_equals_brute_force_ray_casting() {
        let discs = [
            Disc { pos: [2.0, 0.0], radius: 0.3 },
            Disc { pos: [-1.0, -0.05], radius: 0.3 },
            Disc { pos: [0.5, 3.2], radius: 0.5 },
            Disc { pos: [9.0, 0.0], radius: 0.3 },
        ];
        let walls = [Wall { a: [-3.0, 2.0], b: [3.0, 2.0] }];
        for cfg in [ScanConfig::default(), ScanConfig { beams: 90, fov_rad: std::f64::consts::PI, angle_min_rad: -std::f64::consts::FRAC_PI_2, ..Default::default() }] {
            for yaw in [0.0, 1.0, -2.9, 3.1] {
                assert_eq!(raw_ranges([0.1, 0.2], yaw, &discs, &walls, &cfg), brute([0.1, 0.2], yaw, &discs, &walls, &cfg));
            }
        }
    }

    #[test]
    fn a_disc_ahead_reads_at_its_distance_and_free_beams_read_half() {
        let cfg = ScanConfig::default();
        let s = laser_scan([0.0, 0.0], 0.0, &[Disc { pos: [2.0, 0.0], radius: 0.3 }], &[], &cfg);
        // The beam just left of straight ahead (beam 256 starts at 0 rad).
        let r = (s[256] as f64 + 0.5) * cfg.range_max_m;
        assert!((r - 1.7).abs() < 1e-3, "{r}");
        assert_eq!(s[0], 0.5);
    }
}
