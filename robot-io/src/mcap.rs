//! MCAP recording and replay with Foxglove-compatible schemas.
//!
//! A small hand-written writer and reader of the MCAP container (magic,
//! Header, Schema, Channel, Message, DataEnd, Footer, magic; unchunked and
//! without a summary section, which the spec allows and readers scan). JSON
//! message encoding with `jsonschema` schemas named after Foxglove's
//! (`foxglove.PointCloud`, `foxglove.PoseInFrame`, `foxglove.ImageAnnotations`,
//! `foxglove.Log`), so Foxglove shows them; raw sensor packets go on their
//! own channels as bytes, so a replay runs them through the same drivers.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::error::{Result, RobotIoError};
use crate::types::{CameraFrame, LidarSweep, Pose2};

pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_DATA_END: u8 = 0x0F;

/// Message encoding of raw UDP payload channels.
pub const RAW_ENCODING: &str = "sheepdog.udp-payload";

fn put_str(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u32).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

/// Writes an MCAP file record by record.
pub struct McapWriter<W: Write> {
    out: W,
    next_schema: u16,
    next_channel: u16,
    seq: BTreeMap<u16, u32>,
    pub messages: u64,
}

impl<W: Write> McapWriter<W> {
    pub fn new(mut out: W) -> Result<Self> {
        out.write_all(&MAGIC)?;
        let mut h = Vec::new();
        put_str(&mut h, "");
        put_str(&mut h, "sheepdog-robot-io");
        let mut w = Self { out, next_schema: 1, next_channel: 0, seq: BTreeMap::new(), messages: 0 };
        w.record(OP_HEADER, &h)?;
        Ok(w)
    }

    fn record(&mut self, op: u8, body: &[u8]) -> Result<()> {
        self.out.write_all(&[op])?;
        self.out.write_all(&(body.len() as u64).to_le_bytes())?;
        self.out.write_all(body)?;
        Ok(())
    }

    /// Registers a schema; returns its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        let id = self.next_schema;
        self.next_schema += 1;
        let mut b = Vec::new();
        b.extend_from_slice(&id.to_le_bytes());
        put_str(&mut b, name);
        put_str(&mut b, encoding);
        b.extend_from_slice(&(data.len() as u32).to_le_bytes());
        b.extend_from_slice(data);
        self.record(OP_SCHEMA, &b)?;
        Ok(id)
    }

    /// Registers a channel (schema 0 = none); returns its id.
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, message_encoding: &str) -> Result<u16> {
        let id = self.next_channel;
        self.next_channel += 1;
        let mut b = Vec::new();
        b.extend_from_slice(&id.to_le_bytes());
        b.extend_from_slice(&schema_id.to_le_bytes());
        put_str(&mut b, topic);
        put_str(&mut b, message_encoding);
        b.extend_from_slice(&0u32.to_le_bytes()); // empty metadata map
        self.record(OP_CHANNEL, &b)?;
        Ok(id)
    }

    pub fn write_message(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) -> Result<()> {
        let seq = self.seq.entry(channel).or_insert(0);
        let mut b = Vec::with_capacity(22 + data.len());
        b.extend_from_slice(&channel.to_le_bytes());
        b.extend_from_slice(&seq.to_le_bytes());
        b.extend_from_slice(&log_time_ns.to_le_bytes());
        b.extend_from_slice(&log_time_ns.to_le_bytes());
        b.extend_from_slice(data);
        *seq += 1;
        self.messages += 1;
        self.record(OP_MESSAGE, &b)
    }

    pub fn finish(mut self) -> Result<W> {
        self.record(OP_DATA_END, &0u32.to_le_bytes())?;
        let mut f = Vec::new();
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&0u32.to_le_bytes());
        self.record(OP_FOOTER, &f)?;
        self.out.write_all(&MAGIC)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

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

/// A whole MCAP file read into memory.
#[derive(Debug, Clone, Default)]
pub struct McapFile {
    pub schemas: BTreeMap<u16, Schema>,
    pub channels: BTreeMap<u16, Channel>,
    pub messages: Vec<Message>,
    /// Records skipped because they were malformed (counted, not fatal).
    pub bad_records: u64,
}

struct Cur<'a> {
    b: &'a [u8],
    p: usize,
}

impl<'a> Cur<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.p..self.p.checked_add(n)?)?;
        self.p += n;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|s| u16::from_le_bytes([s[0], s[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|s| u64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]))
    }
    fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        self.take(n).map(|s| String::from_utf8_lossy(s).into_owned())
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.p.min(self.b.len())..];
        self.p = self.b.len();
        s
    }
}

impl McapFile {
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::parse(&bytes, path)
    }

    /// Parses an unchunked MCAP file. Chunked files (other writers'
    /// default) are reported as unsupported rather than misread.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        if bytes.len() < 8 || bytes[..8] != MAGIC {
            return Err(RobotIoError::malformed(path, "not an MCAP file (bad magic)"));
        }
        let mut out = McapFile::default();
        let mut c = Cur { b: bytes, p: 8 };
        loop {
            if c.p + 9 > bytes.len() {
                if c.p < bytes.len() && bytes[c.p..] != MAGIC[..bytes.len() - c.p] {
                    tracing::warn!(path = %path.display(), "MCAP ends inside a record header");
                }
                break;
            }
            let Some(op) = c.take(1).map(|s| s[0]) else { break };
            let Some(len) = c.u64() else { break };
            let Some(body) = usize::try_from(len).ok().and_then(|l| c.take(l)) else {
                tracing::warn!(path = %path.display(), "MCAP record at byte {} runs past the end ({} bytes); stopping", c.p - 9, len);
                out.bad_records += 1;
                break;
            };
            let mut r = Cur { b: body, p: 0 };
            let ok = match op {
                OP_SCHEMA => (|| {
                    let id = r.u16()?;
                    let name = r.string()?;
                    let encoding = r.string()?;
                    let n = r.u32()? as usize;
                    let data = r.take(n)?.to_vec();
                    out.schemas.insert(id, Schema { name, encoding, data });
                    Some(())
                })(),
                OP_CHANNEL => (|| {
                    let id = r.u16()?;
                    let schema_id = r.u16()?;
                    let topic = r.string()?;
                    let message_encoding = r.string()?;
                    out.channels.insert(id, Channel { schema_id, topic, message_encoding });
                    Some(())
                })(),
                OP_MESSAGE => (|| {
                    let channel_id = r.u16()?;
                    let sequence = r.u32()?;
                    let log_time_ns = r.u64()?;
                    let _publish = r.u64()?;
                    let data = r.rest().to_vec();
                    out.messages.push(Message { channel_id, sequence, log_time_ns, data });
                    Some(())
                })(),
                0x06 => return Err(RobotIoError::malformed(path, "chunked MCAP files are not supported by this reader")),
                OP_FOOTER => break,
                _ => Some(()),
            };
            if ok.is_none() {
                out.bad_records += 1;
                tracing::warn!(path = %path.display(), "malformed MCAP record (opcode {op:#04x}) skipped");
            }
        }
        Ok(out)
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
        let w = McapWriter::new(std::io::BufWriter::new(f))?;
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

    pub fn finish(self) -> Result<()> {
        self.w.finish().map(|_| ())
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

/// Feeds the recorded DIFOP/MSOP packets, in recorded order, through the
/// same decoder a live run uses.
pub fn replay_lidar(file: &McapFile) -> LidarReplay {
    let mut dec = crate::rs16::Rs16Decoder::default();
    let mut drops = crate::packets::DropCounter::new("replay");
    let mut out = LidarReplay::default();
    let raw: Vec<u16> = file.channels.iter().filter(|(_, c)| c.topic == TOPIC_MSOP || c.topic == TOPIC_DIFOP).map(|(id, _)| *id).collect();
    let difop: Vec<u16> = file.channels.iter().filter(|(_, c)| c.topic == TOPIC_DIFOP).map(|(id, _)| *id).collect();
    for m in file.messages.iter().filter(|m| raw.contains(&m.channel_id)) {
        out.packets += 1;
        if difop.contains(&m.channel_id) {
            match crate::rs16::DifopPacket::decode(&m.data) {
                Ok(d) => dec.apply_difop(&d),
                Err(e) => drops.record(&e),
            }
        } else if let Err(e) = dec.push_packet(&m.data, &mut out.sweeps) {
            drops.record(&e);
        }
    }
    out.dropped = drops.total();
    out.recorded_clouds = file.topic(TOPIC_POINTS).count() as u64;
    out
}
