//! CrowdMove as the control loop's local planner. The loop's
//! `LocalPlanner::command` carries the pose and the path but not the scan,
//! so the owner hands every new 2-D scan (from the localisation crate's
//! `scan2d`) to [`CrowdMovePlanner::observe_scan`] first. The policy decides
//! once per [`POLICY_DT_S`] as it was trained, holding its command in
//! between; until three scans have arrived (or if inference fails) it
//! falls back to turn-then-go toward the path.

use sheepdog_localization::scan2d::Scan2d;
use sheepdog_mission::stages::{stand, LocalPlanner, TurnThenGo};
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

use crate::geometry::{norm, sub, wrap_angle, V2};
use crate::inference::EnginePolicy;
use crate::policy::{BEAMS, STACK};
use crate::scan::{normalise, ScanConfig};
use crate::world::POLICY_DT_S;

pub struct CrowdMovePlanner {
    policy: EnginePolicy,
    scan: ScanConfig,
    /// Normalised scans, oldest first, one per policy step.
    history: Vec<Vec<f32>>,
    latest: Option<Vec<f32>>,
    last_decision_s: f64,
    last: Option<VelocityCommand>,
    /// The sub-goal is the path point this far along the path, metres.
    pub lookahead_m: f64,
    fallback: TurnThenGo,
}

impl CrowdMovePlanner {
    pub fn new(policy: EnginePolicy) -> Self {
        Self { policy, scan: ScanConfig::default(), history: Vec::new(), latest: None, last_decision_s: f64::NEG_INFINITY, last: None, lookahead_m: 3.0, fallback: TurnThenGo::default() }
    }

    /// Takes the newest 2-D scan (robot frame).
    pub fn observe_scan(&mut self, scan: &Scan2d) {
        self.latest = Some(resample(scan, &self.scan));
    }

    fn decide(&mut self, pose: Pose2, path: &[[f64; 2]], speed_mps: f64, now: f64) -> Option<VelocityCommand> {
        let latest = self.latest.clone()?;
        self.history.push(latest);
        if self.history.len() > STACK {
            self.history.remove(0);
        }
        if self.history.len() < STACK {
            return None;
        }
        let goal = lookahead(path, [pose.x, pose.y], self.lookahead_m)?;
        let d = sub(goal, [pose.x, pose.y]);
        let (v, w) = self.last.map_or((0.0, 0.0), |c| (c.forward, c.yaw_rate));
        let aux = [norm(d).min(crate::controller::GOAL_CLIP_M) as f32, wrap_angle(d[1].atan2(d[0]) - pose.yaw) as f32, v as f32, w as f32];
        let scans: Vec<f32> = self.history.concat();
        match self.policy.infer(&scans, &aux) {
            Ok(a) => a.first().map(|a| VelocityCommand { stamp: now, forward: (a[0] as f64).min(speed_mps.max(0.0)), side: 0.0, yaw_rate: a[1] as f64, mode: RobotMode::Walk, body_height: 0.0 }),
            Err(e) => {
                tracing::warn!("crowdmove inference failed: {e}; turn-then-go this step");
                None
            }
        }
    }
}

impl LocalPlanner for CrowdMovePlanner {
    fn command(&mut self, pose: Pose2, path: &[[f64; 2]], speed_mps: f64, now: f64) -> VelocityCommand {
        if path.is_empty() {
            self.last = None;
            return stand(now);
        }
        if now - self.last_decision_s < POLICY_DT_S - 1e-6 {
            if let Some(c) = self.last {
                return VelocityCommand { stamp: now, ..c };
            }
        }
        self.last_decision_s = now;
        let cmd = self.decide(pose, path, speed_mps, now).unwrap_or_else(|| self.fallback.command(pose, path, speed_mps, now));
        self.last = Some(cmd);
        cmd
    }
}

/// The point `ahead_m` along `path` from its point nearest `from` (the
/// path's end if it is shorter).
pub fn lookahead(path: &[[f64; 2]], from: V2, ahead_m: f64) -> Option<V2> {
    let nearest = path.iter().enumerate().min_by(|a, b| norm(sub(*a.1, from)).total_cmp(&norm(sub(*b.1, from))))?.0;
    let mut left = ahead_m;
    for pair in path[nearest..].windows(2) {
        let seg = norm(sub(pair[1], pair[0]));
        if seg >= left && seg > 1e-9 {
            let t = left / seg;
            return Some([pair[0][0] + t * (pair[1][0] - pair[0][0]), pair[0][1] + t * (pair[1][1] - pair[0][1])]);
        }
        left -= seg;
    }
    path.last().copied()
}

/// Any 2-D scan resampled to the policy's beams: each policy beam takes the
/// nearest return among the source beams in its bin; a bin with no source
/// beam (a coarser scan) takes the source beam at its centre.
pub fn resample(scan: &Scan2d, cfg: &ScanConfig) -> Vec<f32> {
    let inc = cfg.increment();
    let mut ranges = vec![f64::NAN; cfg.beams];
    for (i, &r) in scan.ranges_m.iter().enumerate() {
        let a = (scan.angle_of(i) as f64 - cfg.angle_min_rad).rem_euclid(std::f64::consts::TAU);
        let k = (a / inc) as usize;
        if k < cfg.beams {
            let r = if r.is_nan() { f64::INFINITY } else { r as f64 };
            ranges[k] = if ranges[k].is_nan() { r } else { ranges[k].min(r) };
        }
    }
    if !scan.ranges_m.is_empty() {
        for (k, r) in ranges.iter_mut().enumerate() {
            if r.is_nan() {
                let a = cfg.angle_min_rad + (k as f64 + 0.5) * inc;
                *r = scan.ranges_m.get(scan.beam_of(a as f32)).map_or(f64::INFINITY, |&x| x as f64);
            }
        }
    }
    debug_assert_eq!(ranges.len(), BEAMS);
    normalise(&ranges, cfg.range_max_m)
}
