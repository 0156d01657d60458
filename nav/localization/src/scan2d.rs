//! The 3D-to-2D scan, as the paper builds it for the planners and
//! CrowdMove: per bearing bin the closest return among the points between
//! a band's bottom (0.3 m above the ground, so kerbs and steps are not
//! walls) and the robot's height plus a margin (what the body can hit).

use serde::{Deserialize, Serialize};

/// The height band and bins of the 2D scan (robot frame: origin on the
/// ground below the body centre, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Scan2dConfig {
    /// Points at or below this height are ground, kerbs and steps.
    pub min_height_m: f32,
    /// The robot's height (the Laikago with the RS-16 on top).
    pub robot_height_m: f32,
    /// Clearance above the robot: points above height + margin are ignored.
    pub margin_m: f32,
    /// Horizontal ranges outside [min, max] are dropped (the body itself, far noise).
    pub range_min_m: f32,
    pub range_max_m: f32,
    /// Bins over the full circle (720: 0.5 degrees).
    pub beams: usize,
}

impl Default for Scan2dConfig {
    fn default() -> Self {
        Self { min_height_m: 0.3, robot_height_m: 0.85, margin_m: 0.15, range_min_m: 0.3, range_max_m: 30.0, beams: 720 }
    }
}

impl Scan2dConfig {
    /// Whether a robot-frame height lies in the band the scan keeps (the
    /// occupancy grid uses the same rule over the map's points).
    pub fn in_band(&self, z_m: f32) -> bool {
        z_m > self.min_height_m && z_m <= self.robot_height_m + self.margin_m
    }
}

/// A planar laser scan as ROS's `LaserScan`: beam `i` looks along
/// `angle_min_rad + (i + 0.5) * angle_increment_rad` from the robot's x
/// axis (counter-clockwise) and covers that bin; `inf` where no return.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan2d {
    pub angle_min_rad: f32,
    pub angle_increment_rad: f32,
    pub ranges_m: Vec<f32>,
    pub range_max_m: f32,
}

impl Scan2d {
    /// The centre bearing of beam `i` (radians).
    pub fn angle_of(&self, i: usize) -> f32 {
        self.angle_min_rad + (i as f32 + 0.5) * self.angle_increment_rad
    }

    /// The beam whose bin holds a bearing (radians, any wrap).
    pub fn beam_of(&self, angle_rad: f32) -> usize {
        let n = self.ranges_m.len().max(1);
        let a = (angle_rad - self.angle_min_rad).rem_euclid(std::f32::consts::TAU);
        ((a / self.angle_increment_rad) as usize).min(n - 1)
    }

    /// The returns as robot-frame (x, y) points (finite beams only).
    pub fn endpoints_robot(&self) -> Vec<[f32; 2]> {
        self.ranges_m
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite())
            .map(|(i, r)| {
                let a = self.angle_of(i);
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }
}

/// The 2D scan of robot-frame points (a LiDAR sweep moved by
/// `sheepdog_robot_io::types::robot_from_lidar()`): per bin the smallest
/// horizontal range among the points in the height band and range limits.
pub fn scan2d(points_robot: &[[f32; 3]], config: &Scan2dConfig) -> Scan2d {
    let beams = config.beams.max(1);
    let mut scan = Scan2d {
        angle_min_rad: -std::f32::consts::PI,
        angle_increment_rad: std::f32::consts::TAU / beams as f32,
        ranges_m: vec![f32::INFINITY; beams],
        range_max_m: config.range_max_m,
    };
    for p in points_robot.iter().filter(|p| p.iter().all(|v| v.is_finite()) && config.in_band(p[2])) {
        let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
        if r < config.range_min_m || r > config.range_max_m {
            continue;
        }
        let beam = scan.beam_of(p[1].atan2(p[0]));
        scan.ranges_m[beam] = scan.ranges_m[beam].min(r);
    }
    scan
}

/// The 2D scan of a LiDAR sweep (lidar frame), moved into the robot frame
/// by `robot_from_lidar` (`sheepdog_robot_io::types::robot_from_lidar()`).
pub fn scan2d_from_lidar(points_lidar: &[[f32; 3]], robot_from_lidar: &nalgebra::Isometry3<f64>, config: &Scan2dConfig) -> Scan2d {
    let robot: Vec<[f32; 3]> = points_lidar
        .iter()
        .map(|p| {
            let q = robot_from_lidar * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    scan2d(&robot, config)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a vertical surface sampled every 2 cm along y and z.
    fn wall(x: f32, y: std::ops::Range<f32>, z: std::ops::Range<f32>) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        let mut yy = y.start;
        while yy < y.end {
            let mut zz = z.start;
            while zz < z.end {
                pts.push([x, yy, zz]);
                zz += 0.02;
            }
            yy += 0.02;
        }
        pts
    }

    #[test]
    fn a_wall_ahead_gives_its_perpendicular_distance_over_cosine() {
        let scan = scan2d(&wall(4.0, -2.0..2.0, 0.0..2.0), &Scan2dConfig::default());
        assert_eq!(scan.ranges_m.len(), 720);
        assert!((scan.angle_increment_rad - 0.5f32.to_radians()).abs() < 1e-7);
        // Beam straight ahead: bin [0, 0.5) degrees holds y in [0, 4 tan 0.5deg).
        let ahead = scan.beam_of(0.0);
        assert_eq!(ahead, 360);
        assert!((scan.ranges_m[ahead] - 4.0).abs() < 1e-3, "{}", scan.ranges_m[ahead]);
        // A beam at 20 degrees: the closest point in the bin is at its
        // near edge, 4 / cos(20 deg), within a 2 cm sample step.
        let b = scan.beam_of(20.25f32.to_radians());
        let want = 4.0 / 20f32.to_radians().cos();
        assert!((scan.ranges_m[b] - want).abs() < 0.02, "{} vs {want}", scan.ranges_m[b]);
        // Behind the robot: nothing.
        assert!(scan.ranges_m[scan.beam_of(std::f32::consts::PI * 0.99)].is_infinite());
        // The wall spans atan(2/4) = 26.57 degrees either side: bins 306
        // ((-26.57 + 180) / 0.5 = 306.9) to 413 (413.1).
        let hits: Vec<usize> = (0..720).filter(|&i| scan.ranges_m[i].is_finite()).collect();
        assert_eq!(hits, (306..=413).collect::<Vec<_>>());
    }

    #[test]
    fn a_lidar_frame_sweep_is_lifted_by_the_mount_height() {
        let robot = wall(4.0, -2.0..2.0, 0.0..0.28);
        // Below the band in the robot frame; in the lidar frame 0.75 m lower.
        let lidar: Vec<[f32; 3]> = robot.iter().map(|p| [p[0], p[1], p[2] - 0.75]).collect();
        let mount = sheepdog_robot_io::types::robot_from_lidar();
        assert!(scan2d_from_lidar(&lidar, &mount, &Scan2dConfig::default()).ranges_m.iter().all(|r| r.is_infinite()));
        // Taken as robot-frame points they would be at -0.75..-0.47: also out of band.
        assert!(scan2d(&lidar, &Scan2dConfig::default()).ranges_m.iter().all(|r| r.is_infinite()));
        // A wall reaching 0.5 m is seen through the mount, at 4 m.
        let lidar: Vec<[f32; 3]> = wall(4.0, -2.0..2.0, 0.0..0.5).iter().map(|p| [p[0], p[1], p[2] - 0.75]).collect();
        let scan = scan2d_from_lidar(&lidar, &mount, &Scan2dConfig::default());
        assert!((scan.ranges_m[scan.beam_of(0.0)] - 4.0).abs() < 1e-3);
    }

    #[test]
    fn a_kerb_below_the_band_is_ignored_and_a_step_above_it_is_not() {
        let mut pts = wall(2.0, -1.0..1.0, 0.0..0.2);
        let scan = scan2d(&pts, &Scan2dConfig::default());
        assert!(scan.ranges_m.iter().all(|r| r.is_infinite()));
        // A 40 cm step is an obstacle.
        pts.extend(wall(3.0, -1.0..1.0, 0.0..0.4));
        let scan = scan2d(&pts, &Scan2dConfig::default());
        assert!((scan.ranges_m[scan.beam_of(0.0)] - 3.0).abs() < 1e-3);
        // An overhang above robot height + margin (a branch at 1.2 m) is ignored.
        let scan = scan2d(&wall(1.5, -1.0..1.0, 1.2..1.6), &Scan2dConfig::default());
        assert!(scan.ranges_m.iter().all(|r| r.is_infinite()));
    }

    #[test]
    fn a_pole_fills_the_bins_it_subtends_with_its_nearest_surface() {
        // A 10 cm-radius pole at (0, 5): bearing 90 degrees.
        let mut pts = Vec::new();
        for k in 0..360 {
            let a = (k as f32).to_radians();
            for h in 0..20 {
                pts.push([0.1 * a.cos(), 5.0 + 0.1 * a.sin(), 0.1 * h as f32]);
            }
        }
        let scan = scan2d(&pts, &Scan2dConfig::default());
        let b = scan.beam_of(90f32.to_radians());
        assert!((scan.ranges_m[b] - 4.9).abs() < 1e-3, "{}", scan.ranges_m[b]);
        // It subtends 2 asin(0.1/5) = 2.3 degrees: 4 to 6 bins.
        let hits: Vec<usize> = (0..720).filter(|&i| scan.ranges_m[i].is_finite()).collect();
        assert!((4..=6).contains(&hits.len()), "{hits:?}");
        assert!(hits.iter().all(|&i| (scan.angle_of(i).to_degrees() - 90.0).abs() < 2.0));
        // And it is dropped beyond the range limit.
        let near = Scan2dConfig { range_max_m: 4.0, ..Default::default() };
        assert!(scan2d(&pts, &near).ranges_m.iter().all(|r| r.is_infinite()));
        let pts_xy = scan.endpoints_robot();
        assert!(pts_xy.iter().all(|p| (p[0].hypot(p[1] - 5.0) - 0.1).abs() < 0.05));
    }
}
