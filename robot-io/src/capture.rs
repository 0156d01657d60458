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

/// Records a run of the control loop (real or simulated) as it goes: raw
/// LiDAR packets to MCAP and/or pcap, sweeps (every `cloud_every`-th as a
/// point cloud), camera frames, the Laikago state and, from a simulator,
/// the true pose and pedestrians. A recording error stops nothing mid-run;
/// the first one is returned by [`RunRecorder::finish`].
pub struct RunRecorder {
    mcap: Option<Recorder>,
    pcap: Option<PcapWriter<std::io::BufWriter<std::fs::File>>>,
    first_err: Option<crate::RobotIoError>,
    next_state_t: f64,
}

/// The state and true pose go into the recording at this rate, Hz.
const STATE_RECORD_HZ: f64 = 2.0;

impl RunRecorder {
    pub fn create(mcap: Option<&Path>, pcap: Option<&Path>, cloud_every: u64) -> Result<Self> {
        let mut mcap = mcap.map(Recorder::create).transpose()?;
        if let Some(r) = mcap.as_mut() {
            r.cloud_every = cloud_every;
        }
        Ok(Self { mcap, pcap: pcap.map(PcapWriter::create).transpose()?, first_err: None, next_state_t: 0.0 })
    }

    /// Whether the robot must keep its raw packets for this recorder.
    pub fn wants_packets(&self) -> bool {
        self.mcap.is_some() || self.pcap.is_some()
    }

    /// Records one step's observations; `truth`: the simulator's true pose
    /// and pedestrian positions, when there is a simulator.
    pub fn observe(&mut self, obs: &Observations, truth: Option<(Pose2, &[[f64; 2]])>) {
        if !self.wants_packets() {
            return;
        }
        if let Err(e) = self.try_observe(obs, truth) {
            self.first_err.get_or_insert(e);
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
            if let Some(r) = self.mcap.as_mut() {
                r.packet(p.stamp, p.port, &p.bytes)?;
            }
        }
        let Some(r) = self.mcap.as_mut() else { return Ok(()) };
        for s in &obs.sweeps {
            r.sweep(t, s)?;
        }
        for f in &obs.frames {
            r.camera(t, f)?;
        }
        if t + 1e-9 >= self.next_state_t {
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
