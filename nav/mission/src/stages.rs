//! The replaceable stages of the loop, each behind a small trait, with the
//! simplest honest implementation of each: odometry until the NDT localiser
//! replaces it, a waypoint patrol until crowd-aware routing does, a
//! straight line until the lattice planner does, turn-then-go until
//! CrowdMove does.

use serde::{Deserialize, Serialize};
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::{Pose2, RobotMode, VelocityCommand};

/// The robot's pose estimate and how much to trust it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    pub pose_world_from_robot: Pose2,
    pub stamp: f64,
    /// False while the localiser has no usable estimate (no state yet, lost).
    pub healthy: bool,
}

/// Where the robot is. `people_world`: where the perception saw people at
/// its last cycle (their returns are not the map's, a scan matcher drops them).
pub trait Localiser {
    fn update(&mut self, obs: &Observations, people_world: &[[f64; 2]]) -> PoseEstimate;
    /// What the localiser did so far (sweeps matched, divergences, time per sweep).
    fn report(&self) -> LocaliserReport {
        LocaliserReport { kind: "odometry".into(), ..Default::default() }
    }
}

/// A localiser's account of its run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LocaliserReport {
    /// "odometry" or "ndt".
    pub kind: String,
    /// The scorer's backend ("cpu", "gpu"), for a scan matcher.
    pub backend: String,
    pub sweeps: u64,
    /// Sweeps whose match was taken.
    pub matched: u64,
    /// Sweeps whose match was refused (not converged, low NVTL, a jump against odometry).
    pub divergences: u64,
    /// Wall time of each sweep's matching, milliseconds.
    pub ms_per_scan: Vec<f64>,
}

impl LocaliserReport {
    /// The q-quantile (0..=1) of the per-sweep time, nearest rank; None without sweeps.
    pub fn ms_quantile(&self, q: f64) -> Option<f64> {
        let mut v = self.ms_per_scan.clone();
        v.sort_by(f64::total_cmp);
        let last = v.len().checked_sub(1)?;
        v.get(((q.clamp(0.0, 1.0) * last as f64).round() as usize).min(last)).copied()
    }
}

/// Dead reckoning from the Laikago's own odometry and a known start pose.
pub struct OdometryLocaliser {
    start_world: Pose2,
    latest: PoseEstimate,
}

impl OdometryLocaliser {
    pub fn new(start_world: Pose2) -> Self {
        Self { start_world, latest: PoseEstimate { pose_world_from_robot: start_world, stamp: 0.0, healthy: false } }
    }
}

/// `a` composed with `b` (b expressed in a's frame).
pub fn compose(a: Pose2, b: Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    Pose2 { x: a.x + c * b.x - s * b.y, y: a.y + s * b.x + c * b.y, yaw: a.yaw + b.yaw }
}

impl Localiser for OdometryLocaliser {
    fn update(&mut self, obs: &Observations, _people_world: &[[f64; 2]]) -> PoseEstimate {
        if let Some(s) = &obs.state {
            self.latest = PoseEstimate { pose_world_from_robot: compose(self.start_world, s.pose_odom_from_robot), stamp: obs.time_s, healthy: true };
        }
        self.latest
    }
}

/// What the mission asks for this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Directive {
    /// Go to a world point at up to this speed.
    GoTo { target_world: [f64; 2], speed_mps: f64 },
    /// Stay where you are.
    Hold,
}

/// What the perception cycle tells the mission: the crowd graph's crowds,
/// the people (tracks) in the world frame and their measured velocities.
#[derive(Debug, Clone, Copy)]
pub struct CrowdView<'a> {
    pub now_s: f64,
    pub crowds: &'a [sheepdog_perception::social_graph::Crowd],
    pub people: &'a [sheepdog_perception::social_graph::Person],
    /// (track ID, velocity in the world frame, m/s).
    pub velocities_world: &'a [(u64, [f64; 2])],
}

/// What the robot is for, one decision per step.
pub trait Mission {
    fn decide(&mut self, pose: &PoseEstimate, now: f64) -> Directive;
    /// A one-line state for logs and reports.
    fn state(&self) -> String;
    /// Each perception cycle's crowds and tracks.
    fn perceive(&mut self, _view: &CrowdView<'_>) {}
    /// A voice cue was given (robot position at the time, world frame).
    fn on_cue(&mut self, _cue: &crate::voice::CueRecord, _robot_world: [f64; 2]) {}
    /// Each step: whether the safety layer holds the robot stopped.
    fn on_safety(&mut self, _stopped: bool, _now_s: f64) {}
    /// The mission's account of its run (states, decisions), if it keeps one.
    fn record(&self) -> Option<crate::mission::MissionRecord> {
        None
    }
    /// Every decision taken so far, in order (for the recording; cheap).
    fn decisions(&self) -> &[crate::mission::Decision] {
        &[]
    }
}

/// Visit the scenario's waypoints in a loop.
pub struct WaypointPatrol {
    waypoints: Vec<[f64; 2]>,
    next: usize,
    pub reach_radius_m: f64,
    pub speed_mps: f64,
    pub reached: u64,
}

impl WaypointPatrol {
    pub fn new(waypoints: Vec<[f64; 2]>, speed_mps: f64) -> Self {
        Self { waypoints, next: 0, reach_radius_m: 1.0, speed_mps, reached: 0 }
    }
}

impl Mission for WaypointPatrol {
    fn decide(&mut self, pose: &PoseEstimate, _now: f64) -> Directive {
        if self.waypoints.is_empty() || !pose.healthy {
            return Directive::Hold;
        }
        let p = pose.pose_world_from_robot;
        let target = self.waypoints[self.next % self.waypoints.len()];
        if (target[0] - p.x).hypot(target[1] - p.y) < self.reach_radius_m {
            self.next = (self.next + 1) % self.waypoints.len();
            self.reached += 1;
        }
        Directive::GoTo { target_world: self.waypoints[self.next], speed_mps: self.speed_mps }
    }

    fn state(&self) -> String {
        format!("patrol: waypoint {} of {}, {} reached", self.next + 1, self.waypoints.len(), self.reached)
    }
}

/// Stand still (evaluations of the perception from a fixed spot).
pub struct HoldPosition;

impl Mission for HoldPosition {
    fn decide(&mut self, _pose: &PoseEstimate, _now: f64) -> Directive {
        Directive::Hold
    }
    fn state(&self) -> String {
        "hold".into()
    }
}

/// A path through the world from the robot to the mission's target.
pub trait GlobalPlanner {
    fn plan(&mut self, from: Pose2, target_world: [f64; 2]) -> Vec<[f64; 2]>;
    /// Every step: the time, the pose estimate, the people the perception
    /// saw (world frame) and, when one arrived, the sweep in the robot frame
    /// (a planner that keeps a map updates it here).
    fn observe(&mut self, _sweep_robot: Option<&[[f32; 3]]>, _pose: Pose2, _people_world: &[[f64; 2]], _now_s: f64) {}
    /// The latest path planned (for the picture).
    fn current_path(&self) -> &[[f64; 2]] {
        &[]
    }
    /// The version of the map this planner plans on (None: it keeps no
    /// map); it changes whenever the map does, so that a recorder writes the
    /// map only then.
    fn map_version(&self) -> Option<u64> {
        None
    }
    /// The map this planner plans on, as it stands now.
    fn map_grid(&self) -> Option<sheepdog_localization::OccupancyGrid> {
        None
    }
    fn report(&self) -> GlobalPlannerReport {
        GlobalPlannerReport { kind: "straight".into(), ..Default::default() }
    }
}

/// What the global planner did over the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GlobalPlannerReport {
    pub kind: String,
    pub plans: u64,
    /// Re-plans because the cost map changed under the path.
    pub replans_grid: u64,
    /// Re-plans because the robot strayed from the path.
    pub replans_stray: u64,
    pub failures: u64,
    pub cost_map_rebuilds: u64,
    /// Wall time of each plan, milliseconds.
    pub plan_ms: Vec<f64>,
}


/// The segment to the target.
pub struct StraightLine;

impl GlobalPlanner for StraightLine {
    fn plan(&mut self, from: Pose2, target_world: [f64; 2]) -> Vec<[f64; 2]> {
        vec![[from.x, from.y], target_world]
    }
}

/// The velocity that follows the path this step.
pub trait LocalPlanner {
    fn command(&mut self, pose: Pose2, path: &[[f64; 2]], speed_mps: f64, now: f64) -> VelocityCommand;
}

/// Turn toward the path's end and walk when roughly facing it.
pub struct TurnThenGo {
    /// Heading error beyond which the robot turns in place, radians.
    pub turn_in_place_rad: f64,
    /// Proportional gain on the heading error, 1/s.
    pub yaw_gain: f64,
}

impl Default for TurnThenGo {
    fn default() -> Self {
        Self { turn_in_place_rad: 0.8, yaw_gain: 1.5 }
    }
}

/// Angle wrapped to [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl LocalPlanner for TurnThenGo {
    fn command(&mut self, pose: Pose2, path: &[[f64; 2]], speed_mps: f64, now: f64) -> VelocityCommand {
        let Some(target) = path.last() else { return stand(now) };
        let err = wrap_angle((target[1] - pose.y).atan2(target[0] - pose.x) - pose.yaw);
        let forward = if err.abs() < self.turn_in_place_rad { speed_mps * err.cos() } else { 0.0 };
        VelocityCommand { stamp: now, forward, side: 0.0, yaw_rate: self.yaw_gain * err, mode: RobotMode::Walk, body_height: 0.0 }
    }
}

/// Zero velocity, walking mode (standing in place, ready to go).
pub fn stand(now: f64) -> VelocityCommand {
    VelocityCommand { stamp: now, mode: RobotMode::Walk, ..Default::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_robot_io::types::RobotState;

    #[test]
    fn odometry_is_composed_onto_the_start_pose() {
        let mut loc = OdometryLocaliser::new(Pose2 { x: 1.0, y: 2.0, yaw: std::f64::consts::FRAC_PI_2 });
        assert!(!loc.update(&Observations::default(), &[]).healthy);
        let obs = Observations { time_s: 0.5, state: Some(RobotState { pose_odom_from_robot: Pose2 { x: 1.0, y: 0.0, yaw: 0.1 }, ..Default::default() }), ..Default::default() };
        let e = loc.update(&obs, &[]);
        assert!(e.healthy);
        let p = e.pose_world_from_robot;
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 3.0).abs() < 1e-12 && (p.yaw - (std::f64::consts::FRAC_PI_2 + 0.1)).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn patrol_advances_at_each_waypoint_and_loops() {
        let mut m = WaypointPatrol::new(vec![[0.0, 0.0], [10.0, 0.0]], 0.6);
        let at = |x: f64| PoseEstimate { pose_world_from_robot: Pose2 { x, y: 0.0, yaw: 0.0 }, stamp: 0.0, healthy: true };
        assert_eq!(m.decide(&at(0.5), 0.0), Directive::GoTo { target_world: [10.0, 0.0], speed_mps: 0.6 });
        assert_eq!(m.decide(&at(5.0), 0.0), Directive::GoTo { target_world: [10.0, 0.0], speed_mps: 0.6 });
        assert_eq!(m.decide(&at(9.5), 0.0), Directive::GoTo { target_world: [0.0, 0.0], speed_mps: 0.6 });
        assert_eq!(m.reached, 2);
        let lost = PoseEstimate { healthy: false, ..at(5.0) };
        assert_eq!(m.decide(&lost, 0.0), Directive::Hold);
    }

    #[test]
    fn turn_then_go_turns_in_place_when_facing_away() {
        let mut f = TurnThenGo::default();
        let behind = f.command(Pose2::default(), &[[0.0, 0.0], [-5.0, 0.1]], 0.6, 1.0);
        assert_eq!(behind.forward, 0.0);
        assert!(behind.yaw_rate.abs() > 1.0);
        let ahead = f.command(Pose2::default(), &[[0.0, 0.0], [5.0, 0.0]], 0.6, 1.0);
        assert!((ahead.forward - 0.6).abs() < 1e-12 && ahead.yaw_rate.abs() < 1e-12);
        assert_eq!(ahead.stamp, 1.0);
    }
}
