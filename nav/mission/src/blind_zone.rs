//! What the LiDAR can no longer see: the RS-16's lowest ring looks 15
//! degrees down from 0.75 m, so a bench top or a kerb-high obstacle drops
//! out of the sweep once the robot is within about a metre of it, inside the
//! safety layer's stop distance. The safety layer's own scan of the latest
//! sweep would then find a clear path and walk the robot into it. This
//! memory keeps the nearby returns of past sweeps (in the world frame, by
//! the pose estimate, which over the seconds this matters is the odometry's)
//! and hands back those that now lie in the sensor's blind zone. A return
//! leaves the memory when the sensor could see it again (then the sweep
//! speaks for it). Returns on tracked people are not kept: they walk on.

use sheepdog_robot_io::types::Pose2;

#[derive(Debug, Clone)]
pub struct BlindZoneConfig {
    /// Height of the LiDAR's optical centre above the ground, metres.
    pub lidar_height_m: f64,
    /// The lowest ring's angle below the horizon, radians.
    pub lowest_ring_rad: f64,
    /// Only returns this close are remembered, metres (horizontal).
    pub range_m: f64,
    /// Returns below this height are ground, kerbs and steps, not obstacles.
    pub min_height_m: f64,
    /// At most this many points are kept (the nearest survive).
    pub max_points: usize,
    /// Returns this close to a tracked person are the person's, metres.
    pub person_radius_m: f64,
}

impl Default for BlindZoneConfig {
    fn default() -> Self {
        Self { lidar_height_m: sheepdog_robot_io::types::LIDAR_HEIGHT_M, lowest_ring_rad: 15f64.to_radians(), range_m: 3.0, min_height_m: 0.3, max_points: 20_000, person_radius_m: 0.7 }
    }
}

pub struct BlindZoneMemory {
    pub config: BlindZoneConfig,
    /// Remembered returns, world frame.
    points_world: Vec<[f64; 3]>,
}

fn to_world(p: Pose2, q: [f32; 3]) -> [f64; 3] {
    let (s, c) = p.yaw.sin_cos();
    let (x, y) = (q[0] as f64, q[1] as f64);
    [p.x + c * x - s * y, p.y + s * x + c * y, q[2] as f64]
}

fn to_robot(p: Pose2, w: [f64; 3]) -> [f32; 3] {
    let (s, c) = p.yaw.sin_cos();
    let (dx, dy) = (w[0] - p.x, w[1] - p.y);
    [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32, w[2] as f32]
}

impl BlindZoneMemory {
    pub fn new(config: BlindZoneConfig) -> Self {
        Self { config, points_world: Vec::new() }
    }

    /// Whether a return at robot-frame `q` is below the lowest ring from here.
    pub fn is_blind(&self, q: [f32; 3]) -> bool {
        let z = q[2] as f64;
        let d = (q[0] as f64).hypot(q[1] as f64);
        z < self.config.lidar_height_m && d < (self.config.lidar_height_m - z) / self.config.lowest_ring_rad.tan()
    }

    /// A new sweep (robot frame) at `pose`: its near, obstacle-high returns
    /// that are not a tracked person's are remembered; what was remembered
    /// stays while it is blind.
    pub fn add_sweep(&mut self, sweep_robot: &[[f32; 3]], pose: Pose2, people_world: &[[f64; 2]]) {
        let cfg = &self.config;
        let mut kept: Vec<[f64; 3]> = self.points_world.iter().copied().filter(|w| self.is_blind(to_robot(pose, *w))).collect();
        let someone = |w: &[f64; 3]| people_world.iter().any(|p| (p[0] - w[0]).hypot(p[1] - w[1]) < cfg.person_radius_m);
        kept.extend(
            sweep_robot
                .iter()
                .filter(|q| q.iter().all(|v| v.is_finite()) && (q[2] as f64) >= cfg.min_height_m && (q[2] as f64) < cfg.lidar_height_m && (q[0] as f64).hypot(q[1] as f64) < cfg.range_m)
                .map(|q| to_world(pose, *q))
                .filter(|w| !someone(w)),
        );
        if kept.len() > cfg.max_points {
            let d = |w: &[f64; 3]| (w[0] - pose.x).hypot(w[1] - pose.y);
            kept.sort_by(|a, b| d(a).total_cmp(&d(b)));
            kept.truncate(cfg.max_points);
        }
        self.points_world = kept;
    }

    /// The remembered returns the sensor cannot see from `pose`, robot frame.
    pub fn blind_points(&self, pose: Pose2) -> impl Iterator<Item = [f32; 3]> + '_ {
        self.points_world.iter().map(move |w| to_robot(pose, *w)).filter(|q| self.is_blind(*q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bench_stays_known_after_it_drops_below_the_lowest_ring() {
        let mut m = BlindZoneMemory::new(BlindZoneConfig::default());
        // A 0.45 m bench top 2 m ahead: the sweep sees it (not blind at 2 m).
        let bench = [[2.0f32, 0.0, 0.45], [2.0, 0.2, 0.45]];
        assert!(!m.is_blind(bench[0]));
        let start = Pose2::default();
        m.add_sweep(&bench, start, &[]);
        assert_eq!(m.blind_points(start).count(), 0);
        // 1.2 m on, the bench is 0.8 m away, below the -15 degree ring
        // (blind within (0.75 - 0.45) / tan 15 = 1.12 m): the sweep no longer has it.
        let near = Pose2 { x: 1.2, y: 0.0, yaw: 0.0 };
        m.add_sweep(&[], near, &[]);
        let blind: Vec<[f32; 3]> = m.blind_points(near).collect();
        assert_eq!(blind.len(), 2);
        assert!((blind[0][0] - 0.8).abs() < 1e-6 && blind[0][1].abs() < 1e-6);
        // Turned around, it is still there, behind the robot.
        let turned = Pose2 { yaw: std::f64::consts::PI, ..near };
        m.add_sweep(&[], turned, &[]);
        assert!((m.blind_points(turned).next().unwrap()[0] + 0.8).abs() < 1e-6);
        // Backed off to where the sensor sees that height again, it is
        // forgotten (the sweep speaks for it from there).
        let back = Pose2 { x: -0.5, y: 0.0, yaw: 0.0 };
        m.add_sweep(&[], back, &[]);
        assert_eq!(m.blind_points(back).count(), 0);
        // Ground, far and broken returns are never remembered, nor a tracked person's.
        let mut g = BlindZoneMemory::new(BlindZoneConfig::default());
        g.add_sweep(&[[1.0, 0.0, 0.05], [5.0, 0.0, 0.5], [f32::NAN, 0.0, 0.5], [1.0, 0.0, 0.5], [1.0, 2.0, 0.5]], start, &[[1.1, 0.0]]);
        assert_eq!(g.points_world, vec![[1.0, 2.0, 0.5]]);
    }
}
