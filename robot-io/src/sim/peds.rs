//! Pedestrians: Helbing's social-force model with goals on the campus
//! paths and groups that gather, stand close together and scatter; or a
//! replay of real ETH/UCY trajectories placed into the world.

use std::collections::BTreeMap;
use std::path::Path;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::compliance::{self, ComplianceConfig, CueResponse};
use super::hotspots::{self, HotSpot, HotSpotSchedule};
use super::world::World;
use crate::error::{Result, RobotIoError};
use crate::laikago::in_range;

/// Nominal body radius and height: replayed pedestrians and test fixtures
/// have them; simulated ones draw their own from `CrowdConfig`.
pub const PED_RADIUS_M: f64 = 0.25;
pub const PED_HEIGHT_M: f64 = 1.7;
/// Beyond this centre distance pedestrians exert no force on each other
/// (nor the robot on them), metres.
pub const INTERACTION_RANGE_M: f64 = 5.0;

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

/// What a group is doing (times in seconds of simulated time).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "phase", rename_all = "snake_case")]
pub enum GroupPhase {
    /// Members walk to their own goals until `until`.
    Walking { until: f64 },
    /// Members walk to the meeting point (giving up at `give_up`).
    Gathering { meet: [f64; 2], give_up: f64 },
    /// Members stand at the meeting point until `until` (the standing time
    /// drawn when they met; a cue may end it earlier).
    Standing { meet: [f64; 2], until: f64 },
    /// Members walk off to separate goals after answering the cue, then
    /// behave as walking until `until`.
    Dispersing { until: f64 },
}

impl GroupPhase {
    /// Members head for their own goals (walking or dispersing).
    pub fn is_walking(&self) -> bool {
        matches!(self, Self::Walking { .. } | Self::Dispersing { .. })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    pub id: u32,
    /// Indices into the crowd's pedestrians (equal to their ids when simulated).
    pub members: Vec<usize>,
    pub phase: GroupPhase,
    /// When the current standing episode began, seconds; `None` unless standing.
    pub standing_since_s: Option<f64>,
    /// The group's answer to the cues it heard while standing now.
    pub cue: Option<CueResponse>,
}

impl Group {
    /// The meeting point while gathering or standing, world frame.
    pub fn meeting_point(&self) -> Option<[f64; 2]> {
        match self.phase {
            GroupPhase::Gathering { meet, .. } | GroupPhase::Standing { meet, .. } => Some(meet),
            _ => None,
        }
    }

    pub fn is_standing(&self) -> bool {
        matches!(self.phase, GroupPhase::Standing { .. })
    }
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
    /// Standing height, metres (the LiDAR capsule's and the camera box's top).
    pub height_m: f64,
    /// Body radius, metres: collisions, forces, clearance, the LiDAR capsule.
    pub radius_m: f64,
}

impl Pedestrian {
    /// A single pedestrian standing at `pos` (its own goal) with the nominal body.
    pub fn at(id: u32, pos: [f64; 2]) -> Self {
        Self { id, pos, vel: [0.0; 2], goal: pos, desired_speed: 1.2, group: None, active: true, stuck_s: 0.0, height_m: PED_HEIGHT_M, radius_m: PED_RADIUS_M }
    }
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
    /// Heights and body radii, metres, drawn uniformly per pedestrian.
    pub height_m: [f64; 2],
    pub radius_m: [f64; 2],
    /// Where groups gather. Unset: the open squares of the built-in campus
    /// when the world is the built-in campus, otherwise a 3 m disc around
    /// every path point of the world; empty: near any path point.
    pub hot_spots: Option<Vec<HotSpot>>,
    /// How many hot spots are active at once (at most as many as there are).
    pub active_hot_spots: usize,
    /// Seconds between redraws of the active hot spots.
    pub hot_spot_switch_s: [f64; 2],
    /// Share of the groups already standing at a hot spot when the run
    /// starts (a campus in the middle of its day), for part of a standing time.
    pub initial_standing_fraction: f64,
    /// Seconds a gathering group tries to meet before it gives up.
    pub gather_timeout_s: f64,
    /// How groups answer the voice cue.
    pub compliance: ComplianceConfig,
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
            stand_s: [30.0, 240.0],
            height_m: [1.50, 1.95],
            radius_m: [0.20, 0.30],
            hot_spots: None,
            active_hot_spots: 3,
            hot_spot_switch_s: [180.0, 420.0],
            initial_standing_fraction: 0.5,
            gather_timeout_s: 120.0,
            compliance: ComplianceConfig::default(),
            params: SocialForceParams::default(),
            replay: None,
            replay_offset: [-8.0, -6.0],
        }
    }
}

/// Most pedestrians a scenario may ask for (the force model is O(n^2) per step).
pub const MAX_PEDESTRIANS: usize = 10_000;

/// A `[lo, hi]` range: finite, `0 <= lo <= hi <= max`.
pub(crate) fn check_range(field: &str, r: [f64; 2], max: f64) -> std::result::Result<(), String> {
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
    /// The hot spots in force in `world` (see `hot_spots`).
    pub fn hot_spots_in(&self, world: &super::world::WorldSpec) -> Vec<HotSpot> {
        match &self.hot_spots {
            Some(spots) => spots.clone(),
            None if *world == super::world::default_campus() => hotspots::campus_hot_spots(),
            None => world.path_points.iter().map(|p| HotSpot { center: *p, radius_m: 3.0 }).collect(),
        }
    }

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
        check_range("crowd.hot_spot_switch_s", self.hot_spot_switch_s, 1e6)?;
        check_range("crowd.height_m", self.height_m, 3.0)?;
        check_range("crowd.radius_m", self.radius_m, 1.0)?;
        if self.height_m[0] < 0.5 {
            return Err(format!("crowd.height_m: lower bound {} is below 0.5 m", self.height_m[0]));
        }
        if self.radius_m[0] < 0.05 {
            return Err(format!("crowd.radius_m: lower bound {} is below 0.05 m", self.radius_m[0]));
        }
        in_range("crowd.gather_timeout_s", self.gather_timeout_s, 1.0, 1e6)?;
        in_range("crowd.initial_standing_fraction", self.initial_standing_fraction, 0.0, 1.0)?;
        if self.active_hot_spots == 0 || self.active_hot_spots > 1000 {
            return Err(format!("crowd.active_hot_spots: {} must be in 1..=1000", self.active_hot_spots));
        }
        if let Some(spots) = &self.hot_spots {
            hotspots::validate(spots)?;
        }
        self.compliance.validate()?;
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
    /// The hot spots in force (`CrowdConfig::hot_spots_in`).
    pub spots: Vec<HotSpot>,
    /// Which of them are active now.
    pub hot_spots: HotSpotSchedule,
    replay: Option<Trajectories>,
    path_points: Vec<[f64; 2]>,
}

/// A uniform sample of `[lo, hi)`; a range that is empty or not finite
/// (rejected by `validate`) gives its lower bound, or 0, never a panic.
pub(crate) fn rand_range(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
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
        let spots = config.hot_spots_in(&world.spec);
        let hot_spots = HotSpotSchedule::new(spots.len(), config.active_hot_spots, config.hot_spot_switch_s, rng);
        if let Some(name) = &config.replay {
            let traj = Trajectories::load(&resolve_replay(name))?;
            let peds = traj.tracks.keys().map(|id| Pedestrian { active: false, desired_speed: 0.0, ..Pedestrian::at(*id, [0.0; 2]) }).collect();
            let mut c = Self { config, peds, groups: Vec::new(), spots, hot_spots, replay: Some(traj), path_points };
            c.update_replay(0.0);
            return Ok(c);
        }
        let peds = (0..config.count).map(|i| spawn(i as u32, &config, world, &path_points, rng)).collect();
        let mut c = Self { config, peds, groups: Vec::new(), spots, hot_spots, replay: None, path_points };
        c.form_groups(rng);
        c.start_some_standing(world, rng);
        Ok(c)
    }

    /// The first `group_fraction` of the pedestrians in groups of
    /// `group_size`, each walking for a while before its first meeting.
    fn form_groups(&mut self, rng: &mut ChaCha8Rng) {
        let cfg = &self.config;
        let grouped = (cfg.count as f64 * cfg.group_fraction.clamp(0.0, 1.0)) as usize;
        let mut i = 0;
        while i + 1 < grouped {
            let lo = cfg.group_size[0].max(2);
            let n = rng.gen_range(lo..=cfg.group_size[1].max(lo)).min(grouped - i);
            if n < 2 {
                break;
            }
            let members: Vec<usize> = (i..i + n).collect();
            for m in &members {
                self.peds[*m].group = Some(self.groups.len());
            }
            let until = rand_range(rng, cfg.walk_s) * rng.gen_range(0.1..1.0);
            self.groups.push(Group { id: self.groups.len() as u32, members, phase: GroupPhase::Walking { until }, standing_since_s: None, cue: None });
            i += n;
        }
    }

    /// `initial_standing_fraction` of the groups stand at an active hot
    /// spot at time zero, members in their slots, for a part of a standing time.
    fn start_some_standing(&mut self, world: &World, rng: &mut ChaCha8Rng) {
        for gi in 0..self.groups.len() {
            if rng.gen::<f64>() >= self.config.initial_standing_fraction {
                continue;
            }
            let GroupPhase::Gathering { meet, .. } = self.start_gathering(gi, 0.0, world, rng) else { continue };
            for m in &self.groups[gi].members {
                if let Some(p) = self.peds.get_mut(*m) {
                    p.pos = p.goal;
                }
            }
            let until = rand_range(rng, self.config.stand_s) * rng.gen_range(0.1..1.0);
            let g = &mut self.groups[gi];
            (g.phase, g.standing_since_s) = (GroupPhase::Standing { meet, until }, Some(0.0));
        }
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
    /// radius, which pedestrians avoid like another person; `None` when
    /// the world has no robot in it.
    pub fn step(&mut self, t: f64, dt: f64, world: &World, robot: Option<([f64; 2], f64)>, rng: &mut ChaCha8Rng) {
        if self.replay.is_some() {
            self.update_replay(t);
            return;
        }
        self.update_groups(t, world, rng);
        let acc: Vec<[f64; 2]> = (0..self.peds.len()).map(|i| self.acceleration(i, world, robot)).collect();
        self.integrate(&acc, dt, world);
        self.renew_goals(dt, rng);
    }

    /// The social force on pedestrian `i`: its goal, the others, the robot
    /// and the walls.
    fn acceleration(&self, i: usize, world: &World, robot: Option<([f64; 2], f64)>) -> [f64; 2] {
        let prm = self.config.params;
        let p = &self.peds[i];
        let standing = p.group.and_then(|g| self.groups.get(g)).is_some_and(Group::is_standing);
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
            if d > INTERACTION_RANGE_M {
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
        for (j, q) in self.peds.iter().enumerate() {
            if j == i || !q.active {
                continue;
            }
            let same_group = p.group.is_some() && p.group == q.group;
            // Members of a group keep a conversational distance.
            let s = if same_group { prm.ped_strength * 0.3 } else { prm.ped_strength };
            push(q.pos, p.radius_m + q.radius_m, s);
        }
        if let Some((rp, rr)) = robot {
            push(rp, p.radius_m + rr + 0.3, prm.ped_strength * 2.0);
        }
        for o in &world.obstacles {
            let dc = ((p.pos[0] - o.center[0]).powi(2) + (p.pos[1] - o.center[1]).powi(2)).sqrt();
            if dc - o.bound_radius > 3.0 {
                continue;
            }
            let (q, d) = o.closest_point_2d(p.pos);
            if d < 3.0 {
                let (dx, dy) = (p.pos[0] - q[0], p.pos[1] - q[1]);
                let dn = (dx * dx + dy * dy).sqrt().max(1e-6);
                let f = prm.wall_strength * ((p.radius_m - d) / prm.wall_range_m).exp();
                a[0] += f * dx / dn;
                a[1] += f * dy / dn;
            }
        }
        a
    }

    /// Velocities and positions from the forces, kept inside the world and
    /// out of every obstacle.
    fn integrate(&mut self, acc: &[[f64; 2]], dt: f64, world: &World) {
        let prm = self.config.params;
        // A world too small (or not finite, rejected by `validate`) pins
        // everyone at the centre rather than panicking in clamp.
        let h = if world.spec.half_extent_m.is_finite() { (world.spec.half_extent_m - 0.5).max(0.0) } else { 0.0 };
        for (p, a) in self.peds.iter_mut().zip(acc) {
            p.vel[0] += a[0] * dt;
            p.vel[1] += a[1] * dt;
            let s = (p.vel[0] * p.vel[0] + p.vel[1] * p.vel[1]).sqrt();
            let vmax = p.desired_speed * prm.max_speed_factor;
            if s > vmax {
                p.vel = [p.vel[0] / s * vmax, p.vel[1] / s * vmax];
            }
            p.pos[0] = (p.pos[0] + p.vel[0] * dt).clamp(-h, h);
            p.pos[1] = (p.pos[1] + p.vel[1] * dt).clamp(-h, h);
            push_out_of_obstacles(p, world);
        }
    }

    /// Singles (and walking group members) pick a new goal on arrival,
    /// or when stuck: the force model has no route planning, so a wall
    /// between a person and the goal is a local minimum to walk away from.
    fn renew_goals(&mut self, dt: f64, rng: &mut ChaCha8Rng) {
        for i in 0..self.peds.len() {
            let walking = self.peds[i].group.and_then(|g| self.groups.get(g)).is_none_or(|g| g.phase.is_walking());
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

    /// The voice cue plays at `t` with the robot at `robot_xy`: every
    /// standing group whose nearest member is within the audible range
    /// answers it (`compliance::answer`).
    /// Returns the ids of the groups that heard it now.
    pub fn hear_cue(&mut self, t: f64, robot_xy: [f64; 2], rng: &mut ChaCha8Rng) -> Vec<u32> {
        let cfg = self.config.compliance;
        let mut heard = Vec::new();
        for g in &mut self.groups {
            if !g.is_standing() {
                continue;
            }
            let nearest = g.members.iter().filter_map(|m| self.peds.get(*m)).map(|p| (p.pos[0] - robot_xy[0]).hypot(p.pos[1] - robot_xy[1])).fold(f64::INFINITY, f64::min);
            if nearest <= cfg.audible_range_m {
                if let Some(a) = compliance::answer(&cfg, t, g.cue, rng) {
                    g.cue = Some(a);
                    heard.push(g.id);
                }
            }
        }
        heard
    }

    fn update_groups(&mut self, t: f64, world: &World, rng: &mut ChaCha8Rng) {
        let cfg = &self.config;
        self.hot_spots.update(t, self.spots.len(), cfg.active_hot_spots, cfg.hot_spot_switch_s, rng);
        for gi in 0..self.groups.len() {
            let g = &self.groups[gi];
            let next = match g.phase {
                GroupPhase::Walking { until } | GroupPhase::Dispersing { until } if t >= until => Some(self.start_gathering(gi, t, world, rng)),
                GroupPhase::Gathering { give_up, .. } if t >= give_up => {
                    // Could not all get there (a wall in the way): walk on.
                    self.send_members_off(gi, None, rng);
                    Some(GroupPhase::Walking { until: t + rand_range(rng, self.config.walk_s) })
                }
                GroupPhase::Gathering { meet, .. } => {
                    let arrived = g.members.iter().filter_map(|m| self.peds.get(*m)).all(|p| (p.pos[0] - p.goal[0]).hypot(p.pos[1] - p.goal[1]) < 0.8);
                    arrived.then(|| GroupPhase::Standing { meet, until: t + rand_range(rng, self.config.stand_s) })
                }
                GroupPhase::Standing { meet, .. } if g.cue.is_some_and(|c| c.complies && t >= c.disperse_at_s) => {
                    self.send_members_off(gi, Some(meet), rng);
                    Some(GroupPhase::Dispersing { until: t + rand_range(rng, self.config.walk_s) })
                }
                GroupPhase::Standing { until, .. } if t >= until => {
                    self.send_members_off(gi, None, rng);
                    Some(GroupPhase::Walking { until: t + rand_range(rng, self.config.walk_s) })
                }
                _ => None,
            };
            if let Some(p) = next {
                let g = &mut self.groups[gi];
                g.phase = p;
                g.standing_since_s = matches!(p, GroupPhase::Standing { .. }).then_some(t);
                g.cue = None;
            }
        }
    }

    /// A meeting point in an active hot spot (or near a path point when
    /// none is configured), and each member a slot around it, close enough
    /// to break distancing rules.
    fn start_gathering(&mut self, gi: usize, t: f64, world: &World, rng: &mut ChaCha8Rng) -> GroupPhase {
        let meet = hotspots::meeting_point(&self.spots, &self.hot_spots, world, rng).unwrap_or_else(|| jitter_pick(rng, &self.path_points, 3.0));
        let members = &self.groups[gi].members;
        let n = members.len().max(1) as f64;
        // Neighbours on the ring stay about 0.7 m apart for large groups.
        let slot_r = 0.45f64.max(0.35 / (std::f64::consts::PI / n).sin());
        for (k, m) in members.iter().enumerate() {
            let a = k as f64 / n * std::f64::consts::TAU;
            if let Some(p) = self.peds.get_mut(*m) {
                p.goal = [meet[0] + slot_r * a.cos(), meet[1] + slot_r * a.sin()];
            }
        }
        GroupPhase::Gathering { meet, give_up: t + self.config.gather_timeout_s }
    }

    /// Every member a goal of its own; leaving `from` (a dispersal), the
    /// members take different path points away from it.
    fn send_members_off(&mut self, gi: usize, from: Option<[f64; 2]>, rng: &mut ChaCha8Rng) {
        let members = self.groups[gi].members.clone();
        let Some(meet) = from else {
            for m in &members {
                let goal = jitter_pick(rng, &self.path_points, 2.0);
                if let Some(p) = self.peds.get_mut(*m) {
                    p.goal = goal;
                }
            }
            return;
        };
        let far: Vec<[f64; 2]> = self.path_points.iter().copied().filter(|q| (q[0] - meet[0]).hypot(q[1] - meet[1]) > 8.0).collect();
        let mut pool = if far.is_empty() { self.path_points.clone() } else { far };
        for (k, m) in members.iter().enumerate() {
            // Without replacement while the pool lasts: separate goals.
            let left = pool.len() - k.min(pool.len());
            let goal = if left > 0 {
                let j = k + rng.gen_range(0..left);
                pool.swap(k, j);
                jitter(rng, pool[k], 1.0)
            } else {
                jitter_pick(rng, &pool, 2.0)
            };
            if let Some(p) = self.peds.get_mut(*m) {
                p.goal = goal;
            }
        }
    }
}

/// A new simulated pedestrian near a path point, in free space, with a
/// body of its own.
fn spawn(id: u32, cfg: &CrowdConfig, world: &World, path_points: &[[f64; 2]], rng: &mut ChaCha8Rng) -> Pedestrian {
    let mut pos = jitter_pick(rng, path_points, 4.0);
    for _ in 0..20 {
        if world.clearance(pos) > 0.5 {
            break;
        }
        pos = jitter_pick(rng, path_points, 4.0);
    }
    let goal = jitter_pick(rng, path_points, 2.0);
    let desired_speed = rng.gen_range(1.0..1.5);
    let height_m = rand_range(rng, cfg.height_m);
    let radius_m = rand_range(rng, cfg.radius_m);
    Pedestrian { id, pos, vel: [0.0; 2], goal, desired_speed, group: None, active: true, stuck_s: 0.0, height_m, radius_m }
}

/// Never inside an obstacle: pushed back out to its surface.
fn push_out_of_obstacles(p: &mut Pedestrian, world: &World) {
    let r = p.radius_m;
    for o in &world.obstacles {
        let (q, d) = o.closest_point_2d(p.pos);
        if d < r {
            let (dx, dy) = (p.pos[0] - q[0], p.pos[1] - q[1]);
            let dn = (dx * dx + dy * dy).sqrt();
            if dn > 1e-6 {
                p.pos = [q[0] + dx / dn * r, q[1] + dy / dn * r];
            } else {
                // Centre exactly on the surface or inside: move away from the centre.
                let (cx, cy) = (p.pos[0] - o.center[0], p.pos[1] - o.center[1]);
                let cn = (cx * cx + cy * cy).sqrt().max(1e-6);
                p.pos = [o.center[0] + cx / cn * (o.bound_radius + r), o.center[1] + cy / cn * (o.bound_radius + r)];
            }
        }
    }
}
