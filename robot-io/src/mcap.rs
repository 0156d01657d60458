//! MCAP recording and replay with Foxglove's protobuf schemas.
//!
//! Written through the `mcap` crate: zstd chunks with CRCs, message
//! indexes, and a summary (schemas, channels, statistics, chunk indexes)
//! and footer when the recording finishes. Chunks close at 4 MB or one
//! second of log time and are flushed at once, so a killed process loses
//! at most the last chunk and the rest reads with any streaming reader.
//! Messages are Foxglove's protobuf types with their descriptors as schemas
//! (`foxglove.PointCloud` for every sweep, `foxglove.FrameTransforms`,
//! `foxglove.CompressedImage`, `foxglove.CameraCalibration`,
//! `foxglove.ImageAnnotations`, `foxglove.SceneUpdate` for people, edges and
//! crowds, `foxglove.Grid`, `foxglove.Log`), so Foxglove shows them as they
//! are; the social result also goes as JSON; raw sensor packets, when kept,
//! go on their own channels as bytes, so a replay runs them through the
//! same drivers. Reading streams record by record ([`McapReader`]), checks
//! each chunk's CRC and skips damaged chunks, reporting them by byte offset.

pub mod fox;
#[cfg(feature = "live")]
pub mod live;
mod read;
pub mod social;
mod write;

pub use read::{Damage, McapReader, MAX_RECORD_BYTES};
pub use social::{CrowdRecord, DistanceLevel, EdgeRecord, PersonRecord, SocialFrame};
pub use write::{ChunkLimits, McapWriter};

use std::collections::BTreeMap;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use serde_json::json;

pub use social::round_to;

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

/// Topics a sheepdog recording uses.
pub const TOPIC_MSOP: &str = "/lidar/msop";
pub const TOPIC_DIFOP: &str = "/lidar/difop";
pub const TOPIC_POINTS: &str = "/lidar/points";
pub const TOPIC_POSE: &str = "/robot/pose";
pub const TOPIC_STATE: &str = "/robot/state";
pub const TOPIC_LOG: &str = "/log";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_SCENE: &str = "/perception/scene";
pub const TOPIC_SOCIAL: &str = "/perception/social";
pub const TOPIC_OCCUPANCY: &str = "/map/occupancy";

/// A camera's topics: its image, calibration, the simulator's true boxes
/// and the perception's boxes.
pub fn camera_topic(camera: &str, what: &str) -> String {
    format!("/camera/{camera}/{what}")
}

/// Message encoding and schema of the JSON channels that have no Foxglove type.
const JSON_SCHEMAS: &[(&str, &str)] = &[
    ("sheepdog.RobotState", r#"{"title":"sheepdog.RobotState","type":"object","properties":{"state":{"type":"object"},"pedestrians":{"type":"array"}}}"#),
    ("sheepdog.SocialFrame", r#"{"title":"sheepdog.SocialFrame","type":"object","properties":{"t_s":{"type":"number"},"robot_xy_yaw":{"type":"array"},"people":{"type":"array"},"edges":{"type":"array"},"crowds":{"type":"array"}}}"#),
];

/// A channel as a live viewer needs it: topic, schema and encoding.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
    pub message_encoding: String,
}

/// Where the recorder's messages go besides (or instead of) the file: a
/// live view. Messages of channels without a schema (raw packets) are not
/// sent.
pub trait LiveSink: Send {
    fn publish(&mut self, channel: &ChannelInfo, log_time_ns: u64, data: &[u8]);
}

struct RecChannel {
    mcap_id: Option<u16>,
    info: ChannelInfo,
}

/// Records a run's sensors, poses and perception into MCAP with Foxglove's
/// protobuf schemas, and/or hands the same messages to a live view.
pub struct Recorder {
    w: Option<McapWriter<std::io::BufWriter<std::fs::File>>>,
    live: Option<Box<dyn LiveSink>>,
    path: PathBuf,
    ch: BTreeMap<String, usize>,
    channels: Vec<RecChannel>,
    schemas: BTreeMap<String, u16>,
    /// Record every n-th sweep as a point cloud (1: every sweep).
    pub cloud_every: u64,
    /// How each recorded sweep is thinned.
    pub cloud: fox::CloudOptions,
    sweeps_seen: u64,
    grey: fox::GreyFrames,
    buf: Vec<u8>,
}

impl Recorder {
    pub fn create(path: &Path) -> Result<Self> {
        let f = std::fs::File::create(path).map_err(|e| RobotIoError::file(path, e))?;
        let w = McapWriter::with_limits(std::io::BufWriter::with_capacity(1 << 16, f), path, ChunkLimits::default())?;
        Ok(Self::with(Some(w), path))
    }

    /// A recorder that writes no file, only to `sink` (add one with [`Recorder::set_live`]).
    pub fn live_only(sink: Box<dyn LiveSink>) -> Self {
        let mut r = Self::with(None, Path::new("<live view>"));
        r.live = Some(sink);
        r
    }

    fn with(w: Option<McapWriter<std::io::BufWriter<std::fs::File>>>, path: &Path) -> Self {
        Self { w, live: None, path: path.to_path_buf(), ch: BTreeMap::new(), channels: Vec::new(), schemas: BTreeMap::new(), cloud_every: 1, cloud: fox::CloudOptions::default(), sweeps_seen: 0, grey: fox::GreyFrames::default(), buf: Vec::new() }
    }

    /// Also sends every message with a schema to a live view.
    pub fn set_live(&mut self, sink: Box<dyn LiveSink>) {
        self.live = Some(sink);
    }

    fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        if let Some(s) = self.schemas.get(name) {
            return Ok(*s);
        }
        let Some(w) = self.w.as_mut() else { return Ok(0) };
        let s = w.add_schema(name, encoding, data)?;
        self.schemas.insert(name.to_string(), s);
        Ok(s)
    }

    fn channel_with(&mut self, topic: &str, schema: Option<(&str, &str, &[u8])>, message_encoding: &str) -> Result<usize> {
        if let Some(i) = self.ch.get(topic) {
            return Ok(*i);
        }
        let sid = match schema {
            Some((name, enc, data)) => self.schema(name, enc, data)?,
            None => 0,
        };
        let mcap_id = match self.w.as_mut() {
            Some(w) => Some(w.add_channel(sid, topic, message_encoding)?),
            None => None,
        };
        let (schema_name, schema_encoding, schema_data) = schema.map_or((String::new(), String::new(), Vec::new()), |(n, e, d)| (n.to_string(), e.to_string(), d.to_vec()));
        let info = ChannelInfo { topic: topic.to_string(), schema_name, schema_encoding, schema_data, message_encoding: message_encoding.to_string() };
        self.channels.push(RecChannel { mcap_id, info });
        self.ch.insert(topic.to_string(), self.channels.len() - 1);
        Ok(self.channels.len() - 1)
    }

    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<()> {
        let Some(c) = self.channels.get(channel) else { return Ok(()) };
        let ns = Self::ns(t);
        if let Some(live) = self.live.as_mut() {
            if !c.info.schema_name.is_empty() {
                live.publish(&c.info, ns, data);
            }
        }
        match (self.w.as_mut(), c.mcap_id) {
            (Some(w), Some(id)) => w.write_message(id, ns, data),
            _ => Ok(()),
        }
    }

    fn ns(t: f64) -> u64 {
        (t.max(0.0) * 1e9).round() as u64
    }

    /// A Foxglove message on `topic`, protobuf-encoded with its schema.
    pub fn proto<M: ::foxglove::Encode>(&mut self, topic: &str, t: f64, msg: &M) -> Result<()> {
        let id = match self.ch.get(topic) {
            Some(id) => *id,
            None => {
                let schema = M::get_schema().ok_or_else(|| RobotIoError::malformed(&self.path, format!("{topic}: message type without a schema")))?;
                let enc = M::get_message_encoding();
                self.channel_with(topic, Some((schema.name.as_str(), schema.encoding.as_str(), schema.data.as_ref())), &enc)?
            }
        };
        self.buf.clear();
        msg.encode(&mut self.buf).map_err(|e| RobotIoError::malformed(&self.path, format!("{topic}: {e}")))?;
        let data = std::mem::take(&mut self.buf);
        let r = self.write(id, t, &data);
        self.buf = data;
        r
    }

    /// A raw UDP payload from a sensor port.
    pub fn packet(&mut self, t: f64, port: u16, bytes: &[u8]) -> Result<()> {
        let topic = if port == crate::rs16::DIFOP_PORT { TOPIC_DIFOP } else { TOPIC_MSOP };
        let id = self.channel_with(topic, None, RAW_ENCODING)?;
        self.write(id, t, bytes)
    }

    /// A decoded sweep as a foxglove.PointCloud in the lidar frame (thinned
    /// as [`Recorder::cloud`] says).
    pub fn sweep(&mut self, t: f64, sweep: &LidarSweep) -> Result<()> {
        self.sweeps_seen += 1;
        if !(self.sweeps_seen - 1).is_multiple_of(self.cloud_every.max(1)) {
            return Ok(());
        }
        let cloud = fox::point_cloud(t, sweep, &self.cloud);
        self.proto(TOPIC_POINTS, t, &cloud)
    }

    /// The robot's pose in the world as a foxglove.PoseInFrame (the
    /// simulator's true pose, or the loop's estimate on a real robot).
    pub fn pose(&mut self, t: f64, pose_world: &Pose2) -> Result<()> {
        let msg = ::foxglove::messages::PoseInFrame { timestamp: Some(fox::timestamp(t)), frame_id: fox::FRAME_WORLD.into(), pose: Some(fox::pose2(pose_world, 0.0)) };
        self.proto(TOPIC_POSE, t, &msg)
    }

    /// world -> robot from the loop's pose estimate.
    pub fn robot_transform(&mut self, t: f64, pose_world_from_robot: &Pose2) -> Result<()> {
        self.proto(TOPIC_TF, t, &fox::world_to_robot(t, pose_world_from_robot))
    }

    /// robot -> lidar and robot -> cameras, with the cameras' calibrations.
    pub fn rig(&mut self, t: f64, robot_from_lidar: &nalgebra::Isometry3<f64>, cameras: &[crate::types::CameraInfo]) -> Result<()> {
        self.proto(TOPIC_TF, t, &fox::rig_transforms(t, robot_from_lidar, cameras))?;
        for c in cameras {
            self.proto(&camera_topic(&c.name, "calibration"), t, &fox::calibration(t, c))?;
        }
        Ok(())
    }

    fn json_value(&mut self, topic: &str, schema: &str, t: f64, bytes: &[u8]) -> Result<()> {
        let data = JSON_SCHEMAS.iter().find(|(n, _)| *n == schema).map_or("{}", |(_, d)| *d);
        let id = self.channel_with(topic, Some((schema, "jsonschema", data.as_bytes())), "json")?;
        self.write(id, t, bytes)
    }

    /// Robot state and the pedestrians' true positions, as plain JSON.
    pub fn state(&mut self, t: f64, state: &crate::types::RobotState, pedestrians: &[[f64; 2]]) -> Result<()> {
        let bytes = serde_json::to_vec(&json!({"state": state, "pedestrians": pedestrians})).map_err(|e| RobotIoError::malformed(&self.path, e.to_string()))?;
        self.json_value(TOPIC_STATE, "sheepdog.RobotState", t, &bytes)
    }

    /// A camera frame: its image (JPEG; a grey frame for a simulated box
    /// camera, which has no pixels) and its true boxes, when it has any.
    pub fn camera(&mut self, t: f64, frame: &CameraFrame) -> Result<()> {
        let name = frame.camera.name.clone();
        if let Some(img) = fox::compressed_image(t, frame, &mut self.grey) {
            self.proto(&camera_topic(&name, "image"), t, &img)?;
        }
        if !frame.truth_boxes.is_empty() || frame.pixels.is_empty() {
            self.proto(&camera_topic(&name, "boxes"), t, &fox::image_annotations(t, &fox::truth_boxes(&frame.truth_boxes)))?;
        }
        Ok(())
    }

    /// A perception cycle: the social scene in 3D, the boxes on every
    /// camera's image and the result as JSON.
    pub fn social(&mut self, frame: &SocialFrame, cameras: &[String]) -> Result<()> {
        let t = frame.t_s;
        self.proto(TOPIC_SCENE, t, &fox::scene_update(frame, 0.25))?;
        for c in cameras {
            self.proto(&camera_topic(c, "detections"), t, &fox::image_annotations(t, &fox::perception_boxes(frame, c)))?;
        }
        let bytes = serde_json::to_vec(frame).map_err(|e| RobotIoError::malformed(&self.path, e.to_string()))?;
        self.json_value(TOPIC_SOCIAL, "sheepdog.SocialFrame", t, &bytes)
    }

    /// An occupancy grid (0 free .. 100 occupied) as a foxglove.Grid.
    pub fn occupancy(&mut self, t: f64, origin: &Pose2, cell_m: f64, columns: u32, cells: &[u8]) -> Result<()> {
        self.proto(TOPIC_OCCUPANCY, t, &fox::grid(t, origin, cell_m, columns, cells))
    }

    pub fn log(&mut self, t: f64, message: &str) -> Result<()> {
        self.log_as(t, "sheepdog", message)
    }

    /// An info line from the named part of the robot (`mission`, `safety`, ...).
    pub fn log_as(&mut self, t: f64, name: &str, message: &str) -> Result<()> {
        self.proto(TOPIC_LOG, t, &fox::log(t, ::foxglove::messages::log::Level::Info, name, message))
    }

    /// Messages written to the file so far.
    pub fn messages(&self) -> u64 {
        self.w.as_ref().map_or(0, |w| w.messages)
    }

    /// Closes the last chunk and writes the summary and footer; the file
    /// is synced so a power cut after this loses nothing.
    pub fn finish(self) -> Result<()> {
        let path = self.path.clone();
        let Some(w) = self.w else { return Ok(()) };
        let out = w.finish()?;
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
