//! The simulated Laikago's odometry, drifting as a legged robot's does: the
//! HighState pose is integrated from the body velocity the robot measures,
//! not from the true one. Per run (from the scenario's seed) a slip factor
//! (the feet slip, so the legs' kinematics claim more distance than the body
//! covered) and a yaw-rate bias (the IMU's gyro); per step correlated noise
//! on forward and side speed (the gait's sway) and on the yaw rate. The
//! true pose stays exact; only what the robot is told drifts.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::lidar::gaussian;
use crate::laikago::in_range;
use crate::types::Pose2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OdometryDrift {
    /// The odometry overestimates the distance walked by a fraction drawn
    /// per run uniformly from this range (slip).
    pub slip_range: [f64; 2],
    /// The yaw rate's bias, degrees per minute, its magnitude drawn per run
    /// uniformly from this range, its sign at random.
    pub yaw_bias_deg_per_min: [f64; 2],
    /// Correlation time of the noise (first-order Gauss-Markov), seconds;
    /// 0 gives white noise.
    pub noise_correlation_s: f64,
    /// Noise on the forward and side speed, as a fraction of each.
    pub speed_noise_rel: f64,
    /// Noise on the side speed as a fraction of the forward speed (sway).
    pub sway_noise_rel: f64,
    /// Noise on the yaw rate as a fraction of the yaw rate (gyro scale).
    pub yaw_rate_noise_rel: f64,
    /// Noise on the yaw rate while walking, rad/s per m/s of speed.
    pub yaw_rate_noise_per_mps: f64,
}

impl Default for OdometryDrift {
    fn default() -> Self {
        Self {
            slip_range: [0.02, 0.05],
            yaw_bias_deg_per_min: [1.5, 4.0],
            noise_correlation_s: 0.5,
            speed_noise_rel: 0.05,
            sway_noise_rel: 0.02,
            yaw_rate_noise_rel: 0.01,
            yaw_rate_noise_per_mps: 0.002,
        }
    }
}

impl OdometryDrift {
    /// Perfect odometry: the HighState pose is the true one (relative to the start).
    pub fn none() -> Self {
        Self { slip_range: [0.0; 2], yaw_bias_deg_per_min: [0.0; 2], noise_correlation_s: 0.0, speed_noise_rel: 0.0, sway_noise_rel: 0.0, yaw_rate_noise_rel: 0.0, yaw_rate_noise_per_mps: 0.0 }
    }

    /// Every field finite and in range; the error names the field.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        for (name, [lo, hi], max) in [("slip_range", self.slip_range, 0.5), ("yaw_bias_deg_per_min", self.yaw_bias_deg_per_min, 60.0)] {
            in_range(&format!("{prefix}.{name}[0]"), lo, if name == "slip_range" { -max } else { 0.0 }, max)?;
            in_range(&format!("{prefix}.{name}[1]"), hi, lo, max)?;
        }
        in_range(&format!("{prefix}.noise_correlation_s"), self.noise_correlation_s, 0.0, 60.0)?;
        in_range(&format!("{prefix}.speed_noise_rel"), self.speed_noise_rel, 0.0, 1.0)?;
        in_range(&format!("{prefix}.sway_noise_rel"), self.sway_noise_rel, 0.0, 1.0)?;
        in_range(&format!("{prefix}.yaw_rate_noise_rel"), self.yaw_rate_noise_rel, 0.0, 1.0)?;
        in_range(&format!("{prefix}.yaw_rate_noise_per_mps"), self.yaw_rate_noise_per_mps, 0.0, 1.0)
    }
}

/// The odometry of one run: its slip and bias, the noise's state and the
/// integrated pose in the odometry frame (the start pose's).
#[derive(Debug, Clone)]
pub struct DriftingOdometry {
    pub config: OdometryDrift,
    rng: ChaCha8Rng,
    slip: f64,
    yaw_bias_rps: f64,
    /// Unit-variance Gauss-Markov states: forward, side, yaw rate.
    noise: [f64; 3],
    measured: [f64; 3],
    pose_odom: Pose2,
}

impl DriftingOdometry {
    pub fn new(config: OdometryDrift, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d0_3e7a_d21f);
        let within = |rng: &mut ChaCha8Rng, [lo, hi]: [f64; 2]| lo + (hi - lo) * rng.gen::<f64>();
        let slip = within(&mut rng, config.slip_range);
        let sign = if rng.gen::<bool>() { 1.0 } else { -1.0 };
        let yaw_bias_rps = sign * within(&mut rng, config.yaw_bias_deg_per_min).to_radians() / 60.0;
        let noise = [gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng)];
        Self { config, rng, slip, yaw_bias_rps, noise, measured: [0.0; 3], pose_odom: Pose2::default() }
    }

    /// This run's slip (fraction of the distance the odometry adds).
    pub fn slip(&self) -> f64 {
        self.slip
    }

    /// This run's yaw-rate bias, rad/s.
    pub fn yaw_bias_rps(&self) -> f64 {
        self.yaw_bias_rps
    }

    /// The pose the odometry believes, in the odometry (start) frame.
    pub fn pose_odom(&self) -> Pose2 {
        self.pose_odom
    }

    /// The body velocity as measured: forward, side (m/s), yaw rate (rad/s).
    pub fn measured(&self) -> [f64; 3] {
        self.measured
    }

    /// One step of `dt` at the true body velocity `body` (forward, side,
    /// yaw rate, the velocity the body actually moved with): measures it and
    /// integrates the measurement as the truth is integrated (heading at the
    /// step's start), so that without drift the two agree exactly.
    pub fn step(&mut self, body: [f64; 3], dt: f64) {
        let c = &self.config;
        let a = if c.noise_correlation_s > 0.0 { (-dt.max(0.0) / c.noise_correlation_s).exp() } else { 0.0 };
        let b = (1.0 - a * a).max(0.0).sqrt();
        for n in &mut self.noise {
            *n = a * *n + b * gaussian(&mut self.rng);
        }
        let scale = 1.0 + self.slip;
        let speed = body[0].hypot(body[1]);
        let forward = body[0] * (scale + c.speed_noise_rel * self.noise[0]);
        let side = body[1] * (scale + c.speed_noise_rel * self.noise[1]) + c.sway_noise_rel * body[0].abs() * self.noise[1];
        let yaw_rate = body[2] * (1.0 + c.yaw_rate_noise_rel * self.noise[2]) + c.yaw_rate_noise_per_mps * speed * self.noise[2] + self.yaw_bias_rps;
        self.measured = [forward, side, yaw_rate];
        let p = self.pose_odom;
        let (s, co) = p.yaw.sin_cos();
        self.pose_odom = Pose2 { x: p.x + (co * forward - s * side) * dt, y: p.y + (s * forward + co * side) * dt, yaw: p.yaw + yaw_rate * dt };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A walk: `legs` straight legs of `leg_s` at 0.6 m/s, each followed by
    /// a 90 degree turn in place; returns (true distance, odometry distance,
    /// final heading error in radians, seconds).
    fn walk(odo: &mut DriftingOdometry, legs: usize, leg_s: f64) -> (f64, f64, f64, f64) {
        let dt = 0.01;
        let (mut truth_yaw, mut dist, mut odo_dist, mut t) = (0.0, 0.0, 0.0, 0.0);
        let mut last = odo.pose_odom();
        let mut go = |odo: &mut DriftingOdometry, v: [f64; 3], steps: usize| {
            for _ in 0..steps {
                odo.step(v, dt);
                truth_yaw += v[2] * dt;
                dist += v[0].hypot(v[1]) * dt;
                let p = odo.pose_odom();
                odo_dist += (p.x - last.x).hypot(p.y - last.y);
                last = p;
                t += dt;
            }
        };
        for _ in 0..legs {
            go(odo, [0.6, 0.0, 0.0], (leg_s / dt) as usize);
            go(odo, [0.0, 0.0, std::f64::consts::FRAC_PI_2], 100);
        }
        (dist, odo_dist, odo.pose_odom().yaw - truth_yaw, t)
    }

    #[test]
    fn without_drift_the_odometry_is_the_truth() {
        let mut odo = DriftingOdometry::new(OdometryDrift::none(), 3);
        let (dist, odo_dist, yaw_err, _) = walk(&mut odo, 4, 10.0);
        assert!((dist - odo_dist).abs() < 1e-9 && yaw_err.abs() < 1e-12, "{dist} {odo_dist} {yaw_err}");
        // Four legs and four quarter turns: back at the start.
        let p = odo.pose_odom();
        assert!(p.x.hypot(p.y) < 1e-9, "{p:?}");
    }

    #[test]
    fn default_drift_gives_a_few_percent_of_distance_and_a_few_degrees_a_minute() {
        let config = OdometryDrift::default();
        let mut slips = Vec::new();
        for seed in 0..12 {
            let mut odo = DriftingOdometry::new(config, seed);
            let (dist, odo_dist, yaw_err, t) = walk(&mut odo, 4, 25.0);
            let rel = odo_dist / dist - 1.0;
            let deg_per_min = yaw_err.to_degrees().abs() / (t / 60.0);
            // The slip drawn is in its range and the distance error follows it
            // (the speed noise, 5 % with a 0.5 s correlation, averages to about 0.5 % over the 100 s walk).
            assert!(odo.slip() >= 0.02 && odo.slip() <= 0.05, "{}", odo.slip());
            assert!((rel - odo.slip()).abs() < 0.015, "seed {seed}: distance error {rel} against slip {}", odo.slip());
            assert!(rel > 0.01 && rel < 0.065, "seed {seed}: {rel}");
            let bias = odo.yaw_bias_rps().to_degrees().abs() * 60.0;
            assert!((1.5..=4.0).contains(&bias), "{bias}");
            assert!(deg_per_min > 0.5 && deg_per_min < 6.0, "seed {seed}: {deg_per_min} deg/min (bias {bias})");
            slips.push(odo.slip());
        }
        // The runs differ from each other.
        slips.sort_by(f64::total_cmp);
        assert!(slips[11] - slips[0] > 0.01, "{slips:?}");
    }

    #[test]
    fn the_same_seed_drifts_the_same_way() {
        let run = |seed| {
            let mut odo = DriftingOdometry::new(OdometryDrift::default(), seed);
            walk(&mut odo, 2, 5.0);
            odo.pose_odom()
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn bad_drift_settings_are_named() {
        let bad = OdometryDrift { slip_range: [0.05, 0.01], ..Default::default() };
        assert!(bad.validate("robot.odometry").unwrap_err().contains("robot.odometry.slip_range[1]"));
        let bad = OdometryDrift { speed_noise_rel: f64::NAN, ..Default::default() };
        assert!(bad.validate("robot.odometry").unwrap_err().contains("speed_noise_rel"));
        assert!(OdometryDrift::default().validate("x").is_ok() && OdometryDrift::none().validate("x").is_ok());
    }
}
