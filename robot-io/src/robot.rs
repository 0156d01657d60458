//! The `Robot` interface: what the one control loop talks to. The real
//! Laikago (its UDP link, the RS-16 driver, the cameras, the speaker) and
//! the simulator implement it alike; the loop sends a velocity command and
//! gets back everything the sensors delivered since the last step.

use crate::types::{CameraFrame, CameraInfo, LidarSweep, RobotState, Stamp, VelocityCommand};
use crate::Result;

/// A UDP payload as it arrived at the robot computer (kept for recording).
#[derive(Debug, Clone, PartialEq)]
pub struct RawPacket {
    pub stamp: Stamp,
    /// The port it is recorded under (MSOP 6699, DIFOP 7788, ...).
    pub port: u16,
    pub bytes: Vec<u8>,
}

/// The voice channel's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VoiceState {
    #[default]
    Idle,
    /// A cue is playing; a new one would overlap.
    Playing,
}

/// Everything the sensors delivered during one step, time-stamped on the
/// robot's clock.
#[derive(Debug, Clone, Default)]
pub struct Observations {
    /// The robot's clock at the end of the step.
    pub time_s: Stamp,
    /// Sweeps the RS-16 driver completed during the step (usually 0 or 1).
    pub sweeps: Vec<LidarSweep>,
    /// Camera frames that arrived during the step.
    pub frames: Vec<CameraFrame>,
    /// The newest Laikago state that arrived during the step.
    pub state: Option<RobotState>,
    pub voice: VoiceState,
    /// Raw LiDAR packets of the step, when the robot was asked to keep them.
    pub packets: Vec<RawPacket>,
}

/// A request to play the neutral keep-your-distance cue.
#[derive(Debug, Clone, PartialEq)]
pub struct VoiceCue {
    /// The crowd it is meant for (logged with the cue).
    pub crowd_id: u64,
    pub text: String,
}

/// Counts a robot keeps about its links.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    pub commands_sent: u64,
    pub states_received: u64,
    pub lidar_packets: u64,
    /// Packets lost on the wire (index gaps) or dropped as malformed,
    /// duplicated, stale or from a stranger.
    pub dropped_packets: u64,
}

/// The real robot and the simulator behind one interface.
pub trait Robot {
    /// The camera rig (intrinsics and mounting) frames arrive from.
    fn cameras(&self) -> &[CameraInfo];
    /// Sends `command` (the link clamps it and keeps its own 200 ms
    /// zero-velocity watchdog underneath), advances one step (the simulator:
    /// its fixed step; the real robot: until the next tick of the wall
    /// clock) and returns what arrived meanwhile.
    fn step(&mut self, command: &VelocityCommand) -> Result<Observations>;
    /// Sends zero velocity at once, without waiting for the next step (the
    /// loop ends, or a stage failed).
    fn halt(&mut self) -> Result<()>;
    /// Plays a voice cue (non-blocking).
    fn say(&mut self, cue: &VoiceCue) -> Result<()>;
    /// The robot's clock, seconds.
    fn time_s(&self) -> Stamp;
    fn link_stats(&self) -> LinkStats;
}
