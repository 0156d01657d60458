//! A recording as a robot: [`ReplayRobot`] implements the [`Robot`]
//! interface over an MCAP recording, so the one control loop runs on
//! recorded data exactly as on live data. Each step advances the recording's
//! clock by the loop's period and delivers what was recorded meanwhile:
//!
//! - the raw RS-16 packets, through the same driver a live run uses (the
//!   recording must keep them: `sim --record FILE --raw-packets`);
//! - the camera frames: a box camera's boxes (the simulator's cameras,
//!   recorded as `/camera/NAME/boxes` annotations) or a real camera's
//!   JPEG, decoded back to pixels for the detector;
//! - the Laikago state, whose odometry is the localiser's prior: a
//!   recording with raw packets has it at every step, as the live loop had
//!   it; one recorded at 2 Hz is interpolated to every step, as
//!   `map --record` interpolates it to every sweep.
//!
//! The rig (calibrations and the robot -> camera / lidar transforms) is
//! read from the recording's first second. Commands are counted and kept,
//! never executed: the recording's robot went where it went.

use std::collections::VecDeque;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::{Result, RobotIoError};
use crate::mcap::fox::{self, messages as fm, Decode};
use crate::mcap::{LidarReplayer, McapReader, Message, TOPIC_DIFOP, TOPIC_MSOP, TOPIC_POSE, TOPIC_STATE, TOPIC_TF};
use crate::robot::{LinkStats, Observations, RawPacket, Robot, VoiceCue, VoiceState};
use crate::types::{CameraFrame, CameraInfo, CameraIntrinsics, PersonBox, PixelFormat, Pose2, RobotState, VelocityCommand};

/// How long the rig is looked for at the start of a recording, seconds (the
/// recorder repeats it every second).
const RIG_WINDOW_S: f64 = 1.5;
/// A recorded state older than this (past the last one) is not delivered;
/// until then the last two are extrapolated.
const STATE_HOLD_S: f64 = 1.0;
/// How far ahead of the clock the next recorded state is looked for, seconds
/// (the recorder writes two a second).
const STATE_LOOKAHEAD_S: f64 = 1.0;
/// How long a voice cue occupies the speaker in a replay, seconds.
const CUE_S: f64 = 3.0;

/// What a replay delivered and was told.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayStats {
    pub steps: u64,
    pub messages: u64,
    pub packets: u64,
    pub sweeps: u64,
    pub frames: u64,
    /// Recorded robot states (before interpolation).
    pub states: u64,
    /// Commands the loop sent (kept, not executed).
    pub commands: u64,
    /// Of them, asking for motion.
    pub moving_commands: u64,
    pub cues: u64,
    /// Frames whose JPEG did not decode (skipped).
    pub bad_images: u64,
    /// Messages on channels whose definition was lost.
    pub unknown_channel: u64,
}

/// A recorded state with the simulator's truth of the same moment.
#[derive(Debug, Clone)]
struct RecordedState {
    t_ns: u64,
    state: RobotState,
    pedestrians: Vec<[f64; 2]>,
}

/// The recording's camera messages of one camera and step.
#[derive(Default)]
struct CameraMessages {
    stamp: f64,
    boxes: Option<Vec<PersonBox>>,
    jpeg: Option<Vec<u8>>,
}

pub struct ReplayRobot<R: Read + Seek> {
    reader: McapReader<R>,
    path: PathBuf,
    rig: Vec<CameraInfo>,
    robot_from_lidar: Option<Isometry3<f64>>,
    lidar: LidarReplayer,
    step_ns: u64,
    now_ns: u64,
    /// Messages read and not yet due: (topic, message).
    ahead: VecDeque<(String, Message)>,
    /// Log time of the newest message read.
    read_ns: u64,
    states: VecDeque<RecordedState>,
    poses: VecDeque<(u64, Pose2)>,
    eof: bool,
    voice_busy_until: f64,
    pub stats: ReplayStats,
    /// The last command the loop sent.
    pub last_command: Option<VelocityCommand>,
    truth: Option<(Pose2, Vec<[f64; 2]>)>,
    initial_pose: Option<Pose2>,
}

impl ReplayRobot<std::io::BufReader<std::fs::File>> {
    /// Opens a recording; `fallback_rig` when it records no calibrations.
    pub fn open(path: &Path, step_s: f64, fallback_rig: &[CameraInfo]) -> Result<Self> {
        Self::new(McapReader::open(path)?, path, step_s, fallback_rig)
    }
}

fn parse_state(data: &[u8]) -> Option<(RobotState, Vec<[f64; 2]>)> {
    let v: serde_json::Value = serde_json::from_slice(data).ok()?;
    let state = serde_json::from_value(v["state"].clone()).ok()?;
    let peds = serde_json::from_value(v["pedestrians"].clone()).unwrap_or_default();
    Some((state, peds))
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn lerp_pose(a: Pose2, b: Pose2, w: f64) -> Pose2 {
    Pose2 { x: a.x + w * (b.x - a.x), y: a.y + w * (b.y - a.y), yaw: a.yaw + w * wrap(b.yaw - a.yaw) }
}

/// The odometry and measured velocity between two recorded states.
fn lerp_state(a: &RobotState, b: &RobotState, w: f64) -> RobotState {
    let l = |x: f64, y: f64| x + w * (y - x);
    RobotState {
        forward: l(a.forward, b.forward),
        side: l(a.side, b.side),
        yaw_rate: l(a.yaw_rate, b.yaw_rate),
        body_height: l(a.body_height, b.body_height),
        pose_odom_from_robot: lerp_pose(a.pose_odom_from_robot, b.pose_odom_from_robot, w),
        rpy: [l(a.rpy[0], b.rpy[0]), l(a.rpy[1], b.rpy[1]), a.rpy[2] + w * wrap(b.rpy[2] - a.rpy[2])],
        ..*a
    }
}

/// A box camera's boxes from their recorded annotations: each box a
/// four-point line loop, labelled `person N`.
fn decode_boxes(data: &[u8]) -> Option<Vec<PersonBox>> {
    let a = <fm::ImageAnnotations as Decode>::decode(data).ok()?;
    let boxes = a
        .points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let xs = p.points.iter().map(|q| q.x);
            let ys = p.points.iter().map(|q| q.y);
            let (x0, x1) = (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(f64::NEG_INFINITY, f64::max));
            let (y0, y1) = (ys.clone().fold(f64::INFINITY, f64::min), ys.fold(f64::NEG_INFINITY, f64::max));
            let id = a.texts.get(i).and_then(|t| t.text.strip_prefix("person ")).and_then(|n| n.parse().ok()).unwrap_or(0);
            (p.points.len() >= 2 && x0.is_finite() && y0.is_finite()).then_some(PersonBox { person_id: id, bbox_px: [x0, y0, x1, y1], visible_fraction: 1.0 })
        })
        .collect();
    Some(boxes)
}

fn iso_of(t: &fm::FrameTransform) -> Option<Isometry3<f64>> {
    let (p, q) = (t.translation.as_ref()?, t.rotation.as_ref()?);
    let q = UnitQuaternion::try_new(Quaternion::new(q.w, q.x, q.y, q.z), 1e-9)?;
    Some(Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), q))
}

/// `/camera/NAME/WHAT` -> (NAME, WHAT).
fn camera_topic_parts(topic: &str) -> Option<(&str, &str)> {
    topic.strip_prefix("/camera/")?.split_once('/')
}

impl<R: Read + Seek> ReplayRobot<R> {
    pub fn new(reader: McapReader<R>, path: &Path, step_s: f64, fallback_rig: &[CameraInfo]) -> Result<Self> {
        if !(step_s > 0.0 && step_s <= 0.1) {
            return Err(RobotIoError::Config(format!("replay step {step_s} s must be in (0, 0.1]")));
        }
        let step_ns = (step_s * 1e9).round() as u64;
        let mut me = Self {
            reader,
            path: path.to_path_buf(),
            rig: Vec::new(),
            robot_from_lidar: None,
            lidar: LidarReplayer::default(),
            step_ns,
            now_ns: 0,
            ahead: VecDeque::new(),
            read_ns: 0,
            states: VecDeque::new(),
            poses: VecDeque::new(),
            eof: false,
            voice_busy_until: f64::NEG_INFINITY,
            stats: ReplayStats::default(),
            last_command: None,
            truth: None,
            initial_pose: None,
        };
        me.read_rig(fallback_rig)?;
        if !me.reader.channels.values().any(|c| c.topic == TOPIC_MSOP) {
            return Err(RobotIoError::malformed(path, "no raw RS-16 packets (/lidar/msop) to replay through the driver: record with `sheepdog sim --record FILE --raw-packets`"));
        }
        // The clock starts one step before the first message, on the step
        // grid (a simulation's recording starts at 0 and steps line up).
        let first = me.ahead.front().map_or(0, |(_, m)| m.log_time_ns).min(me.states.front().map_or(u64::MAX, |s| s.t_ns));
        me.now_ns = first.saturating_sub(1) / step_ns * step_ns;
        Ok(me)
    }

    /// The rig as recorded (falls back to `fallback` without calibrations).
    pub fn rig(&self) -> &[CameraInfo] {
        &self.rig
    }

    /// robot -> lidar as recorded, when the recording has it.
    pub fn robot_from_lidar(&self) -> Option<Isometry3<f64>> {
        self.robot_from_lidar
    }

    /// The simulator's truth at the current step (pose interpolated between
    /// the recorded 2 Hz poses, the latest recorded pedestrians), when the
    /// recording has it.
    pub fn truth(&self) -> Option<(Pose2, &[[f64; 2]])> {
        self.truth.as_ref().map(|(p, peds)| (*p, peds.as_slice()))
    }

    /// Where the recorded run started, as its localiser had it: the first
    /// recorded estimate (world -> robot) less the odometry of that moment,
    /// so an odometry localiser from this pose gives the recorded run's
    /// estimates again; else the first recorded true pose.
    pub fn initial_pose(&self) -> Option<Pose2> {
        self.initial_pose
    }

    fn find_initial_pose(&self) -> Option<Pose2> {
        let estimate = self.ahead.iter().filter(|(t, _)| t == TOPIC_TF).find_map(|(_, m)| {
            let tf = <fm::FrameTransforms as Decode>::decode(m.data.as_slice()).ok()?;
            let t = tf.transforms.iter().find(|t| t.parent_frame_id == fox::FRAME_WORLD && t.child_frame_id == fox::FRAME_ROBOT)?;
            let iso = iso_of(t)?;
            let (_, _, yaw) = iso.rotation.euler_angles();
            Some((m.log_time_ns, Pose2 { x: iso.translation.x, y: iso.translation.y, yaw }))
        });
        if let (Some((t, est)), Some(s)) = (estimate, self.states.front()) {
            if t == s.t_ns {
                let o = s.state.pose_odom_from_robot;
                let (sn, c) = o.yaw.sin_cos();
                let inv = Pose2 { x: -(c * o.x + sn * o.y), y: -(-sn * o.x + c * o.y), yaw: -o.yaw };
                let (se, ce) = est.yaw.sin_cos();
                return Some(Pose2 { x: est.x + ce * inv.x - se * inv.y, y: est.y + se * inv.x + ce * inv.y, yaw: est.yaw + inv.yaw });
            }
        }
        self.poses.front().map(|p| p.1).or(estimate.map(|e| e.1))
    }

    /// Whether every camera of the rig is a box camera (the simulator's:
    /// its frames are recorded as boxes), so no detector is needed.
    pub fn box_cameras(&self) -> bool {
        self.rig.iter().all(|c| self.reader.channels.values().any(|ch| ch.topic == crate::mcap::camera_topic(&c.name, "boxes")))
    }

    /// Damage the reader skipped, by byte offset.
    pub fn damaged(&self) -> &[crate::mcap::Damage] {
        &self.reader.damaged
    }

    /// Whether the recording ends with its footer.
    pub fn recording_finished(&self) -> bool {
        self.reader.finished
    }

    /// Whether every recorded message has been delivered.
    pub fn finished(&self) -> bool {
        self.eof && self.ahead.is_empty() && self.now_ns >= self.read_ns
    }

    /// Reads one message into the queues; false at the end.
    fn read_one(&mut self) -> Result<bool> {
        let Some(m) = self.reader.next_message()? else {
            self.eof = true;
            return Ok(false);
        };
        self.stats.messages += 1;
        let Some(topic) = self.reader.channels.get(&m.channel_id).map(|c| c.topic.clone()) else {
            self.stats.unknown_channel += 1;
            return Ok(true);
        };
        self.read_ns = self.read_ns.max(m.log_time_ns);
        match topic.as_str() {
            TOPIC_STATE => {
                if let Some((state, pedestrians)) = parse_state(&m.data) {
                    self.stats.states += 1;
                    self.states.push_back(RecordedState { t_ns: m.log_time_ns, state, pedestrians });
                }
            }
            TOPIC_POSE => {
                if let Some(p) = fox::decode_pose2(&m.data) {
                    self.poses.push_back((m.log_time_ns, p));
                }
            }
            TOPIC_MSOP | TOPIC_DIFOP => self.ahead.push_back((topic, m)),
            t if matches!(camera_topic_parts(t), Some((_, "boxes" | "image" | "calibration"))) => self.ahead.push_back((topic, m)),
            TOPIC_TF => self.ahead.push_back((topic, m)),
            _ => {}
        }
        Ok(true)
    }

    /// The rig from the calibrations and transforms of the first
    /// [`RIG_WINDOW_S`] seconds (cameras in the order they were recorded,
    /// which is the rig's id order).
    fn read_rig(&mut self, fallback: &[CameraInfo]) -> Result<()> {
        let mut start = None;
        while !self.eof {
            if !self.read_one()? {
                break;
            }
            let s = *start.get_or_insert(self.read_ns);
            if self.read_ns > s + (RIG_WINDOW_S * 1e9) as u64 {
                break;
            }
        }
        let mut names: Vec<(String, CameraIntrinsics)> = Vec::new();
        let mut robot_from: std::collections::BTreeMap<String, Isometry3<f64>> = Default::default();
        for (topic, m) in &self.ahead {
            if topic == TOPIC_TF {
                if let Ok(tf) = <fm::FrameTransforms as Decode>::decode(m.data.as_slice()) {
                    for t in tf.transforms.iter().filter(|t| t.parent_frame_id == fox::FRAME_ROBOT) {
                        if let Some(iso) = iso_of(t) {
                            robot_from.entry(t.child_frame_id.clone()).or_insert(iso);
                        }
                    }
                }
            } else if let Some((name, "calibration")) = camera_topic_parts(topic) {
                if names.iter().any(|(n, _)| n == name) {
                    continue;
                }
                if let Ok(c) = <fm::CameraCalibration as Decode>::decode(m.data.as_slice()) {
                    if c.k.len() == 9 && c.width > 0 && c.height > 0 {
                        names.push((name.to_string(), CameraIntrinsics { width: c.width, height: c.height, fx: c.k[0], fy: c.k[4], cx: c.k[2], cy: c.k[5] }));
                    }
                }
            }
        }
        self.robot_from_lidar = robot_from.get(fox::FRAME_LIDAR).copied();
        self.initial_pose = self.find_initial_pose();
        self.rig = names
            .into_iter()
            .enumerate()
            .filter_map(|(i, (name, intrinsics))| {
                let robot_from_camera = robot_from.get(&fox::camera_frame_id(&name))?;
                Some(CameraInfo { id: i as u8, name, intrinsics, camera_from_robot: robot_from_camera.inverse() })
            })
            .collect();
        if self.rig.is_empty() {
            tracing::warn!(path = %self.path.display(), "no camera calibrations recorded: replaying with the configured rig");
            self.rig = fallback.to_vec();
        }
        Ok(())
    }

    /// Reads on until everything due by `now` is in, and the recorded state
    /// after `now` (for the interpolation) is known.
    fn fill(&mut self) -> Result<()> {
        // bounded: a recording without states is not read ahead to its end
        let horizon = self.now_ns + (STATE_LOOKAHEAD_S * 1e9) as u64;
        while !self.eof && (self.read_ns <= self.now_ns || (self.states.back().is_none_or(|s| s.t_ns < self.now_ns) && self.read_ns <= horizon)) {
            self.read_one()?;
        }
        Ok(())
    }

    /// The recorded state at `now`: interpolated between the two recorded
    /// around it, extrapolated from the last two for up to
    /// [`STATE_HOLD_S`] past the last (a recording ends up to half a
    /// second after its last state); None before the first.
    fn state_now(&mut self) -> Option<RobotState> {
        let now = self.now_ns;
        // keep the pair around now (past the end: the last pair)
        while self.states.len() > 2 && self.states[1].t_ns <= now {
            self.states.pop_front();
        }
        let a = self.states.front().filter(|a| a.t_ns <= now)?;
        let state = match self.states.get(1) {
            Some(b) if now <= b.t_ns + (STATE_HOLD_S * 1e9) as u64 => lerp_state(&a.state, &b.state, (now - a.t_ns) as f64 / (b.t_ns - a.t_ns).max(1) as f64),
            None if now - a.t_ns <= (STATE_HOLD_S * 1e9) as u64 => a.state,
            _ => return None,
        };
        Some(RobotState { stamp: now as f64 * 1e-9, ..state })
    }

    /// The recorded truth at `now`: the pose as the state is (between the
    /// two around it, or on from the last two), the latest pedestrians.
    fn truth_now(&mut self) {
        let now = self.now_ns;
        while self.poses.len() > 2 && self.poses[1].0 <= now {
            self.poses.pop_front();
        }
        let pose = match (self.poses.front(), self.poses.get(1)) {
            (Some(a), Some(b)) if a.0 <= now && now <= b.0 + (STATE_HOLD_S * 1e9) as u64 => Some(lerp_pose(a.1, b.1, (now - a.0) as f64 / (b.0 - a.0).max(1) as f64)),
            (Some(a), None) if a.0 <= now => Some(a.1),
            _ => None,
        };
        let peds = self.states.iter().take(2).filter(|s| s.t_ns <= now).last().map(|s| s.pedestrians.clone()).unwrap_or_default();
        self.truth = pose.map(|p| (p, peds));
    }

    /// The camera messages of one step as frames.
    fn frames_of(&mut self, by_camera: Vec<CameraMessages>, out: &mut Vec<CameraFrame>) {
        for (cam, msgs) in self.rig.iter().zip(by_camera) {
            let frame = |pixels: Vec<u8>, truth_boxes: Vec<PersonBox>| CameraFrame { stamp: msgs.stamp, camera: cam.clone(), format: PixelFormat::Rgb8, pixels, truth_boxes };
            // A box camera's frame is recorded as its boxes with a grey
            // placeholder image: the boxes are the frame.
            if let Some(boxes) = msgs.boxes {
                out.push(frame(Vec::new(), boxes));
            } else if let Some(jpeg) = msgs.jpeg {
                match image::load_from_memory(&jpeg) {
                    Ok(img) if img.width() == cam.intrinsics.width && img.height() == cam.intrinsics.height => out.push(frame(img.to_rgb8().into_raw(), Vec::new())),
                    Ok(img) => {
                        self.stats.bad_images += 1;
                        tracing::warn!(camera = %cam.name, "recorded image {}x{} does not match the calibration's {}x{}: skipped", img.width(), img.height(), cam.intrinsics.width, cam.intrinsics.height);
                    }
                    Err(e) => {
                        self.stats.bad_images += 1;
                        tracing::warn!(camera = %cam.name, "recorded image does not decode: {e}");
                    }
                }
            }
        }
    }
}

impl<R: Read + Seek> Robot for ReplayRobot<R> {
    fn cameras(&self) -> &[CameraInfo] {
        &self.rig
    }

    /// Keeps `command`, advances the recording's clock one step and returns
    /// what was recorded meanwhile.
    fn step(&mut self, command: &VelocityCommand) -> Result<Observations> {
        self.stats.commands += 1;
        if command.forward != 0.0 || command.side != 0.0 || command.yaw_rate != 0.0 {
            self.stats.moving_commands += 1;
        }
        self.last_command = Some(*command);
        self.now_ns += self.step_ns;
        self.stats.steps += 1;
        self.fill()?;
        let t = self.now_ns as f64 * 1e-9;
        let voice = if t < self.voice_busy_until { VoiceState::Playing } else { VoiceState::Idle };
        let mut obs = Observations { time_s: t, voice, ..Default::default() };
        let mut cams: Vec<CameraMessages> = self.rig.iter().map(|_| CameraMessages::default()).collect();
        while self.ahead.front().is_some_and(|(_, m)| m.log_time_ns <= self.now_ns) {
            let Some((topic, m)) = self.ahead.pop_front() else { break };
            match topic.as_str() {
                TOPIC_MSOP | TOPIC_DIFOP => {
                    self.stats.packets += 1;
                    self.lidar.push(&topic, &m, &mut obs.sweeps);
                    let port = if topic == TOPIC_DIFOP { crate::rs16::DIFOP_PORT } else { crate::rs16::MSOP_PORT };
                    obs.packets.push(RawPacket { stamp: m.log_time_ns as f64 * 1e-9, port, bytes: m.data });
                }
                _ => {
                    let Some((name, what)) = camera_topic_parts(&topic) else { continue };
                    let Some(i) = self.rig.iter().position(|c| c.name == name) else { continue };
                    let c = &mut cams[i];
                    c.stamp = m.log_time_ns as f64 * 1e-9;
                    match what {
                        "boxes" => c.boxes = decode_boxes(&m.data),
                        "image" => c.jpeg = <fm::CompressedImage as Decode>::decode(m.data.as_slice()).ok().map(|img| img.data.to_vec()),
                        _ => {}
                    }
                }
            }
        }
        self.frames_of(cams, &mut obs.frames);
        self.stats.frames += obs.frames.len() as u64;
        self.stats.sweeps += obs.sweeps.len() as u64;
        obs.state = self.state_now();
        self.truth_now();
        Ok(obs)
    }

    /// Nothing moves in a replay.
    fn halt(&mut self) -> Result<()> {
        Ok(())
    }

    /// Counted; the speaker counts as busy for a cue's length.
    fn say(&mut self, cue: &VoiceCue) -> Result<()> {
        self.stats.cues += 1;
        self.voice_busy_until = self.time_s() + CUE_S;
        tracing::info!(crowd = cue.crowd_id, "voice cue (replay, not played): {}", cue.text);
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.now_ns as f64 * 1e-9
    }

    fn link_stats(&self) -> LinkStats {
        LinkStats { commands_sent: self.stats.commands, states_received: self.stats.states, lidar_packets: self.stats.packets, dropped_packets: self.lidar.dropped() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_interpolate_across_the_wrap() {
        let a = RobotState { pose_odom_from_robot: Pose2 { x: 0.0, y: 0.0, yaw: 3.1 }, forward: 1.0, ..Default::default() };
        let b = RobotState { pose_odom_from_robot: Pose2 { x: 1.0, y: 2.0, yaw: -3.1 }, forward: 0.0, ..Default::default() };
        let m = lerp_state(&a, &b, 0.5);
        assert!((m.pose_odom_from_robot.x - 0.5).abs() < 1e-12 && (m.pose_odom_from_robot.y - 1.0).abs() < 1e-12);
        // half way from 3.1 to -3.1 the short way round is pi, not 0
        assert!((wrap(m.pose_odom_from_robot.yaw).abs() - std::f64::consts::PI).abs() < 1e-9, "{}", m.pose_odom_from_robot.yaw);
        assert!((m.forward - 0.5).abs() < 1e-12);
    }

    #[test]
    fn lerp_past_one_extrapolates() {
        let a = RobotState { pose_odom_from_robot: Pose2 { x: 0.0, y: 0.0, yaw: 0.0 }, ..Default::default() };
        let b = RobotState { pose_odom_from_robot: Pose2 { x: 0.5, y: 0.0, yaw: 0.1 }, ..Default::default() };
        let m = lerp_state(&a, &b, 1.5);
        assert!((m.pose_odom_from_robot.x - 0.75).abs() < 1e-12 && (m.pose_odom_from_robot.yaw - 0.15).abs() < 1e-12);
    }

    #[test]
    fn recorded_boxes_decode_to_the_boxes_written() {
        let boxes = [PersonBox { person_id: 7, bbox_px: [10.5, 20.25, 30.0, 80.0], visible_fraction: 0.5 }, PersonBox { person_id: 12, bbox_px: [100.0, 0.0, 140.0, 90.0], visible_fraction: 1.0 }];
        let msg = fox::image_annotations(1.0, &fox::truth_boxes(&boxes));
        let mut buf = Vec::new();
        ::foxglove::Encode::encode(&msg, &mut buf).unwrap();
        let got = decode_boxes(&buf).unwrap();
        assert_eq!(got.len(), 2);
        for (g, b) in got.iter().zip(&boxes) {
            assert_eq!((g.person_id, g.bbox_px), (b.person_id, b.bbox_px));
        }
    }
}
