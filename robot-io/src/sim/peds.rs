//! Pedestrians: Helbing's social-force model with goals on the campus
//! paths and groups that gather, stand close together and scatter; or a
//! replay of real ETH/UCY trajectories placed into the world.

use std::collections::BTreeMap;
use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::world::World;
use crate::error::{Result, RobotIoError};
use crate::laikago::in_range;

/// Body radius used for collisions, forces and the LiDAR capsule.
pub const PED_RADIUS_M: f64 = 0.25;
pub const PED_HEIGHT_M: f64 = 1.7;

/// Social-force parameters (Helbing & Molnar 1995; Helbing et al. 2000).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SocialForceParams {
    pub relaxation_s: f64,
    pub ped_strength: f64,
    pub ped_range_m: f64,
    /// Anisotropy: weight of interactions from behind (0..1).
    pub lambda: f64,
    pub wall_strength: f64,
    pub wall_range_m: f64,
    pub max_speed_factor: f64,
}

impl SocialForceParams {
    /// Every parameter finite and in a range the force model stays stable in.
    pub fn validate(&self) -> std::result::Result<(), String> {
        in_range("crowd.params.relaxation_s", self.relaxation_s, 0.01, 100.0)?;
        in_range("crowd.params.ped_strength", self.ped_strength, 0.0, 1000.0)?;
        in_range("crowd.params.ped_range_m", self.ped_range_m, 0.01, 100.0)?;
        in_range("crowd.params.lambda", self.lambda, 0.0, 1.0)?;
        in_range("crowd.params.wall_strength", self.wall_strength, 0.0, 1000.0)?;
        in_range("crowd.params.wall_range_m", self.wall_range_m, 0.01, 100.0)?;
        in_range("crowd.params.max_speed_factor", self.max_speed_factor, 0.1, 10.0)
    }
}

impl Default for SocialForceParams {
    fn default() -> Self {
        Self { relaxation_s: 0.5, ped_strength: 5.0, ped_range_m: 0.5, lambda: 0.35, wall_strength: 10.0, wall_range_m: 0.2, max_speed_factor: 1.3 }
    }
}

/// What a group is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroupPhase {
    /// Members walk to their own goals until `until`.
    Walking { until: f64 },
    /// Members walk to the meeting point (giving up at `give_up`).
    Gathering { meet: [f64; 2], give_up: f64 },
    /// Members stand at the meeting point until `until`.
    Standing { meet: [f64; 2], until: f64 },
}

#[derive(Debug, Clone)]
pub struct Group {
    pub members: Vec<usize>,
    pub phase: GroupPhase,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Pedestrian {
    pub id: u32,
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub goal: [f64; 2],
    pub desired_speed: f64,
    pub group: Option<usize>,
    /// False while a replayed pedestrian is out of its recording's time span.
    pub active: bool,
    /// Seconds spent barely moving while far from the goal.
    pub stuck_s: f64,
}

/// Crowd configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CrowdConfig {
    pub count: usize,
    /// Fraction of pedestrians that belong to groups.
    pub group_fraction: f64,
    pub group_size: [usize; 2],
    /// Seconds groups walk before meeting, and stand once met.
    pub walk_s: [f64; 2],
    pub stand_s: [f64; 2],
    pub params: SocialForceParams,
    /// Replay an ETH/UCY file (name like "biwi_eth" or a path) instead of
    /// simulating; positions are offset by `replay_offset`.
    pub replay: Option<String>,
    pub replay_offset: [f64; 2],
}

impl Default for CrowdConfig {
    fn default() -> Self {
        Self {
            count: 40,
            group_fraction: 0.5,
            group_size: [2, 4],
            walk_s: [20.0, 60.0],
            stand_s: [20.0, 60.0],
            params: SocialForceParams::default(),
            replay: None,
            replay_offset: [-8.0, -6.0],
        }
    }
}

/// Most pedestrians a scenario may ask for (the force model is O(n^2) per step).
pub const MAX_PEDESTRIANS: usize = 10_000;

/// A `[lo, hi]` range of seconds: finite, `0 <= lo <= hi`.
fn check_range(field: &str, r: [f64; 2], max: f64) -> std::result::Result<(), String> {
    for (which, v) in [("lower", r[0]), ("upper", r[1])] {
        if !v.is_finite() {
            return Err(format!("{field}: {which} bound {v} must be finite"));
        }
        if v < 0.0 || v > max {
            return Err(format!("{field}: {which} bound {v} is outside 0..={max}"));
        }
    }
    if r[0] > r[1] {
        return Err(format!("{field}: range [{}, {}] is empty (lower bound above upper)", r[0], r[1]));
    }
    Ok(())
}

impl CrowdConfig {
    /// The whole crowd configuration checked; the error names the field
    /// (`crowd.walk_s: upper bound inf must be finite`).
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.count > MAX_PEDESTRIANS {
            return Err(format!("crowd.count: {} is more than {MAX_PEDESTRIANS}", self.count));
        }
        in_range("crowd.group_fraction", self.group_fraction, 0.0, 1.0)?;
        let [lo, hi] = self.group_size;
        if lo > hi || hi > 1000 {
            return Err(format!("crowd.group_size: [{lo}, {hi}] must satisfy lower <= upper <= 1000"));
        }
        check_range("crowd.walk_s", self.walk_s, 1e6)?;
        check_range("crowd.stand_s", self.stand_s, 1e6)?;
        if self.replay_offset.iter().any(|v| !v.is_finite()) {
            return Err(format!("crowd.replay_offset: {:?} must be finite", self.replay_offset));
        }
        self.params.validate()
    }
}

/// Real trajectories: per pedestrian id, samples (t, x, y).
#[derive(Debug, Clone, Default)]
pub struct Trajectories {
    pub tracks: BTreeMap<u32, Vec<(f64, f64, f64)>>,
    pub duration_s: f64,
}

/// Frame rate of the ETH/UCY files as distributed (frame step 10 = 0.4 s).
pub const ETH_UCY_FPS: f64 = 2.5;
pub const ETH_UCY_FRAME_STEP: f64 = 10.0;

impl Trajectories {
    /// Parses `frame ped_id x y` lines (whitespace separated). Bad lines
    /// are counted and skipped; a file with no good line is an error.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut tracks: BTreeMap<u32, Vec<(f64, f64, f64)>> = BTreeMap::new();
        let mut bad = 0usize;
        let mut first_frame = f64::INFINITY;
        let mut rows = Vec::new();
        for line in text.lines() {
            let f: Vec<f64> = line.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            if f.len() != 4 || f.iter().any(|v| !v.is_finite()) || f[1] < 0.0 {
                if !line.trim().is_empty() {
                    bad += 1;
                }
                continue;
            }
            first_frame = first_frame.min(f[0]);
            rows.push(f);
        }
        for f in rows {
            let t = (f[0] - first_frame) / ETH_UCY_FRAME_STEP / ETH_UCY_FPS;
            tracks.entry(f[1] as u32).or_default().push((t, f[2], f[3]));
        }
        if bad > 0 {
            tracing::warn!(path = %path.display(), "skipped {bad} malformed trajectory lines");
        }
        if tracks.is_empty() {
            return Err(RobotIoError::malformed(path, "no `frame ped_id x y` rows"));
        }
        let mut duration_s: f64 = 0.0;
        for tr in tracks.values_mut() {
            tr.sort_by(|a, b| a.0.total_cmp(&b.0));
            duration_s = duration_s.max(tr.last().map(|s| s.0).unwrap_or(0.0));
        }
        Ok(Self { tracks, duration_s })
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::parse(&text, path)
    }

    /// Position of a track at time `t` (linear interpolation), `None` when
    /// the pedestrian is not in the scene then.
    pub fn position(track: &[(f64, f64, f64)], t: f64) -> Option<([f64; 2], [f64; 2])> {
        let i = track.partition_point(|s| s.0 <= t);
        if i == 0 || i >= track.len() {
            return None;
        }
        let (a, b) = (track[i - 1], track[i]);
        let dt = (b.0 - a.0).max(1e-6);
        let u = (t - a.0) / dt;
        let vel = [(b.1 - a.1) / dt, (b.2 - a.2) / dt];
        Some(([a.1 + u * (b.1 - a.1), a.2 + u * (b.2 - a.2)], vel))
    }
}

/// Resolves a replay name: a path, or a name under `<shared>/data/eth-ucy/`.
pub fn resolve_replay(name: &str) -> std::path::PathBuf {
    let p = Path::new(name);
    if p.exists() {
        return p.to_path_buf();
    }
    crate::shared_dir().join("data/eth-ucy").join(format!("{name}.txt"))
}

/// All pedestrians and their behaviour.
#[derive(Debug, Clone)]
pub struct Crowd {
    pub config: CrowdConfig,
    pub peds: Vec<Pedestrian>,
    pub groups: Vec<Group>,
    replay: Option<Trajectories>,
    path_points: Vec<[f64; 2]>,
}

/// A uniform sample of `[lo, hi)`; a range that is empty or not finite
/// (rejected by `validate`) gives its lower bound, or 0, never a panic.
fn rand_range(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
    let (lo, hi) = (fin(r[0]), fin(r[1]));
    if hi > lo && (hi - lo).is_finite() { rng.gen_range(lo..hi) } else { lo }
}

fn jitter_pick(rng: &mut ChaCha8Rng, points: &[[f64; 2]], s: f64) -> [f64; 2] {
    if points.is_empty() {
        return jitter(rng, [0.0, 0.0], s);
    }
    let i = rng.gen_range(0..points.len());
    jitter(rng, points[i], s)
}

fn jitter(rng: &mut ChaCha8Rng, p: [f64; 2], s: f64) -> [f64; 2] {
    [p[0] + rng.gen_range(-s..s), p[1] + rng.gen_range(-s..s)]
}

impl Crowd {
    pub fn new(config: CrowdConfig, world: &World, rng: &mut ChaCha8Rng) -> Result<Self> {
        config.validate().map_err(RobotIoError::Config)?;
        let path_points = world.spec.path_points.clone();
        if path_points.is_empty() && config.replay.is_none() && config.count > 0 {
            return Err(RobotIoError::Config("pedestrians need at least one path point in the world".into()));
        }
        if let Some(name) = &config.replay {
            let traj = Trajectories::load(&resolve_replay(name))?;
            let peds = traj
                .tracks
                .keys()
                .map(|id| Pedestrian { id: *id, pos: [0.0; 2], vel: [0.0; 2], goal: [0.0; 2], desired_speed: 0.0, group: None, active: false, stuck_s: 0.0 })
                .collect();
            let mut c = Self { config, peds, groups: Vec::new(), replay: Some(traj), path_points };
            c.update_replay(0.0);
            return Ok(c);
        }
        let mut peds = Vec::with_capacity(config.count);
        for i in 0..config.count {
            // Start near a path point, in free space.
            let mut pos = jitter_pick(rng, &path_points, 4.0);
            for _ in 0..20 {
                if world.clearance(pos) > 0.5 {
                    break;
                }
                pos = jitter_pick(rng, &path_points, 4.0);
            }
            let goal = jitter_pick(rng, &path_points, 2.0);
            peds.push(Pedestrian { id: i as u32, pos, vel: [0.0; 2], goal, desired_speed: rng.gen_range(1.0..1.5), group: None, active: true, stuck_s: 0.0 });
        }
        let mut groups = Vec::new();
        let grouped = (config.count as f64 * config.group_fraction.clamp(0.0, 1.0)) as usize;
        let mut i = 0;
        while i + 1 < grouped {
            let lo = config.group_size[0].max(2);
            let n = rng.gen_range(lo..=config.group_size[1].max(lo)).min(grouped - i);
            if n < 2 {
                break;
            }
            let members: Vec<usize> = (i..i + n).collect();
            for m in &members {
                peds[*m].group = Some(groups.len());
            }
            let until = rand_range(rng, config.walk_s) * rng.gen_range(0.1..1.0);
            groups.push(Group { members, phase: GroupPhase::Walking { until } });
            i += n;
        }
        Ok(Self { config, peds, groups, replay: None, path_points })
    }

    fn update_replay(&mut self, t: f64) {
        let Some(traj) = &self.replay else { return };
        let tl = if traj.duration_s > 0.0 { t % traj.duration_s } else { 0.0 };
        let off = self.config.replay_offset;
        for p in &mut self.peds {
            match traj.tracks.get(&p.id).and_then(|tr| Trajectories::position(tr, tl)) {
                Some((pos, vel)) => {
                    p.pos = [pos[0] + off[0], pos[1] + off[1]];
                    p.vel = vel;
                    p.active = true;
                }
                None => p.active = false,
            }
        }
    }

    /// Advances by `dt` at time `t`. `robot` is the robot's position and
    /// radius, which pedestrians avoid like another person.
    pub fn step(&mut self, t: f64, dt: f64, world: &World, robot: ([f64; 2], f64), rng: &mut ChaCha8Rng) {
        if self.replay.is_some() {
            self.update_replay(t);
            return;
        }
        self.update_groups(t, rng);
        let prm = self.config.params;
        let n = self.peds.len();
        let mut acc = vec![[0.0f64; 2]; n];
        #[allow(clippy::needless_range_loop)] // i indexes peds, acc and the pair loop
        for i in 0..n {
            let p = &self.peds[i];
            let standing = p.group.map(|g| matches!(self.groups[g].phase, GroupPhase::Standing { .. })).unwrap_or(false);
            let (gx, gy) = (p.goal[0] - p.pos[0], p.goal[1] - p.pos[1]);
            let gd = (gx * gx + gy * gy).sqrt();
            // Slow down on arrival so people stop at their goal.
            // Standing members hold their slot gently instead of drifting.
            let v0 = if standing { 0.5 * (gd / 0.5).min(1.0) } else { p.desired_speed * (gd / 1.0).min(1.0) };
            let e = if gd > 1e-6 { [gx / gd, gy / gd] } else { [0.0, 0.0] };
            let mut a = [(v0 * e[0] - p.vel[0]) / prm.relaxation_s, (v0 * e[1] - p.vel[1]) / prm.relaxation_s];
            let heading = {
                let s = (p.vel[0] * p.vel[0] + p.vel[1] * p.vel[1]).sqrt();
                if s > 1e-3 { [p.vel[0] / s, p.vel[1] / s] } else { e }
            };
            let mut push = |other: [f64; 2], r_sum: f64, strength: f64| {
                let (dx, dy) = (p.pos[0] - other[0], p.pos[1] - other[1]);
                let d = (dx * dx + dy * dy).sqrt().max(1e-6);
                if d > 5.0 {
                    return;
                }
                let nx = [dx / d, dy / d];
                let cos_phi = -(nx[0] * heading[0] + nx[1] * heading[1]);
                let w = prm.lambda + (1.0 - prm.lambda) * (1.0 + cos_phi) / 2.0;
                let f = strength * ((r_sum - d) / prm.ped_range_m).exp() * w;
                a[0] += f * nx[0];
                a[1] += f * nx[1];
                // Someone ahead: also step aside to the right (keeps
                // head-on encounters from deadlocking on the line between them).
                if cos_phi > 0.0 {
                    let side = 0.4 * f * cos_phi;
                    a[0] += side * heading[1];
                    a[1] -= side * heading[0];
                }
            };
            for j in 0..n {
                if j == i || !self.peds[j].active {
                    continue;
                }
                let same_group = p.group.is_some() && p.group == self.peds[j].group;
                // Members of a standing group keep a conversational distance.
                let s = if same_group { prm.ped_strength * 0.3 } else { prm.ped_strength };
                push(self.peds[j].pos, 2.0 * PED_RADIUS_M, s);
            }
            push(robot.0, PED_RADIUS_M + robot.1 + 0.3, prm.ped_strength * 2.0);
            for o in &world.obstacles {
                let dc = ((p.pos[0] - o.center[0]).powi(2) + (p.pos[1] - o.center[1]).powi(2)).sqrt();
                if dc - o.bound_radius > 3.0 {
                    continue;
                }
                let (q, d) = o.closest_point_2d(p.pos);
                if d < 3.0 {
                    let (dx, dy) = (p.pos[0] - q[0], p.pos[1] - q[1]);
                    let dn = (dx * dx + dy * dy).sqrt().max(1e-6);
                    let f = prm.wall_strength * ((PED_RADIUS_M - d) / prm.wall_range_m).exp();
                    a[0] += f * dx / dn;
                    a[1] += f * dy / dn;
                }
            }
            acc[i] = a;
        }
        // A world too small (or not finite, rejected by `validate`) pins
        // everyone at the centre rather than panicking in clamp.
        let h = if world.spec.half_extent_m.is_finite() { (world.spec.half_extent_m - 0.5).max(0.0) } else { 0.0 };
        for (p, a) in self.peds.iter_mut().zip(&acc) {
            p.vel[0] += a[0] * dt;
            p.vel[1] += a[1] * dt;
            let s = (p.vel[0] * p.vel[0] + p.vel[1] * p.vel[1]).sqrt();
            let vmax = p.desired_speed * prm.max_speed_factor;
            if s > vmax {
                p.vel = [p.vel[0] / s * vmax, p.vel[1] / s * vmax];
            }
            p.pos[0] = (p.pos[0] + p.vel[0] * dt).clamp(-h, h);
            p.pos[1] = (p.pos[1] + p.vel[1] * dt).clamp(-h, h);
            // Never inside an obstacle: push back out to its surface.
            for o in &world.obstacles {
                let (q, d) = o.closest_point_2d(p.pos);
                if d < PED_RADIUS_M {
                    let (dx, dy) = (p.pos[0] - q[0], p.pos[1] - q[1]);
                    let dn = (dx * dx + dy * dy).sqrt();
                    if dn > 1e-6 {
                        p.pos = [q[0] + dx / dn * PED_RADIUS_M, q[1] + dy / dn * PED_RADIUS_M];
                    } else {
                        // Centre exactly on the surface or inside: move away from the centre.
                        let (cx, cy) = (p.pos[0] - o.center[0], p.pos[1] - o.center[1]);
                        let cn = (cx * cx + cy * cy).sqrt().max(1e-6);
                        p.pos = [o.center[0] + cx / cn * (o.bound_radius + PED_RADIUS_M), o.center[1] + cy / cn * (o.bound_radius + PED_RADIUS_M)];
                    }
                }
            }
        }
        // Singles (and walking group members) pick a new goal on arrival,
        // or when stuck: the force model has no route planning, so a wall
        // between a person and the goal is a local minimum to walk away from.
        for i in 0..n {
            let walking = self.peds[i].group.map(|g| matches!(self.groups[g].phase, GroupPhase::Walking { .. })).unwrap_or(true);
            let p = &mut self.peds[i];
            let to_goal = (p.pos[0] - p.goal[0]).hypot(p.pos[1] - p.goal[1]);
            let speed = p.vel[0].hypot(p.vel[1]);
            p.stuck_s = if walking && to_goal > 1.5 && speed < 0.2 { p.stuck_s + dt } else { 0.0 };
            if walking && (to_goal < 1.0 || p.stuck_s > 4.0) {
                p.stuck_s = 0.0;
                p.goal = jitter_pick(rng, &self.path_points, 2.0);
            }
        }
    }

    fn update_groups(&mut self, t: f64, rng: &mut ChaCha8Rng) {
        for gi in 0..self.groups.len() {
            let phase = self.groups[gi].phase;
            let members = self.groups[gi].members.clone();
            let next = match phase {
                GroupPhase::Walking { until } if t >= until => {
                    let meet = jitter_pick(rng, &self.path_points, 3.0);
                    // Each member heads for a slot around the meeting point,
                    // close enough to break distancing rules.
                    for (k, m) in members.iter().enumerate() {
                        let a = k as f64 / members.len() as f64 * std::f64::consts::TAU;
                        self.peds[*m].goal = [meet[0] + 0.45 * a.cos(), meet[1] + 0.45 * a.sin()];
                    }
                    Some(GroupPhase::Gathering { meet, give_up: t + 90.0 })
                }
                GroupPhase::Gathering { give_up, .. } if t >= give_up => {
                    // Could not all get there (a wall in the way): walk on.
                    for m in &members {
                        self.peds[*m].goal = jitter_pick(rng, &self.path_points, 2.0);
                    }
                    Some(GroupPhase::Walking { until: t + rand_range(rng, self.config.walk_s) })
                }
                GroupPhase::Gathering { meet, .. } => {
                    let arrived = members.iter().all(|m| {
                        let p = &self.peds[*m];
                        (p.pos[0] - p.goal[0]).hypot(p.pos[1] - p.goal[1]) < 0.8
                    });
                    arrived.then(|| GroupPhase::Standing { meet, until: t + rand_range(rng, self.config.stand_s) })
                }
                GroupPhase::Standing { until, .. } if t >= until => {
                    for m in &members {
                        self.peds[*m].goal = jitter_pick(rng, &self.path_points, 2.0);
                    }
                    Some(GroupPhase::Walking { until: t + rand_range(rng, self.config.walk_s) })
                }
                _ => None,
            };
            if let Some(p) = next {
                self.groups[gi].phase = p;
            }
        }
    }
}
