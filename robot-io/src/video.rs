//! Video files and streams (mp4, webm, avi, RTSP, anything ffmpeg reads) as
//! camera frames, through the `ffmpeg` binary (Debian's `ffmpeg` package,
//! installed by scripts/install-deps.sh). ffprobe gives the size and frame
//! rate; ffmpeg decodes in a child process and pipes raw RGB frames
//! (`-f rawvideo -pix_fmt rgb24`) that are read one frame at a time, so a
//! long file or an endless stream needs one frame of memory. A decoder
//! binary rather than bindings: no C library to build against, the codecs
//! are Debian's, and a crash in a decoder cannot take the robot down.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use crate::error::{Result, RobotIoError};
use crate::types::{CameraFrame, CameraInfo, PixelFormat};

/// What ffprobe says of a source's first video stream.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    /// Frames per second (the stream's average rate), when it has one.
    pub fps: Option<f64>,
    /// Frames in the file, when the container says (streams do not).
    pub frames: Option<u64>,
}

/// Whether `source` names a network stream rather than a file.
pub fn is_stream(source: &str) -> bool {
    ["rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://", "srt://"].iter().any(|p| source.starts_with(p))
}

fn not_installed(tool: &str, e: &std::io::Error) -> RobotIoError {
    RobotIoError::Config(format!("cannot run `{tool}` ({e}): video input needs ffmpeg on the PATH (Debian: `apt-get install ffmpeg`, or `bash scripts/install-deps.sh`)"))
}

/// "30000/1001" -> 29.97; None for "0/0" and nonsense.
fn parse_rate(s: &str) -> Option<f64> {
    let (n, d) = s.split_once('/').unwrap_or((s, "1"));
    let (n, d) = (n.trim().parse::<f64>().ok()?, d.trim().parse::<f64>().ok()?);
    let r = n / d;
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Probes the first video stream of `source` with ffprobe.
pub fn probe(source: &str) -> Result<VideoInfo> {
    let path = PathBuf::from(source);
    if !is_stream(source) && !path.is_file() {
        return Err(RobotIoError::file(&path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such video file")));
    }
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "stream=width,height,avg_frame_rate,r_frame_rate,nb_frames", "-of", "json"])
        .arg(source)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| not_installed("ffprobe", &e))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        return Err(RobotIoError::malformed(&path, format!("ffprobe cannot read it: {}", first_line(&stderr))));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| RobotIoError::malformed(&path, format!("ffprobe's answer is not JSON: {e}")))?;
    let Some(s) = v["streams"].get(0) else {
        return Err(RobotIoError::malformed(&path, "no video stream"));
    };
    let dim = |k: &str| s[k].as_u64().filter(|&d| d > 0 && d <= 16384).map(|d| d as u32);
    let (Some(width), Some(height)) = (dim("width"), dim("height")) else {
        return Err(RobotIoError::malformed(&path, format!("the video stream has no usable size ({s})")));
    };
    let fps = s["avg_frame_rate"].as_str().and_then(parse_rate).or_else(|| s["r_frame_rate"].as_str().and_then(parse_rate));
    let frames = s["nb_frames"].as_str().and_then(|n| n.parse().ok());
    Ok(VideoInfo { width, height, fps, frames })
}

fn first_line(s: &str) -> String {
    let l = s.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("(no message)");
    l.chars().take(300).collect()
}

/// Decoded RGB frames of a video file or stream, in presentation order.
pub struct VideoReader {
    source: String,
    pub info: VideoInfo,
    child: Child,
    stdout: ChildStdout,
    stderr: Option<std::thread::JoinHandle<String>>,
    /// Frames delivered so far.
    pub frames_read: u64,
    done: bool,
}

impl VideoReader {
    /// Probes `source` and starts ffmpeg decoding it.
    pub fn open(source: &str) -> Result<Self> {
        let info = probe(source)?;
        let mut cmd = Command::new("ffmpeg");
        cmd.args(["-nostdin", "-hide_banner", "-loglevel", "error"]);
        if source.starts_with("rtsp") {
            // TCP: a lost UDP packet would tear frames.
            cmd.args(["-rtsp_transport", "tcp"]);
        }
        // passthrough: every decoded frame once, none duplicated or dropped
        // to hold a constant rate, so frame i is the file's frame i.
        cmd.arg("-i").arg(source).args(["-map", "0:v:0", "-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]);
        let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().map_err(|e| not_installed("ffmpeg", &e))?;
        let stdout = child.stdout.take().ok_or_else(|| RobotIoError::Config("ffmpeg: no stdout pipe".into()))?;
        // ffmpeg's messages are read aside, so a chatty decoder never blocks on a full pipe.
        let stderr = child.stderr.take().map(|mut e| {
            std::thread::spawn(move || {
                let mut s = String::new();
                let _ = e.read_to_string(&mut s);
                s
            })
        });
        Ok(Self { source: source.to_string(), info, child, stdout, stderr, frames_read: 0, done: false })
    }

    fn path(&self) -> &Path {
        Path::new(&self.source)
    }

    /// The next frame, `None` at the end of the video. A frame cut short, or
    /// ffmpeg failing, is an error naming the source and the frame.
    pub fn next_rgb(&mut self) -> Result<Option<image::RgbImage>> {
        if self.done {
            return Ok(None);
        }
        let (w, h) = (self.info.width, self.info.height);
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        let mut got = 0;
        while got < buf.len() {
            match self.stdout.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(RobotIoError::file(self.path(), e)),
            }
        }
        if got == buf.len() {
            self.frames_read += 1;
            return Ok(image::RgbImage::from_raw(w, h, buf));
        }
        self.done = true;
        let status = self.child.wait().map_err(|e| RobotIoError::file(self.path(), e))?;
        let msg = self.stderr.take().and_then(|t| t.join().ok()).unwrap_or_default();
        let why = if msg.trim().is_empty() { format!("ffmpeg {status}") } else { format!("ffmpeg {status}: {}", first_line(&msg)) };
        if got > 0 {
            return Err(RobotIoError::malformed(self.path(), format!("frame {} cut short: {got} of {} bytes ({why})", self.frames_read, buf.len())));
        }
        if self.frames_read == 0 {
            return Err(RobotIoError::malformed(self.path(), format!("no video frames decoded ({why})")));
        }
        if !status.success() {
            return Err(RobotIoError::malformed(self.path(), format!("decoding failed after {} frames ({why})", self.frames_read)));
        }
        Ok(None)
    }
}

impl Drop for VideoReader {
    fn drop(&mut self) {
        // A reader dropped early (a --limit, an endless stream) ends its decoder.
        if !self.done {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A video as a camera: frames stamped at the video's rate (or `fps`), the
/// camera's intrinsics rescaled to the video's size as an image directory's are.
pub struct VideoSource {
    pub camera: CameraInfo,
    pub fps: f64,
    reader: VideoReader,
}

impl VideoSource {
    pub fn open(source: &str, mut camera: CameraInfo, fps: Option<f64>) -> Result<Self> {
        let reader = VideoReader::open(source)?;
        let fps = fps.or(reader.info.fps).unwrap_or(10.0);
        if !(fps > 0.0 && fps.is_finite()) {
            return Err(RobotIoError::Config(format!("frame rate {fps} must be positive")));
        }
        let (w, h) = (reader.info.width, reader.info.height);
        let k = &mut camera.intrinsics;
        if k.width != w || k.height != h {
            let (sx, sy) = (w as f64 / k.width as f64, h as f64 / k.height as f64);
            (k.fx, k.cx, k.fy, k.cy, k.width, k.height) = (k.fx * sx, k.cx * sx, k.fy * sy, k.cy * sy, w, h);
        }
        Ok(Self { camera, fps, reader })
    }

    /// The next frame, `None` at the end of the video.
    pub fn next_frame(&mut self) -> Result<Option<CameraFrame>> {
        let i = self.reader.frames_read;
        Ok(self.reader.next_rgb()?.map(|rgb| CameraFrame { stamp: i as f64 / self.fps, camera: self.camera.clone(), format: PixelFormat::Rgb8, pixels: rgb.into_raw(), truth_boxes: Vec::new() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_parse_or_are_none() {
        assert_eq!(parse_rate("10/1"), Some(10.0));
        assert!((parse_rate("30000/1001").unwrap() - 29.97).abs() < 1e-3);
        assert_eq!(parse_rate("0/0"), None);
        assert_eq!(parse_rate("x"), None);
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = probe("/nonexistent/video.mp4").unwrap_err().to_string();
        assert!(e.contains("/nonexistent/video.mp4") && e.contains("no such video file"), "{e}");
    }
}
