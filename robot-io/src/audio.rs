//! Voice output. The cue is a neutral computer voice asking people to keep
//! their distance, made at setup time with espeak-ng when it is installed,
//! otherwise synthesised (a two-tone chime: no speech engine, no download).
//! Headless runs record play events; the `audio-device` feature plays
//! through the system's ALSA `aplay`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, RobotIoError};

pub const CUE_TEXT: &str = "Please keep your distance. Stay two metres apart. Thank you.";
pub const SAMPLE_RATE: u32 = 22_050;

/// Mono 16-bit PCM audio.
#[derive(Debug, Clone, PartialEq)]
pub struct Pcm {
    pub rate: u32,
    pub samples: Vec<i16>,
}

impl Pcm {
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / self.rate as f64
    }
}

/// Writes a RIFF/WAVE PCM16 mono file.
pub fn write_wav(path: &Path, pcm: &Pcm) -> Result<()> {
    let data_len = (pcm.samples.len() * 2) as u32;
    let mut b = Vec::with_capacity(44 + data_len as usize);
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data_len).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes()); // PCM
    b.extend_from_slice(&1u16.to_le_bytes()); // mono
    b.extend_from_slice(&pcm.rate.to_le_bytes());
    b.extend_from_slice(&(pcm.rate * 2).to_le_bytes());
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&16u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&data_len.to_le_bytes());
    for s in &pcm.samples {
        b.extend_from_slice(&s.to_le_bytes());
    }
    std::fs::write(path, b).map_err(|e| RobotIoError::file(path, e))
}

/// Reads a PCM16 WAV (mono, or the first channel of several).
pub fn read_wav(path: &Path) -> Result<Pcm> {
    let b = std::fs::read(path).map_err(|e| RobotIoError::file(path, e))?;
    parse_wav(&b, path)
}

/// Parses WAV bytes; `path` names them in errors.
pub fn parse_wav(b: &[u8], path: &Path) -> Result<Pcm> {
    let bad = |w: &str| RobotIoError::malformed(path, w.to_string());
    if b.len() < 12 || &b[0..4] != b"RIFF" || &b[8..12] != b"WAVE" {
        return Err(bad("not a RIFF/WAVE file"));
    }
    let (mut rate, mut channels, mut bits) = (0u32, 0u16, 0u16);
    let mut p = 12;
    while p + 8 <= b.len() {
        let id = &b[p..p + 4];
        let len = u32::from_le_bytes([b[p + 4], b[p + 5], b[p + 6], b[p + 7]]) as usize;
        let body = b.get(p + 8..(p + 8).saturating_add(len).min(b.len())).unwrap_or(&[]);
        if id == b"fmt " && body.len() >= 16 {
            if u16::from_le_bytes([body[0], body[1]]) != 1 {
                return Err(bad("only PCM WAV is supported"));
            }
            channels = u16::from_le_bytes([body[2], body[3]]);
            rate = u32::from_le_bytes([body[4], body[5], body[6], body[7]]);
            bits = u16::from_le_bytes([body[14], body[15]]);
        } else if id == b"data" {
            if bits != 16 || channels == 0 || rate == 0 {
                return Err(bad("expected 16-bit PCM with a fmt chunk before data"));
            }
            let step = 2 * channels as usize;
            let samples = body.chunks_exact(step).map(|c| i16::from_le_bytes([c[0], c[1]])).collect();
            return Ok(Pcm { rate, samples });
        }
        p += 8 + len + (len & 1);
    }
    Err(bad("no data chunk"))
}

/// A neutral two-tone chime (E5 then A5, soft attack and decay).
pub fn synthesize_chime(rate: u32) -> Pcm {
    let mut samples = Vec::new();
    for (freq, dur) in [(659.25f64, 0.35f64), (880.0, 0.5)] {
        let n = (dur * rate as f64) as usize;
        for i in 0..n {
            let t = i as f64 / rate as f64;
            let env = (t / 0.02).min(1.0) * (-(t / dur) * 3.0).exp();
            let v = (std::f64::consts::TAU * freq * t).sin() * 0.6 + (std::f64::consts::TAU * 2.0 * freq * t).sin() * 0.15;
            samples.push((v * env * 0.5 * i16::MAX as f64) as i16);
        }
    }
    Pcm { rate, samples }
}

/// About how long a text takes to say at espeak-ng's 150 words a minute, seconds.
pub fn spoken_duration_s(text: &str) -> f64 {
    0.5 + text.split_whitespace().count() as f64 * 60.0 / 150.0
}

/// How a cue file was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CueOrigin {
    EspeakNg,
    Chime,
}

/// Makes the default cue in `dir` (kept if it already exists).
pub fn ensure_default_cue(dir: &Path) -> Result<(PathBuf, CueOrigin)> {
    std::fs::create_dir_all(dir).map_err(|e| RobotIoError::file(dir, e))?;
    let speech = dir.join("keep-distance.wav");
    if speech.exists() {
        return Ok((speech, CueOrigin::EspeakNg));
    }
    let chime = dir.join("keep-distance-chime.wav");
    let spoken = std::process::Command::new("espeak-ng")
        .args(["-v", "en", "-s", "150", "-w"])
        .arg(&speech)
        .arg(CUE_TEXT)
        .output();
    match spoken {
        Ok(o) if o.status.success() && speech.exists() => Ok((speech, CueOrigin::EspeakNg)),
        _ => {
            tracing::info!("espeak-ng not available: using a synthesised chime as the cue");
            if !chime.exists() {
                write_wav(&chime, &synthesize_chime(SAMPLE_RATE))?;
            }
            Ok((chime, CueOrigin::Chime))
        }
    }
}

/// One cue played.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlayEvent {
    pub t: f64,
    pub cue: String,
    pub duration_s: f64,
}

/// Plays cues: headless (recording events) or on the audio device.
pub trait VoiceOutput {
    fn play(&mut self, t: f64, cue: &Path) -> Result<PlayEvent>;
}

/// Records play events instead of making sound; refuses to start a cue
/// while the previous one would still be playing (as a speaker would).
#[derive(Debug, Default)]
pub struct HeadlessVoice {
    pub events: Vec<PlayEvent>,
    busy_until: f64,
}

impl VoiceOutput for HeadlessVoice {
    fn play(&mut self, t: f64, cue: &Path) -> Result<PlayEvent> {
        let pcm = read_wav(cue)?;
        let ev = PlayEvent { t: t.max(self.busy_until), cue: cue.display().to_string(), duration_s: pcm.duration_s() };
        self.busy_until = ev.t + ev.duration_s;
        self.events.push(ev.clone());
        Ok(ev)
    }
}

/// Plays through ALSA's `aplay` (feature `audio-device`).
#[cfg(feature = "audio-device")]
#[derive(Debug, Default)]
pub struct DeviceVoice;

#[cfg(feature = "audio-device")]
impl VoiceOutput for DeviceVoice {
    fn play(&mut self, t: f64, cue: &Path) -> Result<PlayEvent> {
        let pcm = read_wav(cue)?;
        std::process::Command::new("aplay").arg("-q").arg(cue).spawn().map_err(|e| RobotIoError::file(cue, e))?;
        Ok(PlayEvent { t, cue: cue.display().to_string(), duration_s: pcm.duration_s() })
    }
}
