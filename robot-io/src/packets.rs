//! Bad-packet bookkeeping shared by every decoder: a packet that fails is
//! counted by kind and dropped, and each kind is logged once (a noisy link
//! must not flood the log, and must never stop the driver).

use std::collections::BTreeMap;

/// Why a packet (or frame, or record) was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, thiserror::Error)]
pub enum PacketError {
    #[error("truncated: {got} bytes, expected {expected}")]
    Truncated { got: usize, expected: usize },
    #[error("oversized: {got} bytes, expected {expected}")]
    Oversized { got: usize, expected: usize },
    #[error("wrong header magic")]
    BadHeader,
    #[error("wrong block flag in block {block}")]
    BadBlockFlag { block: u8 },
    #[error("wrong tail")]
    BadTail,
    #[error("azimuth {raw} out of range 0..36000")]
    AzimuthOutOfRange { raw: u16 },
    #[error("checksum mismatch")]
    BadChecksum,
    #[error("value out of range: {field}")]
    OutOfRange { field: &'static str },
    #[error("not an IPv4/UDP frame")]
    NotUdp,
    #[error("unknown UDP port {port}")]
    UnknownPort { port: u16 },
}

impl PacketError {
    /// The kind, without its numbers: the key packets are counted under.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Truncated { .. } => "truncated",
            Self::Oversized { .. } => "oversized",
            Self::BadHeader => "bad_header",
            Self::BadBlockFlag { .. } => "bad_block_flag",
            Self::BadTail => "bad_tail",
            Self::AzimuthOutOfRange { .. } => "azimuth_out_of_range",
            Self::BadChecksum => "bad_checksum",
            Self::OutOfRange { .. } => "out_of_range",
            Self::NotUdp => "not_udp",
            Self::UnknownPort { .. } => "unknown_port",
        }
    }
}

/// Counts dropped packets per kind and logs the first of each kind.
#[derive(Debug, Clone, Default)]
pub struct DropCounter {
    source: &'static str,
    counts: BTreeMap<&'static str, u64>,
}

impl DropCounter {
    /// A counter for one named source ("rs16", "laikago", "pcap", ...).
    pub fn new(source: &'static str) -> Self {
        Self { source, counts: BTreeMap::new() }
    }
    /// Records one dropped packet; logs a warning the first time a kind occurs.
    pub fn record(&mut self, err: &PacketError) {
        let n = self.counts.entry(err.kind()).or_insert(0);
        if *n == 0 {
            tracing::warn!(source = self.source, kind = err.kind(), "dropping bad packet: {err} (further ones of this kind are counted silently)");
        }
        *n += 1;
    }
    /// Total drops of every kind.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
    /// Drops of one kind.
    pub fn count(&self, kind: &str) -> u64 {
        self.counts.get(kind).copied().unwrap_or(0)
    }
    /// All kinds seen with their counts.
    pub fn by_kind(&self) -> &BTreeMap<&'static str, u64> {
        &self.counts
    }
}
