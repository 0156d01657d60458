//! Whole-capture workflows shared by the command line: decode a pcap through
//! the RS-16 driver, convert a pcap or live UDP into MCAP, and run the
//! simulator while recording MCAP and/or pcap.

use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::error::Result;
use crate::mcap::Recorder;
use crate::packets::DropCounter;
use crate::pcap::{PcapReader, PcapWriter};
use crate::rs16::{DifopPacket, Rs16Decoder, DIFOP_MAGIC, DIFOP_PORT, MSOP_MAGIC, MSOP_PORT};
use crate::sim::{run, RunOptions, Scenario, SimEvent, SimReport};
use crate::types::LidarSweep;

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

/// Records live RS-16 traffic from UDP ports for `duration`.
pub fn record_udp(msop_port: u16, difop_port: u16, duration: Duration, mcap: &Path) -> Result<CaptureStats> {
    let msop = UdpSocket::bind(("0.0.0.0", msop_port))?;
    let difop = UdpSocket::bind(("0.0.0.0", difop_port))?;
    msop.set_read_timeout(Some(Duration::from_millis(20)))?;
    difop.set_nonblocking(true)?;
    let mut rec = Recorder::create(mcap)?;
    let mut pipe = LidarPipeline::default();
    let start = Instant::now();
    let mut buf = vec![0u8; 2048];
    while start.elapsed() < duration {
        let t = start.elapsed().as_secs_f64();
        for (sock, port) in [(&msop, MSOP_PORT), (&difop, DIFOP_PORT)] {
            match sock.recv_from(&mut buf) {
                Ok((n, _)) => {
                    rec.packet(t, port, &buf[..n])?;
                    let sweeps: Vec<LidarSweep> = pipe.push(&buf[..n]).collect();
                    for s in &sweeps {
                        rec.sweep(t, s)?;
                    }
                }
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
    pipe.finish();
    rec.finish()?;
    Ok(pipe.stats)
}

/// Runs the simulator, optionally recording MCAP and/or a pcap of the
/// LiDAR traffic. Recording errors stop nothing mid-run; the first one is
/// returned at the end.
pub fn run_sim_recorded(scn: &Scenario, speed: Option<f64>, png: Option<&Path>, mcap: Option<&Path>, pcap: Option<&Path>, progress: bool) -> Result<SimReport> {
    run_sim_recorded_with(scn, speed, png, mcap, pcap, progress, 10, None)
}

/// As [`run_sim_recorded`], recording every `cloud_every`-th sweep as a point
/// cloud, and handing every event to `observer` too (the perception cycle
/// of `sheepdog sim` listens there).
#[allow(clippy::too_many_arguments)]
pub fn run_sim_recorded_with(
    scn: &Scenario,
    speed: Option<f64>,
    png: Option<&Path>,
    mcap: Option<&Path>,
    pcap: Option<&Path>,
    progress: bool,
    cloud_every: u64,
    mut observer: Option<&mut dyn FnMut(SimEvent<'_>)>,
) -> Result<SimReport> {
    let mut rec = mcap.map(Recorder::create).transpose()?;
    if let Some(r) = rec.as_mut() {
        r.cloud_every = cloud_every;
    }
    let mut cap = pcap.map(PcapWriter::create).transpose()?;
    let mut first_err: Option<crate::RobotIoError> = None;
    let lidar_ip = ([192, 168, 1, 200], 0u16);
    let host_ip = [192, 168, 1, 102];
    let want_obs = mcap.is_some() || pcap.is_some() || observer.is_some();
    let report = {
        let mut obs = |e: SimEvent<'_>| {
            if let Some(o) = observer.as_mut() {
                o(e);
            }
            let r = (|| -> Result<()> {
                match e {
                    SimEvent::Packet { t, port, bytes } => {
                        if let Some(c) = cap.as_mut() {
                            c.write_udp(crate::sim::lidar::SIM_EPOCH_UNIX_S + t, (lidar_ip.0, port), (host_ip, port), bytes)?;
                        }
                        if let Some(r) = rec.as_mut() {
                            r.packet(t, port, bytes)?;
                        }
                    }
                    SimEvent::Sweep { t, sweep, .. } => {
                        if let Some(r) = rec.as_mut() {
                            r.sweep(t, sweep)?;
                        }
                    }
                    SimEvent::Camera { t, frame } => {
                        if let Some(r) = rec.as_mut() {
                            r.camera(t, frame)?;
                        }
                    }
                    SimEvent::State { t, state, pose_world, pedestrians } => {
                        if let Some(r) = rec.as_mut() {
                            r.pose(t, &pose_world)?;
                            r.state(t, state, pedestrians)?;
                        }
                    }
                }
                Ok(())
            })();
            if let Err(e) = r {
                first_err.get_or_insert(e);
            }
        };
        run(scn, RunOptions { speed, png: png.map(|p| p.to_path_buf()), observer: if want_obs { Some(&mut obs) } else { None }, progress })?
    };
    if let Some(e) = first_err {
        return Err(e);
    }
    if let Some(mut r) = rec {
        r.log(report.sim_seconds, &format!("sim seed {} finished: {} sweeps, {} collisions", report.seed, report.lidar_sweeps, report.collisions))?;
        r.finish()?;
    }
    if let Some(c) = cap {
        c.finish()?;
    }
    Ok(report)
}
