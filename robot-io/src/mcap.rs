//! MCAP recording and replay with Foxglove-compatible schemas.
//!
//! Written through the `mcap` crate: zstd chunks with CRCs, message
//! indexes, and a summary (schemas, channels, statistics, chunk indexes)
//! and footer when the recording finishes. Chunks close at 4 MB or one
//! second of log time and are flushed at once, so a killed process loses
//! at most the last chunk and the rest reads with any streaming reader.
//! JSON message encoding with `jsonschema` schemas named after Foxglove's
//! (`foxglove.PointCloud`, `foxglove.PoseInFrame`, `foxglove.ImageAnnotations`,
//! `foxglove.Log`), so Foxglove shows them; raw sensor packets go on their
//! own channels as bytes, so a replay runs them through the same drivers.
//! Reading streams record by record ([`McapReader`]), checks each chunk's
//! CRC and skips damaged chunks, reporting them by byte offset.

mod read;
mod write;

pub use read::{Damage, McapReader, MAX_RECORD_BYTES};
pub use write::{ChunkLimits, McapWriter};

use std::collections::BTreeMap;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::error::{Result, RobotIoError};
use crate::types::{CameraFrame, LidarSweep, Pose2};

pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];

/// Message encoding of raw UDP payload channels.
pub const RAW_ENCODING: &str = "sheepdog.udp-payload";

#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// A whole MCAP file read into memory (tests and small files; `replay`
/// streams with [`McapReader`] instead).
#[derive(Debug, Clone, Default)]
pub struct McapFile {
    pub schemas: BTreeMap<u16, Schema>,
    pub channels: BTreeMap<u16, Channel>,
    pub messages: Vec<Message>,
    /// Damaged stretches skipped (counted, not fatal).
    pub bad_records: u64,
    pub damaged: Vec<Damage>,
    /// Whether the file ends with a footer (it was finished).
    pub finished: bool,
}

impl McapFile {
    pub fn read(path: &Path) -> Result<Self> {
        Self::collect(McapReader::open(path)?)
    }

    /// Parses an MCAP file held in memory, chunked or not.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        Self::collect(McapReader::new(std::io::Cursor::new(bytes), path)?)
    }

    fn collect<R: std::io::Read + std::io::Seek>(mut r: McapReader<R>) -> Result<Self> {
        let mut messages = Vec::new();
        while let Some(m) = r.next_message()? {
            messages.push(m);
        }
        Ok(Self { schemas: r.schemas, channels: r.channels, messages, bad_records: r.damaged.len() as u64, damaged: r.damaged, finished: r.finished })
    }

    /// Messages of one topic, in file order.
    pub fn topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a Message> + 'a {
        let ids: Vec<u16> = self.channels.iter().filter(|(_, c)| c.topic == topic).map(|(id, _)| *id).collect();
        self.messages.iter().filter(move |m| ids.contains(&m.channel_id))
    }
}

/// Standard base64 (RFC 4648, with padding), for JSON byte fields.
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for ch in data.chunks(3) {
        let n = (ch[0] as u32) << 16 | (*ch.get(1).unwrap_or(&0) as u32) << 8 | *ch.get(2).unwrap_or(&0) as u32;
        s.push(T[(n >> 18) as usize & 63] as char);
        s.push(T[(n >> 12) as usize & 63] as char);
        s.push(if ch.len() > 1 { T[(n >> 6) as usize & 63] as char } else { '=' });
        s.push(if ch.len() > 2 { T[n as usize & 63] as char } else { '=' });
    }
    s
}

fn stamp(t: f64) -> serde_json::Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose_json(p: &Pose2, z: f64) -> serde_json::Value {
    let (s, c) = (p.yaw / 2.0).sin_cos();
    json!({"position": {"x": p.x, "y": p.y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c}})
}

/// Minimal JSON schemas: the Foxglove type name is what viewers key on.
fn schema_for(name: &str) -> String {
    let props = match name {
        "foxglove.PointCloud" => r#"{"timestamp":{"type":"object"},"frame_id":{"type":"string"},"pose":{"type":"object"},"point_stride":{"type":"integer"},"fields":{"type":"array"},"data":{"type":"string","contentEncoding":"base64"}}"#,
        "foxglove.PoseInFrame" => r#"{"timestamp":{"type":"object"},"frame_id":{"type":"string"},"pose":{"type":"object"}}"#,
        "foxglove.ImageAnnotations" => r#"{"circles":{"type":"array"},"points":{"type":"array"},"texts":{"type":"array"}}"#,
        "foxglove.Log" => r#"{"timestamp":{"type":"object"},"level":{"type":"integer"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"}}"#,
        _ => r#"{}"#,
    };
    format!(r#"{{"title":"{name}","type":"object","properties":{props}}}"#)
}

/// Topics a sheepdog recording uses.
pub const TOPIC_MSOP: &str = "/lidar/msop";
pub const TOPIC_DIFOP: &str = "/lidar/difop";
pub const TOPIC_POINTS: &str = "/lidar/points";
pub const TOPIC_POSE: &str = "/robot/pose";
pub const TOPIC_STATE: &str = "/robot/state";
pub const TOPIC_LOG: &str = "/log";

/// Records a run's sensors and poses into MCAP.
pub struct Recorder {
    w: McapWriter<std::io::BufWriter<std::fs::File>>,
    path: PathBuf,
    ch: BTreeMap<String, u16>,
    schemas: BTreeMap<&'static str, u16>,
    /// Record every n-th sweep as a point cloud (the raw packets, which a
    /// replay decodes, are always all recorded). A cloud is ~0.5 MB of JSON,
    /// so the default keeps 1 Hz of the 10 Hz sensor.
    pub cloud_every: u64,
    sweeps_seen: u64,
}

impl Recorder {
    pub fn create(path: &Path) -> Result<Self> {
        let f = std::fs::File::create(path).map_err(|e| RobotIoError::file(path, e))?;
        let w = McapWriter::with_limits(std::io::BufWriter::with_capacity(1 << 16, f), path, ChunkLimits::default())?;
        Ok(Self { w, path: path.to_path_buf(), ch: BTreeMap::new(), schemas: BTreeMap::new(), cloud_every: 10, sweeps_seen: 0 })
    }

    fn channel(&mut self, topic: &str, schema: Option<&'static str>) -> Result<u16> {
        if let Some(id) = self.ch.get(topic) {
            return Ok(*id);
        }
        let (sid, enc) = match schema {
            Some(name) => {
                let sid = match self.schemas.get(name) {
                    Some(s) => *s,
                    None => {
                        let s = self.w.add_schema(name, "jsonschema", schema_for(name).as_bytes())?;
                        self.schemas.insert(name, s);
                        s
                    }
                };
                (sid, "json")
            }
            None => (0, RAW_ENCODING),
        };
        let id = self.w.add_channel(sid, topic, enc)?;
        self.ch.insert(topic.to_string(), id);
        Ok(id)
    }

    fn ns(t: f64) -> u64 {
        (t.max(0.0) * 1e9).round() as u64
    }

    /// A raw UDP payload from a sensor port.
    pub fn packet(&mut self, t: f64, port: u16, bytes: &[u8]) -> Result<()> {
        let topic = if port == crate::rs16::DIFOP_PORT { TOPIC_DIFOP } else { TOPIC_MSOP };
        let id = self.channel(topic, None)?;
        self.w.write_message(id, Self::ns(t), bytes)
    }

    /// A decoded sweep as a foxglove.PointCloud in the lidar frame.
    pub fn sweep(&mut self, t: f64, sweep: &LidarSweep) -> Result<()> {
        self.sweeps_seen += 1;
        if !(self.sweeps_seen - 1).is_multiple_of(self.cloud_every.max(1)) {
            return Ok(());
        }
        let id = self.channel(TOPIC_POINTS, Some("foxglove.PointCloud"))?;
        let mut data = Vec::with_capacity(sweep.points.len() * 16);
        for p in &sweep.points {
            data.extend_from_slice(&p.x.to_le_bytes());
            data.extend_from_slice(&p.y.to_le_bytes());
            data.extend_from_slice(&p.z.to_le_bytes());
            data.push(p.intensity);
            data.push(p.ring);
            data.extend_from_slice(&[0, 0]);
        }
        let msg = json!({
            "timestamp": stamp(t),
            "frame_id": "lidar",
            "pose": pose_json(&Pose2::default(), 0.0),
            "point_stride": 16,
            "fields": [
                {"name": "x", "offset": 0, "type": 7},
                {"name": "y", "offset": 4, "type": 7},
                {"name": "z", "offset": 8, "type": 7},
                {"name": "intensity", "offset": 12, "type": 1},
                {"name": "ring", "offset": 13, "type": 1}
            ],
            "data": base64(&data),
        });
        self.json(id, t, &msg)
    }

    pub fn pose(&mut self, t: f64, pose_world: &Pose2) -> Result<()> {
        let id = self.channel(TOPIC_POSE, Some("foxglove.PoseInFrame"))?;
        self.json(id, t, &json!({"timestamp": stamp(t), "frame_id": "world", "pose": pose_json(pose_world, 0.0)}))
    }

    /// Robot state and the pedestrians' true positions, as plain JSON.
    pub fn state(&mut self, t: f64, state: &crate::types::RobotState, pedestrians: &[[f64; 2]]) -> Result<()> {
        let id = self.channel(TOPIC_STATE, Some("sheepdog.RobotState"))?;
        self.json(id, t, &json!({"state": state, "pedestrians": pedestrians}))
    }

    /// A camera's boxes as foxglove.ImageAnnotations (line loops).
    pub fn camera(&mut self, t: f64, frame: &CameraFrame) -> Result<()> {
        let topic = format!("/camera/{}/boxes", frame.camera.name);
        let id = self.channel(&topic, Some("foxglove.ImageAnnotations"))?;
        let points: Vec<_> = frame
            .truth_boxes
            .iter()
            .map(|b| {
                let [x0, y0, x1, y1] = b.bbox_px;
                json!({
                    "timestamp": stamp(t), "type": 2,
                    "points": [{"x": x0, "y": y0}, {"x": x1, "y": y0}, {"x": x1, "y": y1}, {"x": x0, "y": y1}],
                    "outline_color": {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0},
                    "outline_colors": [], "fill_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0}, "thickness": 2.0
                })
            })
            .collect();
        let texts: Vec<_> = frame
            .truth_boxes
            .iter()
            .map(|b| json!({"timestamp": stamp(t), "position": {"x": b.bbox_px[0], "y": b.bbox_px[1]}, "text": format!("person {}", b.person_id), "font_size": 12.0,
                "text_color": {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}, "background_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.5}}))
            .collect();
        self.json(id, t, &json!({"circles": [], "points": points, "texts": texts}))
    }

    pub fn log(&mut self, t: f64, message: &str) -> Result<()> {
        let id = self.channel(TOPIC_LOG, Some("foxglove.Log"))?;
        self.json(id, t, &json!({"timestamp": stamp(t), "level": 2, "message": message, "name": "sheepdog", "file": "", "line": 0}))
    }

    fn json(&mut self, id: u16, t: f64, v: &serde_json::Value) -> Result<()> {
        let bytes = serde_json::to_vec(v).map_err(|e| RobotIoError::malformed(&self.path, e.to_string()))?;
        self.w.write_message(id, Self::ns(t), &bytes)
    }

    pub fn messages(&self) -> u64 {
        self.w.messages
    }

    /// Closes the last chunk and writes the summary and footer; the file
    /// is synced so a power cut after this loses nothing.
    pub fn finish(self) -> Result<()> {
        let path = self.path.clone();
        let out = self.w.finish()?;
        let f = out.into_inner().map_err(|e| RobotIoError::file(&path, e.into_error()))?;
        f.sync_all().map_err(|e| RobotIoError::file(&path, e))
    }
}

/// What replaying a recording through the RS-16 driver gives.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LidarReplay {
    pub sweeps: Vec<LidarSweep>,
    pub packets: u64,
    pub dropped: u64,
    pub recorded_clouds: u64,
}

/// Feeds recorded DIFOP/MSOP packets, one message at a time, through the
/// same decoder a live run uses.
pub struct LidarReplayer {
    dec: crate::rs16::Rs16Decoder,
    drops: crate::packets::DropCounter,
    pub packets: u64,
    pub recorded_clouds: u64,
}

impl Default for LidarReplayer {
    fn default() -> Self {
        Self { dec: crate::rs16::Rs16Decoder::default(), drops: crate::packets::DropCounter::new("replay"), packets: 0, recorded_clouds: 0 }
    }
}

impl LidarReplayer {
    /// Takes one message on `topic`; completed sweeps go to `sweeps`.
    pub fn push(&mut self, topic: &str, m: &Message, sweeps: &mut Vec<LidarSweep>) {
        match topic {
            TOPIC_DIFOP => {
                self.packets += 1;
                match crate::rs16::DifopPacket::decode(&m.data) {
                    Ok(d) => self.dec.apply_difop(&d),
                    Err(e) => self.drops.record(&e),
                }
            }
            TOPIC_MSOP => {
                self.packets += 1;
                if let Err(e) = self.dec.push_packet(&m.data, sweeps) {
                    self.drops.record(&e);
                }
            }
            TOPIC_POINTS => self.recorded_clouds += 1,
            _ => {}
        }
    }

    pub fn dropped(&self) -> u64 {
        self.drops.total()
    }
}

/// Feeds the recorded DIFOP/MSOP packets, in recorded order, through the
/// same decoder a live run uses.
pub fn replay_lidar(file: &McapFile) -> LidarReplay {
    let mut r = LidarReplayer::default();
    let mut sweeps = Vec::new();
    for m in &file.messages {
        if let Some(c) = file.channels.get(&m.channel_id) {
            r.push(&c.topic, m, &mut sweeps);
        }
    }
    LidarReplay { sweeps, packets: r.packets, dropped: r.dropped(), recorded_clouds: r.recorded_clouds }
}

/// What a streaming replay saw, besides the sweeps it handed out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplaySummary {
    pub messages: u64,
    /// (topic, messages) per channel, in channel-id order.
    pub topics: Vec<(String, u64)>,
    pub packets: u64,
    pub sweeps: u64,
    pub recorded_clouds: u64,
    pub dropped: u64,
    /// Messages whose channel was never defined (its chunk was lost).
    pub unknown_channel: u64,
    pub damaged: Vec<Damage>,
    pub chunks: u64,
    /// Whether the file ends with a footer (it was finished).
    pub finished: bool,
}

/// Streams a recording through the RS-16 driver in constant memory: each
/// completed sweep goes to `on_sweep` (index, sweep) and is dropped; a
/// `false` from it stops the sweeps but the file is still read to the end
/// for the counts.
pub fn replay_stream<R: Read + Seek>(mut reader: McapReader<R>, mut on_sweep: impl FnMut(usize, &LidarSweep) -> bool) -> Result<ReplaySummary> {
    let mut rep = LidarReplayer::default();
    let mut out = ReplaySummary::default();
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut sweeps = Vec::new();
    let mut wanted = true;
    while let Some(m) = reader.next_message()? {
        out.messages += 1;
        *counts.entry(m.channel_id).or_insert(0) += 1;
        let Some(c) = reader.channels.get(&m.channel_id) else {
            out.unknown_channel += 1;
            continue;
        };
        rep.push(&c.topic, &m, &mut sweeps);
        for s in sweeps.drain(..) {
            wanted = wanted && on_sweep(out.sweeps as usize, &s);
            out.sweeps += 1;
        }
    }
    out.topics = counts.iter().map(|(id, n)| (reader.channels.get(id).map_or_else(|| format!("<channel {id}>"), |c| c.topic.clone()), *n)).collect();
    for (id, c) in &reader.channels {
        if !counts.contains_key(id) {
            out.topics.push((c.topic.clone(), 0));
        }
    }
    (out.packets, out.recorded_clouds, out.dropped) = (rep.packets, rep.recorded_clouds, rep.dropped());
    (out.damaged, out.chunks, out.finished) = (reader.damaged, reader.chunks, reader.finished);
    Ok(out)
}

/// What [`recover`] wrote.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recovered {
    pub messages: u64,
    /// Messages dropped because their channel's definition was lost.
    pub unknown_channel: u64,
    pub damaged: Vec<Damage>,
    /// Whether the source had a footer.
    pub source_finished: bool,
}

/// Copies every readable message of `src` (a killed or damaged recording)
/// into a new finished recording at `dst`, with summary and footer, so
/// readers that need the index (Foxglove, the official seeking readers)
/// open it. Channel ids and sequence numbers are renumbered; log times and
/// data are kept, the publish time becomes the log time.
pub fn recover(src: &Path, dst: &Path) -> Result<Recovered> {
    let mut r = McapReader::open(src)?;
    if std::fs::canonicalize(dst).ok().is_some_and(|d| std::fs::canonicalize(src).ok() == Some(d)) {
        return Err(RobotIoError::malformed(dst, "the recovered recording must not overwrite its source"));
    }
    let f = std::fs::File::create(dst).map_err(|e| RobotIoError::file(dst, e))?;
    let mut w = McapWriter::with_limits(std::io::BufWriter::with_capacity(1 << 16, f), dst, ChunkLimits::default())?;
    let (mut channels, mut schemas) = (BTreeMap::<u16, u16>::new(), BTreeMap::<u16, u16>::new());
    let mut out = Recovered::default();
    while let Some(m) = r.next_message()? {
        let id = match channels.get(&m.channel_id) {
            Some(id) => *id,
            None => {
                let Some(c) = r.channels.get(&m.channel_id) else {
                    out.unknown_channel += 1;
                    continue;
                };
                let sid = match (schemas.get(&c.schema_id), r.schemas.get(&c.schema_id)) {
                    (Some(s), _) => *s,
                    (None, Some(s)) => {
                        let id = w.add_schema(&s.name, &s.encoding, &s.data)?;
                        schemas.insert(c.schema_id, id);
                        id
                    }
                    (None, None) => 0,
                };
                let id = w.add_channel(sid, &c.topic, &c.message_encoding)?;
                channels.insert(m.channel_id, id);
                id
            }
        };
        w.write_message(id, m.log_time_ns, &m.data)?;
        out.messages += 1;
    }
    let f = w.finish()?.into_inner().map_err(|e| RobotIoError::file(dst, e.into_error()))?;
    f.sync_all().map_err(|e| RobotIoError::file(dst, e))?;
    (out.damaged, out.source_finished) = (r.damaged, r.finished);
    Ok(out)
}
