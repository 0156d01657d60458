//! The one control loop. Each step: observations -> perception (one cycle
//! per new sweep) -> localisation -> mission -> global planner -> local
//! planner -> safety -> command. `sheepdog sim`, `sheepdog run`, the
//! evaluations and the benchmarks all run this loop.

use serde::{Deserialize, Serialize};
use sheepdog_perception::perception::{CycleOutput, StageTimings};
use sheepdog_robot_io::robot::{Observations, Robot, VoiceCue};
use nalgebra::Isometry3;
use sheepdog_robot_io::types::VelocityCommand;
use sheepdog_safety::{Action, Safety, SafetyInputs, SafetyReport, Verdict};

use crate::perception_stage::PerceptionStage;
use crate::voice::{CueRecord, VoicePolicy};
use crate::stages::{stand, CrowdView, Directive, GlobalPlanner, GlobalPlannerReport, LocalPlanner, Localiser, Mission, PoseEstimate};
use crate::MissionError;

/// The stages the loop is assembled from.
pub struct LoopParts {
    /// None: no perception (the safety layer still sees the LiDAR).
    pub perception: Option<PerceptionStage>,
    pub localiser: Box<dyn Localiser>,
    pub mission: Box<dyn Mission>,
    pub global_planner: Box<dyn GlobalPlanner>,
    pub local_planner: Box<dyn LocalPlanner>,
    pub safety: Safety,
    /// The rig's camera names, in camera-id order (for the watchdogs).
    pub camera_names: Vec<String>,
    /// Asked once a step: has the operator asked to stop (SIGINT, stop file)?
    pub operator_stop: Option<Box<dyn FnMut() -> bool>>,
    /// Where the LiDAR sits on the robot.
    pub robot_from_lidar: Isometry3<f64>,
    /// The voice-cue policy (None: the robot stays silent).
    pub voice: Option<VoicePolicy>,
    /// Asked once a step with the robot's clock: a teleoperation command to
    /// follow instead of the planner's (None: the planner drives). It is
    /// filtered by the safety layer exactly as the planner's would be.
    pub teleop: Option<Box<dyn FnMut(f64) -> Option<VelocityCommand>>>,
}

/// When each sensor last delivered (the safety layer's watchdogs).
#[derive(Debug, Clone, Default)]
struct SensorClocks {
    last_sweep_s: Option<f64>,
    last_state_s: Option<f64>,
    last_camera_s: Vec<Option<f64>>,
}

/// What one step decided.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// The command that goes to the robot (after safety).
    pub command: VelocityCommand,
    /// What the local planner asked for.
    pub planned: VelocityCommand,
    pub verdict: Verdict,
    pub pose: PoseEstimate,
    /// The perception cycle, when a sweep arrived this step.
    pub cycle: Option<CycleOutput>,
    /// The voice cue to play this step.
    pub cue: Option<VoiceCue>,
    pub operator_stop: bool,
}

/// The loop's own summary.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LoopReport {
    pub steps: u64,
    pub perception_cycles: u64,
    /// Sums over the cycles (divide by `perception_cycles` for means).
    pub perception_timings_ms: StageTimings,
    /// Mean wall time of one loop step without perception, milliseconds.
    pub mean_step_ms: f64,
    pub safety: SafetyReport,
    /// Where the robot was (its own estimate) when each safety stop began.
    pub stop_positions_world: Vec<[f64; 2]>,
    pub mission_state: String,
    /// Every voice cue given: when, to which crowd, its size, the distance.
    pub cues: Vec<CueRecord>,
    #[serde(default)]
    pub localiser: crate::stages::LocaliserReport,
    #[serde(default)]
    pub global_planner: GlobalPlannerReport,
    /// Steps whose command came from teleoperation.
    #[serde(default)]
    pub teleop_steps: u64,
}

pub struct ControlLoop {
    parts: LoopParts,
    clocks: SensorClocks,
    /// The latest sweep in the robot frame, for the safety layer's own scan.
    sweep_robot: Vec<[f32; 3]>,
    /// The people of the latest perception cycle, world frame.
    people_world: Vec<[f64; 2]>,
    report: LoopReport,
    step_wall_s: f64,
    was_stopped: bool,
}

impl ControlLoop {
    pub fn new(parts: LoopParts) -> Self {
        let cameras = parts.camera_names.len();
        Self {
            parts,
            clocks: SensorClocks { last_camera_s: vec![None; cameras], ..Default::default() },
            sweep_robot: Vec::new(),
            people_world: Vec::new(),
            report: LoopReport::default(),
            step_wall_s: 0.0,
            was_stopped: false,
        }
    }

    pub fn perception(&self) -> Option<&PerceptionStage> {
        self.parts.perception.as_ref()
    }

    pub fn mission(&self) -> &dyn Mission {
        self.parts.mission.as_ref()
    }

    /// One step of the loop on what the robot delivered.
    pub fn step(&mut self, obs: &Observations) -> Result<StepOutput, MissionError> {
        let wall = std::time::Instant::now();
        let now = obs.time_s;
        self.take_in(obs);
        let pose = self.parts.localiser.update(obs, &self.people_world);
        let cycle = self.perceive(obs, pose)?;
        let perceive_s = cycle.as_ref().map_or(0.0, |c| c.timings.total_ms / 1e3);
        self.tell_mission(cycle.as_ref(), now);
        // One cue at a time: none while the speaker still plays the last.
        let cue = if obs.voice == sheepdog_robot_io::robot::VoiceState::Playing { None } else { self.cue(cycle.as_ref(), &pose, now) };
        let sweep = (!obs.sweeps.is_empty()).then_some(self.sweep_robot.as_slice());
        self.parts.global_planner.observe(sweep, pose.pose_world_from_robot, &self.people_world, now);
        let planned = self.plan(&pose, now);
        // A fresh teleoperation command replaces the planner's (the planner
        // still runs, so its state follows the robot) and meets the same guard.
        let teleop = self.parts.teleop.as_mut().and_then(|f| f(now));
        self.report.teleop_steps += teleop.is_some() as u64;
        let planned = teleop.unwrap_or(planned);
        let operator_stop = self.parts.operator_stop.as_mut().is_some_and(|f| f());
        let verdict = self.guard(&planned, &pose, now, operator_stop);
        self.note_stop(&verdict, &pose);
        self.parts.mission.on_safety(matches!(verdict.action, Action::Stop), now);
        self.report.steps += 1;
        self.step_wall_s += (wall.elapsed().as_secs_f64() - perceive_s).max(0.0);
        Ok(StepOutput { command: verdict.command, planned, verdict, pose, cycle, cue, operator_stop })
    }

    /// Sensor clocks and the latest sweep in the robot frame.
    fn take_in(&mut self, obs: &Observations) {
        let now = obs.time_s;
        if let Some(sweep) = obs.sweeps.last() {
            self.clocks.last_sweep_s = Some(now);
            let robot_from_lidar = self.parts.robot_from_lidar.cast::<f32>();
            self.sweep_robot.clear();
            self.sweep_robot.extend(sweep.points.iter().map(|p| {
                let q = robot_from_lidar * nalgebra::Point3::new(p.x, p.y, p.z);
                [q.x, q.y, q.z]
            }));
        }
        if obs.state.is_some() {
            self.clocks.last_state_s = Some(now);
        }
        for f in &obs.frames {
            if let Some(slot) = self.clocks.last_camera_s.get_mut(f.camera.id as usize) {
                *slot = Some(now);
            }
            if let Some(p) = self.parts.perception.as_mut() {
                p.take_frame(f);
            }
        }
    }

    /// One perception cycle per new sweep.
    fn perceive(&mut self, obs: &Observations, pose: PoseEstimate) -> Result<Option<CycleOutput>, MissionError> {
        let (Some(stage), Some(sweep)) = (self.parts.perception.as_mut(), obs.sweeps.last()) else { return Ok(None) };
        let out = stage.run(sweep, obs.time_s, pose.pose_world_from_robot)?;
        self.report.perception_cycles += 1;
        self.report.perception_timings_ms.accumulate(&out.timings);
        self.people_world = out.graph.people.iter().map(|p| [p.position_world.x, p.position_world.y]).collect();
        Ok(Some(out))
    }

    /// The voice policy on this cycle's crowds; the mission hears of each cue.
    fn cue(&mut self, cycle: Option<&CycleOutput>, pose: &PoseEstimate, now: f64) -> Option<VoiceCue> {
        let cycle = cycle?;
        let velocities = self.track_velocities();
        let voice = self.parts.voice.as_mut()?;
        let p = pose.pose_world_from_robot;
        let cue = voice.decide(now, [p.x, p.y], &cycle.crowds, &cycle.graph.people, &velocities)?;
        if let Some(record) = voice.log.last() {
            self.parts.mission.on_cue(record, [p.x, p.y]);
        }
        Some(cue)
    }

    /// The crowds, people and their measured velocities of this cycle, to the mission.
    fn tell_mission(&mut self, cycle: Option<&CycleOutput>, now: f64) {
        let Some(cycle) = cycle else { return };
        let velocities = self.track_velocities();
        self.parts.mission.perceive(&CrowdView { now_s: now, crowds: &cycle.crowds, people: &cycle.graph.people, velocities_world: &velocities });
    }

    /// The tracks' measured velocities, world frame, by person ID.
    fn track_velocities(&self) -> Vec<(u64, [f64; 2])> {
        self.parts.perception.as_ref().map(|p| p.cycle().tracker().tracks().iter().map(|t| (t.id, [t.velocity_measured.x, t.velocity_measured.y])).collect()).unwrap_or_default()
    }

    /// The last voice cue given, with its crowd, size and distance.
    pub fn last_cue(&self) -> Option<&CueRecord> {
        self.parts.voice.as_ref().and_then(|v| v.log.last())
    }

    pub fn global_planner(&self) -> &dyn GlobalPlanner {
        self.parts.global_planner.as_ref()
    }

    /// Mission -> global planner -> local planner.
    fn plan(&mut self, pose: &PoseEstimate, now: f64) -> VelocityCommand {
        match self.parts.mission.decide(pose, now) {
            Directive::Hold => stand(now),
            Directive::GoTo { target_world, speed_mps } => {
                let path = self.parts.global_planner.plan(pose.pose_world_from_robot, target_world);
                self.parts.local_planner.command(pose.pose_world_from_robot, &path, speed_mps, now)
            }
        }
    }

    /// The safety layer's last word.
    fn guard(&mut self, planned: &VelocityCommand, pose: &PoseEstimate, now: f64, operator_stop: bool) -> Verdict {
        let p = pose.pose_world_from_robot;
        let (s, c) = p.yaw.sin_cos();
        let people_robot: Vec<[f64; 2]> = self
            .people_world
            .iter()
            .map(|q| {
                let (dx, dy) = (q[0] - p.x, q[1] - p.y);
                [c * dx + s * dy, -s * dx + c * dy]
            })
            .collect();
        let inputs = SafetyInputs {
            now_s: now,
            last_sweep_s: self.clocks.last_sweep_s,
            last_state_s: self.clocks.last_state_s,
            last_camera_s: &self.clocks.last_camera_s,
            camera_names: &self.parts.camera_names,
            sweep_robot: &self.sweep_robot,
            people_robot: &people_robot,
            operator_stop,
        };
        self.parts.safety.filter(planned, &inputs)
    }

    fn note_stop(&mut self, verdict: &Verdict, pose: &PoseEstimate) {
        let stopped = matches!(verdict.action, Action::Stop);
        if stopped && !self.was_stopped {
            let p = pose.pose_world_from_robot;
            self.report.stop_positions_world.push([p.x, p.y]);
        }
        self.was_stopped = stopped;
    }

    pub fn report(&self) -> LoopReport {
        let mut r = self.report.clone();
        r.safety = self.parts.safety.report();
        r.mean_step_ms = 1e3 * self.step_wall_s / r.steps.max(1) as f64;
        r.mission_state = self.parts.mission.state();
        r.cues = self.parts.voice.as_ref().map(|v| v.log.clone()).unwrap_or_default();
        r.localiser = self.parts.localiser.report();
        r.global_planner = self.parts.global_planner.report();
        r
    }
}

/// Drives `robot` with `control` until `keep_going` says no (it sees the
/// robot, the loop, this step's observations and the loop's output), or the
/// operator asks to stop. The robot is left standing: the last command sent
/// is zero velocity, also when a stage fails.
pub fn drive<R: Robot + ?Sized>(robot: &mut R, control: &mut ControlLoop, mut keep_going: impl FnMut(&R, &ControlLoop, &Observations, &StepOutput) -> bool) -> Result<(), MissionError> {
    let mut command = stand(robot.time_s());
    loop {
        let obs = robot.step(&command)?;
        let out = match control.step(&obs) {
            Ok(out) => out,
            Err(e) => {
                tracing::error!("control loop: {e}; stopping the robot");
                robot.halt()?;
                return Err(e);
            }
        };
        command = out.command;
        if let Some(cue) = &out.cue {
            robot.say(cue)?;
        }
        let go_on = keep_going(robot, control, &obs, &out);
        if out.operator_stop {
            tracing::warn!("operator stop: zero velocity sent, leaving the loop");
        }
        if !go_on || out.operator_stop {
            break;
        }
    }
    robot.halt()?;
    Ok(())
}

impl LoopParts {
    /// Today's stages: odometry from `config.start_pose`, the given mission,
    /// a straight line, turn-then-go, and the safety layer of `config`.
    pub fn standard(config: &crate::RobotConfig, cameras: &[sheepdog_robot_io::types::CameraInfo], mission: Box<dyn Mission>, perception: Option<PerceptionStage>) -> Self {
        Self {
            perception,
            localiser: Box::new(crate::stages::OdometryLocaliser::new(config.start_pose)),
            mission,
            global_planner: Box::new(crate::stages::StraightLine),
            local_planner: Box::new(crate::stages::TurnThenGo::default()),
            safety: Safety::new(config.safety.clone()),
            camera_names: cameras.iter().map(|c| c.name.clone()).collect(),
            operator_stop: None,
            robot_from_lidar: config.robot_from_lidar(),
            voice: Some(VoicePolicy::new(config.voice.clone())),
            teleop: None,
        }
    }
}
