//! A streaming MCAP reader that survives damage: records are read one at a
//! time from any `Read + Seek` (one chunk in memory at a time), each
//! chunk's CRC is checked, and a damaged or truncated chunk is reported by
//! its byte offset and skipped rather than ending the read.
//!
//! Record bodies are parsed by the `mcap` crate, so chunked files from
//! other writers (ROS 2 bags, Foxglove) read the same way; zstd, lz4 and
//! uncompressed chunks are decoded, other compressions are reported as
//! skipped chunks. When the file has a valid footer, its summary gives the
//! channels and every chunk's offset, so a corrupted record length costs
//! only that chunk; without one, the reader searches forward for the next
//! chunk header.

use std::collections::{BTreeMap, VecDeque};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use ::mcap::records::{op, Record};

use super::{Channel, Message, Schema, MAGIC};
use crate::error::{Result, RobotIoError};

/// The largest record read into memory; longer ones are reported as damage.
pub const MAX_RECORD_BYTES: u64 = 128 << 20;

/// A stretch of the file that could not be read and was skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    /// Byte offset of the damaged record from the start of the file.
    pub offset: u64,
    /// Bytes skipped from `offset`.
    pub bytes: u64,
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "byte {}: {} ({} bytes skipped)", self.offset, self.what, self.bytes)
    }
}

/// Reads messages from an MCAP file in file order.
pub struct McapReader<R: Read + Seek> {
    r: R,
    path: PathBuf,
    pos: u64,
    len: u64,
    pub schemas: BTreeMap<u16, Schema>,
    pub channels: BTreeMap<u16, Channel>,
    pending: VecDeque<Message>,
    /// Everything skipped so far.
    pub damaged: Vec<Damage>,
    /// Chunk offsets from the summary, when the footer is valid.
    chunk_offsets: Vec<u64>,
    /// Whether the file ends with a valid footer and magic.
    pub finished: bool,
    pub chunks: u64,
    done: bool,
}

impl McapReader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::new(std::io::BufReader::with_capacity(1 << 16, f), path)
    }
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

impl<R: Read + Seek> McapReader<R> {
    /// Checks the magic and reads the summary if the footer is intact.
    pub fn new(mut r: R, path: &Path) -> Result<Self> {
        let io = |e| RobotIoError::file(path, e);
        let len = r.seek(SeekFrom::End(0)).map_err(io)?;
        r.seek(SeekFrom::Start(0)).map_err(io)?;
        let mut magic = [0u8; 8];
        if len < 8 || r.read_exact(&mut magic).is_err() || magic != MAGIC {
            return Err(RobotIoError::malformed(path, "not an MCAP file (bad magic)"));
        }
        let mut me = Self {
            r,
            path: path.to_path_buf(),
            pos: 8,
            len,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            pending: VecDeque::new(),
            damaged: Vec::new(),
            chunk_offsets: Vec::new(),
            finished: false,
            chunks: 0,
            done: false,
        };
        if let Err(e) = me.read_summary() {
            tracing::warn!(path = %path.display(), "MCAP summary unreadable, reading linearly: {e}");
            me.chunk_offsets.clear();
        }
        Ok(me)
    }

    fn io(&self, e: std::io::Error) -> RobotIoError {
        RobotIoError::file(&self.path, e)
    }

    fn read_at(&mut self, at: u64, n: u64) -> Result<Vec<u8>> {
        self.r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
        let mut b = vec![0u8; n as usize];
        self.r.read_exact(&mut b).map_err(|e| self.io(e))?;
        Ok(b)
    }

    /// Footer -> summary section: schemas, channels, chunk offsets.
    fn read_summary(&mut self) -> Result<()> {
        const FOOTER: u64 = 1 + 8 + 20;
        if self.len < 8 + FOOTER + 8 {
            return Ok(());
        }
        let footer_at = self.len - 8 - FOOTER;
        let tail = self.read_at(footer_at, FOOTER + 8)?;
        if tail[29..] != MAGIC || tail[0] != op::FOOTER || le_u64(&tail[1..]) != 20 {
            return Ok(());
        }
        self.finished = true;
        let summary_start = le_u64(&tail[9..]);
        if summary_start == 0 || summary_start < 8 || summary_start > footer_at {
            return Ok(());
        }
        let mut at = summary_start;
        while at + 9 <= footer_at {
            let h = self.read_at(at, 9)?;
            let n = le_u64(&h[1..]);
            if n > footer_at - at - 9 || n > MAX_RECORD_BYTES {
                return Err(RobotIoError::malformed(&self.path, format!("summary record at byte {at} runs past the footer")));
            }
            let body = self.read_at(at + 9, n)?;
            match ::mcap::parse_record(h[0], &body) {
                Ok(Record::ChunkIndex(ci)) if ci.chunk_start_offset < self.len => self.chunk_offsets.push(ci.chunk_start_offset),
                Ok(rec) => self.definition(rec),
                Err(e) => return Err(RobotIoError::malformed(&self.path, format!("summary record at byte {at}: {e}"))),
            }
            at += 9 + n;
        }
        self.chunk_offsets.sort_unstable();
        Ok(())
    }

    /// Takes a schema or channel definition; ignores other records.
    fn definition(&mut self, rec: Record<'_>) {
        match rec {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, Schema { name: header.name, encoding: header.encoding, data: data.into_owned() });
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, Channel { schema_id: c.schema_id, topic: c.topic, message_encoding: c.message_encoding });
            }
            _ => {}
        }
    }

    /// The next message, or `None` at the end. Damage is recorded in
    /// [`Self::damaged`] and skipped; only I/O errors are returned.
    pub fn next_message(&mut self) -> Result<Option<Message>> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Ok(Some(m));
            }
            if self.done {
                return Ok(None);
            }
            self.step()?;
        }
    }

    fn damage(&mut self, offset: u64, bytes: u64, what: String) {
        // the caller reports damage (it is returned); a log line would say it twice
        tracing::debug!(path = %self.path.display(), "MCAP damage at byte {offset}: {what}");
        self.damaged.push(Damage { offset, bytes, what });
    }

    /// After damage at `at`: continue at the next chunk the summary knows,
    /// else at the next chunk header found by search, else stop.
    fn resync(&mut self, at: u64, what: String) -> Result<()> {
        let next = match self.chunk_offsets.iter().find(|&&o| o > at) {
            Some(&o) => Some(o),
            None if self.chunk_offsets.is_empty() => self.search_chunk(at + 1)?,
            None => None,
        };
        let to = next.unwrap_or(self.len);
        self.damage(at, to - at, what);
        self.pos = to;
        self.done = next.is_none();
        Ok(())
    }

    /// Whether `b` (at least 9 + 36 bytes) starts a plausible chunk record
    /// whose end lies inside the file.
    fn looks_like_chunk(&self, at: u64, b: &[u8]) -> bool {
        if b.len() < 45 || b[0] != op::CHUNK {
            return false;
        }
        let n = le_u64(&b[1..]);
        let clen = u32::from_le_bytes([b[37], b[38], b[39], b[40]]) as u64;
        if clen > 4 || n > MAX_RECORD_BYTES || at + 9 + n > self.len || b.len() < 45 + clen as usize + 8 {
            return false;
        }
        let c = &b[41..41 + clen as usize];
        let compressed = le_u64(&b[41 + clen as usize..]);
        matches!(c, b"" | b"zstd" | b"lz4") && 8 + 8 + 8 + 4 + 4 + clen + 8 + compressed == n
    }

    /// Searches forward from `from` for the next plausible chunk record.
    fn search_chunk(&mut self, from: u64) -> Result<Option<u64>> {
        const WIN: u64 = 1 << 20;
        const PEEK: u64 = 64;
        let mut at = from;
        while at + 45 <= self.len {
            let n = WIN.min(self.len - at);
            let b = self.read_at(at, n)?;
            let scan = if at + n < self.len { n.saturating_sub(PEEK) } else { n };
            for i in 0..scan as usize {
                if b[i] == op::CHUNK && self.looks_like_chunk(at + i as u64, &b[i..]) {
                    return Ok(Some(at + i as u64));
                }
            }
            at += scan.max(1);
        }
        Ok(None)
    }

    /// Reads the record at `pos`.
    fn step(&mut self) -> Result<()> {
        let at = self.pos;
        let left = self.len - at;
        if left < 9 {
            if left > 0 && !(self.finished && left == 8) {
                self.damage(at, left, "file ends inside a record header (truncated)".into());
            }
            self.done = true;
            return Ok(());
        }
        let h = self.read_at(at, 9)?;
        let (opcode, n) = (h[0], le_u64(&h[1..]));
        if opcode == 0 || (0x10..0x80).contains(&opcode) {
            return self.resync(at, format!("invalid opcode {opcode:#04x}"));
        }
        if n > left - 9 {
            return self.resync(at, format!("record (opcode {opcode:#04x}) of {n} bytes runs past the end of the file (truncated)"));
        }
        if n > MAX_RECORD_BYTES {
            return self.resync(at, format!("record (opcode {opcode:#04x}) of {n} bytes exceeds the {MAX_RECORD_BYTES}-byte limit"));
        }
        if opcode != op::CHUNK && self.chunk_offsets.binary_search(&at).is_ok() {
            return self.resync(at, format!("the summary indexes a chunk here but the record has opcode {opcode:#04x}"));
        }
        if matches!(opcode, op::FOOTER | op::DATA_END) && self.chunk_offsets.last().is_some_and(|&o| o > at) {
            return self.resync(at, format!("data section ends (opcode {opcode:#04x}) before the last chunk the summary indexes"));
        }
        self.pos = at + 9 + n;
        match opcode {
            op::FOOTER | op::DATA_END => self.done = true,
            op::CHUNK | op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                let body = self.read_at(at + 9, n)?;
                match ::mcap::parse_record(opcode, &body) {
                    Ok(Record::Chunk { header, data }) => self.chunk(at, 9 + n, &header, &data),
                    Ok(Record::Message { header, data }) => self.pending.push_back(Message { channel_id: header.channel_id, sequence: header.sequence, log_time_ns: header.log_time, data: data.into_owned() }),
                    Ok(rec) => self.definition(rec),
                    Err(e) => return self.resync(at, format!("malformed record (opcode {opcode:#04x}): {e}")),
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Decompresses and CRC-checks a chunk, then queues its messages.
    fn chunk(&mut self, at: u64, bytes: u64, header: &::mcap::records::ChunkHeader, data: &[u8]) {
        self.chunks += 1;
        let out = match decompress(header, data) {
            Ok(o) => o,
            Err(what) => return self.damage(at, bytes, what),
        };
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&out);
            if crc != header.uncompressed_crc {
                return self.damage(at, bytes, format!("chunk CRC mismatch (stored {:#010x}, computed {crc:#010x})", header.uncompressed_crc));
            }
        }
        let mut p = 0usize;
        let mut queued = Vec::new();
        while p < out.len() {
            let Some(h) = out.get(p..p + 9) else { return self.damage(at, bytes, format!("chunk record header cut at uncompressed byte {p}")) };
            let n = le_u64(&h[1..]);
            let Some(body) = usize::try_from(n).ok().and_then(|n| out.get(p + 9..(p + 9).checked_add(n)?)) else {
                return self.damage(at, bytes, format!("chunk record at uncompressed byte {p} runs past the chunk"));
            };
            match ::mcap::parse_record(h[0], body) {
                Ok(Record::Message { header, data }) => queued.push(Message { channel_id: header.channel_id, sequence: header.sequence, log_time_ns: header.log_time, data: data.into_owned() }),
                Ok(rec) => self.definition(rec),
                Err(e) => return self.damage(at, bytes, format!("chunk record at uncompressed byte {p}: {e}")),
            }
            p += 9 + n as usize;
        }
        self.pending.extend(queued);
    }
}

fn decompress(header: &::mcap::records::ChunkHeader, data: &[u8]) -> std::result::Result<Vec<u8>, String> {
    if header.uncompressed_size > MAX_RECORD_BYTES {
        return Err(format!("chunk claims {} uncompressed bytes, over the {MAX_RECORD_BYTES}-byte limit", header.uncompressed_size));
    }
    let size = header.uncompressed_size as usize;
    let out = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd chunk does not decompress: {e}"))?,
        "lz4" => {
            // read one byte past the claimed size, so a longer stream is caught below
            let mut out = Vec::with_capacity(size);
            std::io::Read::take(lz4_flex::frame::FrameDecoder::new(data), size as u64 + 1).read_to_end(&mut out).map_err(|e| format!("lz4 chunk does not decompress: {e}"))?;
            out
        }
        other => return Err(format!("chunk compression {other:?} is not supported")),
    };
    if out.len() != size {
        return Err(format!("chunk decompresses to {} bytes, header says {size}", out.len()));
    }
    Ok(out)
}
