//! The MCAP writer: the `mcap` crate's chunked writer (zstd chunks with
//! CRCs, message indexes, a summary with chunk indexes and statistics, and
//! the footer on `finish`), with chunks cut by this module so every closed
//! chunk reaches the output at once.
//!
//! Chunks are buffered whole in memory and written in one piece when they
//! close (the crate's non-seeking mode), then the output is flushed: a
//! process killed at any moment leaves complete chunks followed by at most
//! one partly written record, which a streaming reader stops at.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use ::mcap::records::MessageHeader;
use ::mcap::write::NoSeek;

use crate::error::{Result, RobotIoError};

/// When a chunk closes: once it holds this many uncompressed message bytes,
/// or before a message that would make it span this much log time. A crash
/// loses at most one chunk, so these bound the loss (one second of a
/// sheepdog recording is about 1.5 MB).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChunkLimits {
    pub bytes: u64,
    pub span_ns: u64,
}

impl Default for ChunkLimits {
    fn default() -> Self {
        Self { bytes: 4 << 20, span_ns: 1_000_000_000 }
    }
}

/// Maps the crate's error onto this crate's, naming the file.
pub(crate) fn mcap_err(path: &Path, e: ::mcap::McapError) -> RobotIoError {
    match e {
        ::mcap::McapError::Io(io) => RobotIoError::file(path, io),
        other => RobotIoError::malformed(path, format!("MCAP: {other}")),
    }
}

/// Writes an MCAP file: schemas, channels and messages into compressed,
/// CRC-checked chunks; summary and footer on [`McapWriter::finish`].
pub struct McapWriter<W: Write> {
    w: ::mcap::Writer<NoSeek<W>>,
    path: PathBuf,
    limits: ChunkLimits,
    seq: BTreeMap<u16, u32>,
    chunk_bytes: u64,
    chunk_start_ns: Option<u64>,
    pub messages: u64,
    /// Chunks closed so far (the last open one not counted).
    pub chunks: u64,
}

impl<W: Write> McapWriter<W> {
    /// A writer into `out` with the default chunk limits.
    pub fn new(out: W) -> Result<Self> {
        Self::with_limits(out, Path::new("<mcap output>"), ChunkLimits::default())
    }

    /// A writer into `out`; `path` names the output in errors.
    pub fn with_limits(out: W, path: &Path, limits: ChunkLimits) -> Result<Self> {
        let opts = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .library("sheepdog-robot-io")
            .chunk_size(None)
            .disable_seeking(true)
            .compression_threads(0);
        let w = opts.create(NoSeek::new(out)).map_err(|e| mcap_err(path, e))?;
        Ok(Self { w, path: path.to_path_buf(), limits, seq: BTreeMap::new(), chunk_bytes: 0, chunk_start_ns: None, messages: 0, chunks: 0 })
    }

    /// Registers a schema; returns its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        self.w.add_schema(name, encoding, data).map_err(|e| mcap_err(&self.path, e))
    }

    /// Registers a channel (schema 0 = none); returns its id.
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, message_encoding: &str) -> Result<u16> {
        self.w.add_channel(schema_id, topic, message_encoding, &BTreeMap::new()).map_err(|e| mcap_err(&self.path, e))
    }

    /// Writes one message (log and publish time the same) and closes the
    /// chunk when it reaches the limits.
    pub fn write_message(&mut self, channel: u16, log_time_ns: u64, data: &[u8]) -> Result<()> {
        if self.chunk_start_ns.is_some_and(|start| log_time_ns.saturating_sub(start) >= self.limits.span_ns) {
            self.close_chunk()?;
        }
        let seq = self.seq.entry(channel).or_insert(0);
        let header = MessageHeader { channel_id: channel, sequence: *seq, log_time: log_time_ns, publish_time: log_time_ns };
        *seq = seq.wrapping_add(1);
        self.w.write_to_known_channel(&header, data).map_err(|e| mcap_err(&self.path, e))?;
        self.messages += 1;
        self.chunk_bytes += 31 + data.len() as u64;
        self.chunk_start_ns.get_or_insert(log_time_ns);
        if self.chunk_bytes >= self.limits.bytes {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Closes the open chunk and flushes it to the output.
    pub fn close_chunk(&mut self) -> Result<()> {
        if self.chunk_start_ns.take().is_some() {
            self.chunks += 1;
        }
        self.chunk_bytes = 0;
        self.w.flush().map_err(|e| mcap_err(&self.path, e))
    }

    /// Closes the last chunk, writes the summary (schemas, channels,
    /// statistics, chunk indexes), the footer and the closing magic.
    pub fn finish(mut self) -> Result<W> {
        if self.chunk_start_ns.is_some() {
            self.chunks += 1;
        }
        self.w.finish().map_err(|e| mcap_err(&self.path, e))?;
        let mut out = self.w.into_inner().into_inner();
        out.flush().map_err(|e| RobotIoError::file(&self.path, e))?;
        Ok(out)
    }
}
