//! A simulated RS-16: every firing of every laser is ray cast against the
//! ground, the obstacles (parry shapes) and the pedestrians (parry
//! capsules), and the ranges are encoded into real MSOP packets.

use nalgebra::{Point3, Vector3};
use parry3d::query::Ray;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::peds::Pedestrian;
use super::world::{ray_upright_capsule, World};
use crate::rs16::{beam_geometry, DifopPacket, MsopEncoder, WireTime, BLOCK_DURATION_S, CHANNELS, CHANNEL_DELAY_S, DEFAULT_VERTICAL_DEG, FIRING_CYCLE_S, MAX_RANGE_M, PACKET_LEN};
use crate::types::Pose2;

/// Simulated time zero on the sensor's clock: 2020-01-01T00:00:00Z.
pub const SIM_EPOCH_UNIX_S: f64 = 1_577_836_800.0;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimLidarConfig {
    /// Height of the optical centre above the ground, metres.
    pub height_m: f64,
    pub rpm: f64,
    /// Standard deviation of range noise, metres.
    pub range_noise_m: f64,
    /// Probability that a return is lost.
    pub dropout: f64,
}

impl SimLidarConfig {
    /// Every field finite and in the sensor's range; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        use crate::laikago::in_range;
        // The RS-16 spins at 300, 600 or 1200 rpm; DIFOP carries up to 1300.
        in_range("lidar.rpm", self.rpm, 60.0, 1200.0)?;
        in_range("lidar.height_m", self.height_m, 0.05, 10.0)?;
        in_range("lidar.range_noise_m", self.range_noise_m, 0.0, 1.0)?;
        in_range("lidar.dropout", self.dropout, 0.0, 1.0)
    }
}

impl Default for SimLidarConfig {
    fn default() -> Self {
        Self { height_m: crate::types::LIDAR_HEIGHT_M, rpm: 600.0, range_noise_m: 0.01, dropout: 0.0 }
    }
}

const BINS: usize = 720;

/// The sensor model with its packet encoder and firing clock.
pub struct SimLidar {
    pub config: SimLidarConfig,
    encoder: MsopEncoder,
    next_firing: u64,
    bins: Vec<Vec<(f32, u32)>>,
}

impl SimLidar {
    pub fn new(config: SimLidarConfig) -> Self {
        Self { config, encoder: MsopEncoder::default(), next_firing: 0, bins: vec![Vec::new(); BINS] }
    }

    /// The DIFOP packet this sensor sends (once a second on a real unit).
    pub fn difop(&self, t: f64) -> [u8; PACKET_LEN] {
        let d = DifopPacket { rpm: self.config.rpm.round() as u16, time: WireTime::from_secs(SIM_EPOCH_UNIX_S + t), ..Default::default() };
        let mut b = [0u8; PACKET_LEN];
        d.encode(&mut b);
        b
    }

    /// Sensor azimuth (clockwise, degrees) at time `t`.
    fn azimuth_deg(&self, t: f64) -> f64 {
        (self.config.rpm / 60.0 * 360.0 * t).rem_euclid(360.0)
    }

    /// Fires every laser whose firing time falls in `[.., t_end)` from the
    /// pose `robot` and appends finished MSOP packets to `out`.
    pub fn emit(&mut self, t_end: f64, robot: Pose2, world: &World, peds: &[Pedestrian], rng: &mut ChaCha8Rng, out: &mut Vec<[u8; PACKET_LEN]>) {
        let h = self.config.height_m;
        let (sy, cy) = robot.yaw.sin_cos();
        self.build_bins(robot, world, peds);
        let step_cdeg = self.config.rpm / 60.0 * 36000.0 * BLOCK_DURATION_S;
        let ped_poses: Vec<Option<&Pedestrian>> = peds.iter().map(|p| p.active.then_some(p)).collect();
        while (self.next_firing as f64) * FIRING_CYCLE_S < t_end {
            let k = self.next_firing;
            self.next_firing += 1;
            // Blocks start on even firings; both firings share the block's
            // wire azimuth and are interpolated from it, as the decoder does.
            let block_first = k - (k % 2);
            let t_block = block_first as f64 * FIRING_CYCLE_S;
            let az_block_cdeg = (self.azimuth_deg(t_block) * 100.0).round() % 36000.0;
            let f = (k % 2) as f64;
            let mut ranges = [None; CHANNELS];
            for (c, slot) in ranges.iter_mut().enumerate() {
                let dt = f * FIRING_CYCLE_S + c as f64 * CHANNEL_DELAY_S;
                let az_deg = ((az_block_cdeg + step_cdeg * dt / BLOCK_DURATION_S) / 100.0) % 360.0;
                let (o_s, d_s) = beam_geometry(az_deg.to_radians(), DEFAULT_VERTICAL_DEG[c].to_radians());
                // sensor frame -> world: rotate by yaw, translate to the mount
                let o = [robot.x + cy * o_s[0] - sy * o_s[1], robot.y + sy * o_s[0] + cy * o_s[1], h + o_s[2]];
                let d = [cy * d_s[0] - sy * d_s[1], sy * d_s[0] + cy * d_s[1], d_s[2]];
                let bin = ((az_deg * BINS as f64 / 360.0) as usize).min(BINS - 1);
                if let Some((t, intensity)) = self.cast(o, d, bin, world, &ped_poses) {
                    if self.config.dropout > 0.0 && rng.gen::<f64>() < self.config.dropout {
                        continue;
                    }
                    let noise = if self.config.range_noise_m > 0.0 { gaussian(rng) * self.config.range_noise_m } else { 0.0 };
                    *slot = Some(((t + noise).max(0.0), intensity));
                }
            }
            let t_fire = k as f64 * FIRING_CYCLE_S;
            let az_wire = az_block_cdeg as u16;
            if let Some(p) = self.encoder.push_firing(SIM_EPOCH_UNIX_S + t_fire, az_wire, &ranges) {
                out.push(p);
            }
        }
    }

    /// Broad phase: which obstacles and pedestrians each half-degree sector
    /// of the sensor's azimuth can see, nearest first.
    fn build_bins(&mut self, robot: Pose2, world: &World, peds: &[Pedestrian]) {
        for b in &mut self.bins {
            b.clear();
        }
        let add = |bins: &mut Vec<Vec<(f32, u32)>>, id: u32, c: [f64; 2], r: f64| {
            let (dx, dy) = (c[0] - robot.x, c[1] - robot.y);
            let dist = (dx * dx + dy * dy).sqrt();
            if dist - r > MAX_RANGE_M {
                return;
            }
            // bearing in the sensor's clockwise convention
            let bearing = (-(dy.atan2(dx) - robot.yaw)).to_degrees().rem_euclid(360.0);
            let half = if dist <= r + 0.05 { 180.0 } else { (r / dist).asin().to_degrees() + 360.0 / BINS as f64 };
            let near = (dist - r).max(0.0) as f32;
            if half >= 180.0 {
                for b in bins.iter_mut() {
                    b.push((near, id));
                }
                return;
            }
            let lo = ((bearing - half) * BINS as f64 / 360.0).floor() as i64;
            let hi = ((bearing + half) * BINS as f64 / 360.0).floor() as i64;
            for k in lo..=hi {
                bins[k.rem_euclid(BINS as i64) as usize].push((near, id));
            }
        };
        for (i, o) in world.obstacles.iter().enumerate() {
            add(&mut self.bins, i as u32, o.center, o.bound_radius);
        }
        let base = world.obstacles.len() as u32;
        for (i, p) in peds.iter().enumerate() {
            if p.active {
                add(&mut self.bins, base + i as u32, p.pos, p.radius_m);
            }
        }
        for b in &mut self.bins {
            b.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
    }

    fn cast(&self, o: [f64; 3], d: [f64; 3], bin: usize, world: &World, peds: &[Option<&Pedestrian>]) -> Option<(f64, u8)> {
        let mut best = MAX_RANGE_M;
        let mut hit: Option<(f64, u8)> = None;
        if d[2] < -1e-9 {
            let t = -o[2] / d[2];
            if t < best {
                best = t;
                hit = Some((t, 20));
            }
        }
        let ray = Ray::new(Point3::new(o[0] as f32, o[1] as f32, o[2] as f32), Vector3::new(d[0] as f32, d[1] as f32, d[2] as f32));
        let base = world.obstacles.len() as u32;
        for &(near, id) in &self.bins[bin] {
            // Horizontal distance never exceeds the 3D range.
            if near as f64 >= best {
                break;
            }
            let (t, intensity) = if id < base {
                let ob = &world.obstacles[id as usize];
                match ob.cast_ray(&ray, best as f32) {
                    Some(t) => (t, ob.kind.intensity()),
                    None => continue,
                }
            } else {
                let Some(p) = peds[(id - base) as usize] else { continue };
                match ray_upright_capsule(o, d, p.pos, p.radius_m, 0.0, p.height_m) {
                    Some(t) if t < best => (t as f32, 100),
                    _ => continue,
                }
            };
            if (t as f64) < best {
                best = t as f64;
                hit = Some((best, intensity));
            }
        }
        hit
    }
}

/// Standard normal sample (Box-Muller), deterministic for a seeded RNG.
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
