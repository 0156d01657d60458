//! Whole-capture workflows shared by the command line: decode a pcap through
//! the RS-16 driver, convert a pcap or live UDP into MCAP, and run the
//! simulator while recording MCAP and/or pcap.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use serde::Serialize;

use crate::error::Result;
use crate::mcap::Recorder;
use crate::packets::DropCounter;
use crate::pcap::{PcapReader, PcapWriter};
use crate::rs16::{DifopPacket, Rs16Decoder, DIFOP_MAGIC, DIFOP_PORT, MSOP_MAGIC, MSOP_PORT};
use crate::robot::Observations;
use crate::types::{LidarSweep, Pose2};

/// Counts over a capture.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CaptureStats {
    pub datagrams: u64,
    pub msop: u64,
    pub difop: u64,
    /// Datagrams that were neither MSOP nor DIFOP.
    pub other: u64,
    pub sweeps: u64,
    pub points: u64,
    pub dropped: BTreeMap<String, u64>,
}

/// Runs datagrams through the driver, classifying by magic (ports vary
/// between installations), and calls `on_sweep` for each sweep.
pub struct LidarPipeline {
    pub decoder: Rs16Decoder,
    pub drops: DropCounter,
    pub stats: CaptureStats,
    done: Vec<LidarSweep>,
}

impl Default for LidarPipeline {
    fn default() -> Self {
        Self { decoder: Rs16Decoder::default(), drops: DropCounter::new("rs16"), stats: CaptureStats::default(), done: Vec::new() }
    }
}

impl LidarPipeline {
    /// Feeds one UDP payload; returns the sweeps it completed.
    pub fn push(&mut self, payload: &[u8]) -> std::vec::Drain<'_, LidarSweep> {
        self.stats.datagrams += 1;
        if payload.starts_with(&DIFOP_MAGIC) {
            self.stats.difop += 1;
            match DifopPacket::decode(payload) {
                Ok(d) => self.decoder.apply_difop(&d),
                Err(e) => self.drops.record(&e),
            }
        } else if payload.starts_with(&MSOP_MAGIC) {
            self.stats.msop += 1;
            if let Err(e) = self.decoder.push_packet(payload, &mut self.done) {
                self.drops.record(&e);
            }
        } else {
            self.stats.other += 1;
        }
        for s in &self.done {
            self.stats.sweeps += 1;
            self.stats.points += s.points.len() as u64;
        }
        self.done.drain(..)
    }

    /// Ends the capture: the last, partial sweep if any.
    pub fn finish(&mut self) -> Option<LidarSweep> {
        let s = self.decoder.flush();
        if let Some(s) = &s {
            self.stats.sweeps += 1;
            self.stats.points += s.points.len() as u64;
        }
        self.stats.dropped = self.drops.by_kind().iter().map(|(k, v)| (k.to_string(), *v)).collect();
        s
    }
}

/// Decodes every sweep of a pcap capture (the last one may be partial).
pub fn decode_pcap(path: &Path, mut on_sweep: impl FnMut(&LidarSweep)) -> Result<CaptureStats> {
    let mut r = PcapReader::open(path)?;
    let mut pipe = LidarPipeline::default();
    while let Some(d) = r.next_udp()? {
        for s in pipe.push(&d.payload) {
            on_sweep(&s);
        }
    }
    if let Some(s) = pipe.finish() {
        on_sweep(&s);
    }
    pipe.stats.other += r.skipped_frames;
    Ok(pipe.stats)
}

/// Converts a pcap capture to MCAP: raw packets plus decoded point clouds.
pub fn pcap_to_mcap(pcap: &Path, mcap: &Path) -> Result<CaptureStats> {
    let mut r = PcapReader::open(pcap)?;
    let mut rec = Recorder::create(mcap)?;
    let mut pipe = LidarPipeline::default();
    let mut t_last = 0.0;
    while let Some(d) = r.next_udp()? {
        t_last = d.time;
        let port = if d.payload.starts_with(&DIFOP_MAGIC) { DIFOP_PORT } else { MSOP_PORT };
        if d.payload.starts_with(&DIFOP_MAGIC) || d.payload.starts_with(&MSOP_MAGIC) {
            rec.packet(d.time, port, &d.payload)?;
        }
        let sweeps: Vec<LidarSweep> = pipe.push(&d.payload).collect();
        for s in &sweeps {
            rec.sweep(d.time, s)?;
        }
    }
    if let Some(s) = pipe.finish() {
        rec.sweep(t_last, &s)?;
    }
    rec.log(t_last, &format!("converted from {}", pcap.display()))?;
    rec.finish()?;
    Ok(pipe.stats)
}

/// Records live RS-16 traffic from UDP ports on loopback for `duration`
/// (any sender); [`crate::lidar_udp::record_rs16_udp`] takes the interface
/// and the sensor's address.
pub fn record_udp(msop_port: u16, difop_port: u16, duration: Duration, mcap: &Path) -> Result<CaptureStats> {
    let config = crate::lidar_udp::Rs16UdpConfig { msop_port, difop_port, ..Default::default() };
    crate::lidar_udp::record_rs16_udp(&config, duration, mcap)
}

/// What a run recording keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordOptions {
    /// Every n-th sweep as a point cloud (1: every sweep).
    pub cloud_every: u64,
    /// Also the raw RS-16 packets, so `replay` runs them through the driver
    /// (about 25 MB per minute compressed; the decoded clouds are always kept).
    pub raw_packets: bool,
    /// How each recorded cloud is thinned.
    pub cloud: crate::mcap::fox::CloudOptions,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { cloud_every: 1, raw_packets: false, cloud: Default::default() }
    }
}

/// Records a run of the control loop (real or simulated) as it goes: raw
/// LiDAR packets to pcap and (optionally) MCAP, every sweep as a point
/// cloud, camera frames and their boxes, the frame transforms, the Laikago
/// state and, from a simulator, the true pose and pedestrians; the loop's
/// pose estimate, perception cycles and mission state when they are given.
/// A recording error stops nothing mid-run; the first one is returned by
/// [`RunRecorder::finish`].
pub struct RunRecorder {
    mcap: Option<Recorder>,
    pcap: Option<PcapWriter<std::io::BufWriter<std::fs::File>>>,
    raw_packets: bool,
    cloud: crate::mcap::fox::CloudOptions,
    first_err: Option<crate::RobotIoError>,
    next_state_t: f64,
    rig: Option<(nalgebra::Isometry3<f64>, Vec<crate::types::CameraInfo>)>,
    next_rig_t: f64,
    next_tf_t: f64,
    mission: String,
}

/// The state and true pose go into the recording at this rate, Hz; a
/// recording that keeps the raw packets (one made to be replayed) has them
/// at every step instead, so the replayed loop gets the very odometry the
/// live one had.
const STATE_RECORD_HZ: f64 = 2.0;
/// The fixed frames and calibrations are repeated at this rate, so a
/// viewer that seeks anywhere has them, Hz.
const RIG_RECORD_HZ: f64 = 1.0;
/// world -> robot at this rate, Hz.
const TF_RECORD_HZ: f64 = 20.0;

impl RunRecorder {
    /// A recorder keeping every `cloud_every`-th sweep as a cloud and the
    /// raw packets (as recordings made for `replay` need).
    pub fn create(mcap: Option<&Path>, pcap: Option<&Path>, cloud_every: u64) -> Result<Self> {
        Self::with_options(mcap, pcap, RecordOptions { cloud_every, raw_packets: true, cloud: crate::mcap::fox::CloudOptions::full() })
    }

    pub fn with_options(mcap: Option<&Path>, pcap: Option<&Path>, options: RecordOptions) -> Result<Self> {
        let mut mcap = mcap.map(Recorder::create).transpose()?;
        if let Some(r) = mcap.as_mut() {
            r.cloud_every = options.cloud_every;
            r.cloud = options.cloud;
        }
        Ok(Self {
            mcap,
            pcap: pcap.map(PcapWriter::create).transpose()?,
            raw_packets: options.raw_packets,
            cloud: options.cloud,
            first_err: None,
            next_state_t: 0.0,
            rig: None,
            next_rig_t: 0.0,
            next_tf_t: 0.0,
            mission: String::new(),
        })
    }

    /// Also sends every recorded message with a schema to a live view (and,
    /// without an MCAP file, only there).
    pub fn set_live(&mut self, sink: Box<dyn crate::mcap::LiveSink>) {
        match self.mcap.as_mut() {
            Some(r) => r.set_live(sink),
            None => {
                let mut r = Recorder::live_only(sink);
                r.cloud = self.cloud;
                self.mcap = Some(r);
            }
        }
    }

    /// Whether the robot must keep its raw packets for this recorder.
    pub fn wants_packets(&self) -> bool {
        (self.mcap.is_some() && self.raw_packets) || self.pcap.is_some()
    }

    /// Whether anything is recorded at all.
    pub fn is_recording(&self) -> bool {
        self.mcap.is_some() || self.pcap.is_some()
    }

    /// The rig's fixed frames (robot -> lidar, robot -> cameras), recorded
    /// once a second with the cameras' calibrations.
    pub fn set_rig(&mut self, robot_from_lidar: nalgebra::Isometry3<f64>, cameras: &[crate::types::CameraInfo]) {
        self.rig = Some((robot_from_lidar, cameras.to_vec()));
    }

    fn keep(&mut self, r: Result<()>) {
        if let Err(e) = r {
            self.first_err.get_or_insert(e);
        }
    }

    /// Records one step's observations; `truth`: the simulator's true pose
    /// and pedestrian positions, when there is a simulator.
    pub fn observe(&mut self, obs: &Observations, truth: Option<(Pose2, &[[f64; 2]])>) {
        if !self.is_recording() {
            return;
        }
        let r = self.try_observe(obs, truth);
        self.keep(r);
    }

    /// The loop's pose estimate of this step (world -> robot).
    pub fn estimate(&mut self, t: f64, pose_world_from_robot: &Pose2) {
        if t + 1e-9 < self.next_tf_t {
            return;
        }
        self.next_tf_t = t + 1.0 / TF_RECORD_HZ;
        if let Some(r) = self.mcap.as_mut() {
            let res = r.robot_transform(t, pose_world_from_robot);
            self.keep(res);
        }
    }

    /// A perception cycle's social result; `cameras`: the rig's camera names
    /// in the perception's camera order.
    pub fn social(&mut self, frame: &crate::mcap::SocialFrame, cameras: &[String]) {
        if let Some(r) = self.mcap.as_mut() {
            let res = r.social(frame, cameras);
            self.keep(res);
        }
    }

    /// The mission's one-line state; logged when it changes.
    pub fn mission_state(&mut self, t: f64, state: &str) {
        if state == self.mission {
            return;
        }
        self.mission = state.to_string();
        if let Some(r) = self.mcap.as_mut() {
            let res = r.log_as(t, "mission", state);
            self.keep(res);
        }
    }

    /// One decision of the mission (what it decided and why), as it is
    /// taken: a `foxglove.Log` named `mission.decision`.
    pub fn mission_decision(&mut self, t: f64, what: &str) {
        if let Some(r) = self.mcap.as_mut() {
            let res = r.log_as(t, "mission.decision", what);
            self.keep(res);
        }
    }

    /// An occupancy grid (0 free .. 100 occupied, row-major from `origin`).
    pub fn occupancy(&mut self, t: f64, origin: &Pose2, cell_m: f64, columns: u32, cells: &[u8]) {
        if let Some(r) = self.mcap.as_mut() {
            let res = r.occupancy(t, origin, cell_m, columns, cells);
            self.keep(res);
        }
    }

    fn try_observe(&mut self, obs: &Observations, truth: Option<(Pose2, &[[f64; 2]])>) -> Result<()> {
        // The simulated sensor's addresses as a real installation has them.
        let (lidar_ip, host_ip) = ([192, 168, 1, 200], [192, 168, 1, 102]);
        let t = obs.time_s;
        for p in &obs.packets {
            if let Some(c) = self.pcap.as_mut() {
                c.write_udp(crate::sim::lidar::SIM_EPOCH_UNIX_S + p.stamp, (lidar_ip, p.port), (host_ip, p.port), &p.bytes)?;
            }
            if let (Some(r), true) = (self.mcap.as_mut(), self.raw_packets) {
                r.packet(p.stamp, p.port, &p.bytes)?;
            }
        }
        let Some(r) = self.mcap.as_mut() else { return Ok(()) };
        if let Some((lidar, cams)) = &self.rig {
            if t + 1e-9 >= self.next_rig_t {
                self.next_rig_t = t + 1.0 / RIG_RECORD_HZ;
                r.rig(t, lidar, cams)?;
            }
        }
        for s in &obs.sweeps {
            r.sweep(t, s)?;
        }
        for f in &obs.frames {
            r.camera(t, f)?;
        }
        if self.raw_packets || t + 1e-9 >= self.next_state_t {
            if let Some(st) = &obs.state {
                self.next_state_t = t + 1.0 / STATE_RECORD_HZ;
                if let Some((pose, peds)) = truth {
                    r.pose(t, &pose)?;
                    r.state(t, st, peds)?;
                } else {
                    r.state(t, st, &[])?;
                }
            }
        }
        Ok(())
    }

    /// Adds a log line to the recording.
    pub fn log(&mut self, t: f64, message: &str) {
        if let Some(r) = self.mcap.as_mut() {
            if let Err(e) = r.log(t, message) {
                self.first_err.get_or_insert(e);
            }
        }
    }

    /// Finishes the files; the first error of the run, if any.
    pub fn finish(self) -> Result<()> {
        if let Some(e) = self.first_err {
            return Err(e);
        }
        if let Some(r) = self.mcap {
            r.finish()?;
        }
        if let Some(c) = self.pcap {
            c.finish()?;
        }
        Ok(())
    }
}
