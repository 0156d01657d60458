//! The real robot behind the `Robot` interface: the Laikago's high-level
//! UDP link, the RS-16 on UDP (MSOP and DIFOP ports, packets only from the
//! sensor's address), the cameras (image directories, video files and
//! streams through ffmpeg, box cameras on UDP, V4L2 with the `v4l2`
//! feature), paced by the wall clock.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::box_camera::BoxCameraReceiver;
use crate::camera::ImageDirSource;
use crate::error::{Result, RobotIoError};
use crate::laikago::{LaikagoLink, LinkConfig};
use crate::lidar_rx::LidarReceiver;
use crate::robot::{LinkStats, Observations, Robot, VoiceCue, VoiceState};
use crate::types::{CameraFrame, CameraInfo, VelocityCommand};

/// Where one camera's frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSource {
    /// Box frames on UDP (`sheepdog sim --serve`'s cameras).
    Udp(SocketAddr),
    /// Pictures from a directory, at a frame rate.
    Dir { path: PathBuf, fps: f64 },
    /// A Video4Linux2 device.
    V4l2(PathBuf),
    /// A video file or stream (mp4, webm, rtsp://...), decoded by ffmpeg at its own rate.
    Video(String),
}

impl CameraSource {
    /// `udp:HOST:PORT`, `dir:PATH`, `v4l2:/dev/videoN`, `video:FILE|URL`.
    pub fn parse(spec: &str) -> std::result::Result<Self, String> {
        let (kind, rest) = spec.split_once(':').ok_or_else(|| format!("camera source `{spec}`: expected udp:HOST:PORT, dir:PATH, v4l2:DEVICE or video:FILE|URL"))?;
        match kind {
            "udp" => rest.parse().map(Self::Udp).map_err(|_| format!("camera source `{spec}`: `{rest}` is not HOST:PORT")),
            "dir" => Ok(Self::Dir { path: rest.into(), fps: 10.0 }),
            "v4l2" => Ok(Self::V4l2(rest.into())),
            "video" if !rest.is_empty() => Ok(Self::Video(rest.into())),
            "video" => Err(format!("camera source `{spec}`: video: needs a file or URL")),
            other => Err(format!("camera source `{spec}`: unknown kind `{other}` (udp, dir, v4l2, video)")),
        }
    }

    /// Whether the camera delivers pictures (for the detector) rather than boxes.
    pub fn gives_pictures(&self) -> bool {
        !matches!(self, Self::Udp(_))
    }
}

/// Everything the real robot's drivers need (from `robot.toml`).
#[derive(Debug, Clone)]
pub struct RealRobotSetup {
    pub link_local: SocketAddr,
    pub link_robot: SocketAddr,
    pub link: LinkConfig,
    pub lidar_msop: SocketAddr,
    pub lidar_difop: SocketAddr,
    pub lidar_sensor: Option<IpAddr>,
    pub cameras: Vec<(CameraInfo, CameraSource)>,
    /// The loop's period, seconds.
    pub step_s: f64,
    /// Where the cue's WAV is made (espeak-ng's neutral voice, else a chime).
    pub cue_dir: PathBuf,
}

enum CameraDriver {
    Udp(BoxCameraReceiver),
    Dir { source: ImageDirSource, next_t: f64 },
    Video { source: crate::video::VideoSource, next_t: f64 },
    #[cfg(feature = "v4l2")]
    V4l2(crate::v4l2::V4l2Camera),
}

pub struct RealRobot {
    rig: Vec<CameraInfo>,
    link: LaikagoLink,
    msop: LidarReceiver,
    difop: LidarReceiver,
    cameras: Vec<CameraDriver>,
    step_s: f64,
    start: Instant,
    next_tick: Duration,
    cue_dir: PathBuf,
    cue: Option<PathBuf>,
    #[cfg(feature = "audio-device")]
    speaker: crate::audio::DeviceVoice,
    #[cfg(not(feature = "audio-device"))]
    speaker: crate::audio::HeadlessVoice,
    voice_busy_until: f64,
}

impl RealRobot {
    /// Opens every driver; nothing is sent until the first step.
    pub fn open(setup: &RealRobotSetup) -> Result<Self> {
        if !(setup.step_s > 0.0 && setup.step_s <= 0.1) {
            return Err(RobotIoError::Config(format!("loop period {} s must be in (0, 0.1]", setup.step_s)));
        }
        let link = LaikagoLink::bind(setup.link_local, setup.link_robot, setup.link)?;
        let msop = LidarReceiver::bind(setup.lidar_msop, setup.lidar_sensor)?;
        let difop = LidarReceiver::bind(setup.lidar_difop, setup.lidar_sensor)?;
        let mut cameras = Vec::new();
        for (info, source) in &setup.cameras {
            cameras.push(match source {
                CameraSource::Udp(addr) => CameraDriver::Udp(BoxCameraReceiver::bind(*addr, vec![info.clone()], None)?),
                CameraSource::Dir { path, fps } => CameraDriver::Dir { source: ImageDirSource::open(path, info.clone(), *fps)?, next_t: 0.0 },
                CameraSource::Video(src) => CameraDriver::Video { source: crate::video::VideoSource::open(src, info.clone(), None)?, next_t: 0.0 },
                #[cfg(feature = "v4l2")]
                CameraSource::V4l2(dev) => CameraDriver::V4l2(crate::v4l2::V4l2Camera::open(dev, info.intrinsics.width, info.intrinsics.height, info.clone())?),
                #[cfg(not(feature = "v4l2"))]
                CameraSource::V4l2(dev) => return Err(RobotIoError::Config(format!("camera {}: {} needs a build with the `v4l2` feature", info.name, dev.display()))),
            });
        }
        let rig = setup.cameras.iter().map(|(c, _)| c.clone()).collect();
        Ok(Self {
            rig,
            link,
            msop,
            difop,
            cameras,
            step_s: setup.step_s,
            start: Instant::now(),
            next_tick: Duration::ZERO,
            cue_dir: setup.cue_dir.clone(),
            cue: None,
            speaker: Default::default(),
            voice_busy_until: f64::NEG_INFINITY,
        })
    }

    /// Waits until the link, the LiDAR and every camera have delivered, or
    /// `timeout` passes: then an error naming what is silent. Sends zero
    /// velocity meanwhile (the link's heartbeat).
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<()> {
        let (mut state, mut sweep) = (false, false);
        let mut frames = vec![false; self.rig.len()];
        let stand = VelocityCommand { mode: crate::types::RobotMode::Walk, ..Default::default() };
        while self.start.elapsed() < timeout {
            let obs = self.step(&VelocityCommand { stamp: self.time_s(), ..stand })?;
            state |= obs.state.is_some();
            sweep |= !obs.sweeps.is_empty();
            for f in &obs.frames {
                if let Some(seen) = frames.get_mut(f.camera.id as usize) {
                    *seen = true;
                }
            }
            if state && sweep && frames.iter().all(|f| *f) {
                return Ok(());
            }
        }
        let mut silent = Vec::new();
        if !state {
            silent.push(format!("the Laikago link (no HighState from {})", self.link_target()));
        }
        if !sweep {
            silent.push("the RS-16 (no complete sweep)".to_string());
        }
        silent.extend(self.rig.iter().zip(&frames).filter(|(_, seen)| !**seen).map(|(c, _)| format!("camera {}", c.name)));
        Err(RobotIoError::Config(format!("not starting: no answer within {:.1} s from {}", timeout.as_secs_f64(), silent.join(", "))))
    }

    fn link_target(&self) -> String {
        self.link.target().to_string()
    }

    fn collect_frames(&mut self, now: f64, out: &mut Vec<CameraFrame>) -> Result<()> {
        for cam in &mut self.cameras {
            match cam {
                CameraDriver::Udp(rx) => rx.drain(out)?,
                CameraDriver::Dir { source, next_t } => {
                    if now >= *next_t {
                        *next_t = now + 1.0 / source.fps;
                        if let Some(mut f) = source.next_frame() {
                            f.stamp = now;
                            out.push(f);
                        }
                    }
                }
                // A video plays at its own rate on the wall clock and ends with its last frame.
                CameraDriver::Video { source, next_t } => {
                    if now >= *next_t {
                        *next_t = now + 1.0 / source.fps;
                        if let Some(mut f) = source.next_frame()? {
                            f.stamp = now;
                            out.push(f);
                        }
                    }
                }
                #[cfg(feature = "v4l2")]
                CameraDriver::V4l2(dev) => {
                    let mut f = dev.next_frame()?;
                    f.stamp = now;
                    out.push(f);
                }
            }
        }
        Ok(())
    }
}

impl Robot for RealRobot {
    fn cameras(&self) -> &[CameraInfo] {
        &self.rig
    }

    fn step(&mut self, command: &VelocityCommand) -> Result<Observations> {
        let now = self.time_s();
        self.link.command(*command, now);
        self.link.tick(now)?;
        self.next_tick += Duration::from_secs_f64(self.step_s);
        let wait = self.next_tick.saturating_sub(self.start.elapsed());
        if wait.is_zero() {
            // Behind the clock: restart the cadence instead of bursting.
            self.next_tick = self.start.elapsed();
        } else {
            std::thread::sleep(wait);
        }
        let t = self.time_s();
        self.link.receive(t)?;
        let voice = if t < self.voice_busy_until { VoiceState::Playing } else { VoiceState::Idle };
        let mut obs = Observations { time_s: t, state: self.link.last_state.take(), voice, ..Default::default() };
        self.msop.drain(t, &mut obs.sweeps, &mut obs.packets)?;
        // DIFOP carries the calibration; its sweeps (none) and packets join the MSOP's.
        let mut none = Vec::new();
        self.difop.drain(t, &mut none, &mut obs.packets)?;
        self.collect_frames(t, &mut obs.frames)?;
        Ok(obs)
    }

    fn halt(&mut self) -> Result<()> {
        let now = self.time_s();
        let stop = VelocityCommand { stamp: now, mode: crate::types::RobotMode::Walk, ..Default::default() };
        self.link.send_now(&stop, now)?;
        Ok(())
    }

    /// Plays the recorded cue (made on first use; without the
    /// `audio-device` feature the play is logged, not heard).
    fn say(&mut self, cue: &VoiceCue) -> Result<()> {
        use crate::audio::VoiceOutput;
        let wav = match &self.cue {
            Some(p) => p.clone(),
            None => {
                let (p, origin) = crate::audio::ensure_default_cue(&self.cue_dir)?;
                tracing::info!("voice cue file {} ({origin:?})", p.display());
                self.cue = Some(p.clone());
                p
            }
        };
        let t = self.time_s();
        let played = self.speaker.play(t, &wav)?;
        self.voice_busy_until = played.t + played.duration_s;
        tracing::info!(crowd = cue.crowd_id, "voice cue: {}", cue.text);
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn link_stats(&self) -> LinkStats {
        LinkStats {
            commands_sent: self.link.sent,
            states_received: self.link.received,
            lidar_packets: self.msop.packets() + self.difop.packets(),
            dropped_packets: self.msop.dropped() + self.difop.dropped() + self.link.drops.total(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_sources_parse_or_say_why() {
        assert_eq!(CameraSource::parse("udp:127.0.0.1:7600").unwrap(), CameraSource::Udp("127.0.0.1:7600".parse().unwrap()));
        assert_eq!(CameraSource::parse("dir:/data/cam0").unwrap(), CameraSource::Dir { path: "/data/cam0".into(), fps: 10.0 });
        assert!(CameraSource::parse("udp:7600").unwrap_err().contains("HOST:PORT"));
        assert!(CameraSource::parse("rtsp:x").unwrap_err().contains("unknown kind"));
        assert_eq!(CameraSource::parse("video:rtsp://10.0.0.5/cam").unwrap(), CameraSource::Video("rtsp://10.0.0.5/cam".into()));
        assert!(CameraSource::parse("video:").unwrap_err().contains("needs a file"));
        assert!(!CameraSource::parse("udp:127.0.0.1:7600").unwrap().gives_pictures());
        assert!(CameraSource::parse("dir:/x").unwrap().gives_pictures());
        assert!(CameraSource::parse("/dev/video0").unwrap_err().contains("expected"));
    }
}
