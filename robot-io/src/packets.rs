//! Bad-packet bookkeeping shared by every decoder: a packet that fails is
//! counted by kind and dropped, and each kind is logged once (a noisy link
//! must not flood the log, and must never stop the driver).

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr};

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
    /// A datagram from an address other than the configured peer: on a
    /// shared network anyone can send to the robot's ports.
    #[error("packet from {from}, not from the configured peer")]
    ForeignSender { from: SocketAddr },
    /// A packet whose sequence index was already taken in.
    #[error("duplicate of packet {index}")]
    Duplicate { index: u32 },
    /// A packet older (by index or header time) than one already taken in:
    /// reordered on the wire, or replayed.
    #[error("stale packet {index}")]
    Stale { index: u32 },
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
            Self::ForeignSender { .. } => "foreign_sender",
            Self::Duplicate { .. } => "duplicate",
            Self::Stale { .. } => "stale",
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

/// Which senders a socket takes datagrams from. UDP has no connection: a
/// socket bound to a port hears everyone who can reach it, so every
/// receiver names its peer and counts the rest as
/// [`PacketError::ForeignSender`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PeerFilter {
    /// Every sender (only for tools reading a capture).
    #[default]
    Any,
    /// Any port of this host (a sensor whose source port varies).
    Ip(IpAddr),
    /// Exactly this address and port.
    Addr(SocketAddr),
}

impl PeerFilter {
    /// A filter on `ip` when given, else [`PeerFilter::Any`].
    pub fn ip(ip: Option<IpAddr>) -> Self {
        ip.map_or(Self::Any, Self::Ip)
    }

    /// Whether a datagram from `from` is taken; an error naming the sender otherwise.
    pub fn check(&self, from: SocketAddr) -> Result<(), PacketError> {
        let ok = match self {
            Self::Any => true,
            Self::Ip(ip) => same_ip(from.ip(), *ip),
            Self::Addr(a) => from.port() == a.port() && same_ip(from.ip(), a.ip()),
        };
        if ok {
            Ok(())
        } else {
            Err(PacketError::ForeignSender { from })
        }
    }
}

/// IP equality that treats an IPv4-mapped IPv6 address as its IPv4 address
/// (a dual-stack socket reports IPv4 senders that way).
fn same_ip(a: IpAddr, b: IpAddr) -> bool {
    let canon = |ip: IpAddr| match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(IpAddr::V6(v6), IpAddr::V4),
        v4 => v4,
    };
    canon(a) == canon(b)
}
