//! Packet capture files carrying Ethernet/IPv4/UDP frames, in both formats
//! Wireshark and tcpdump write: classic libpcap (magic a1b2c3d4, either
//! byte order, micro- or nanosecond timestamps) and pcapng (Wireshark's
//! default: section, interface and packet blocks, per-interface link type
//! and timestamp resolution). The format is told by the magic. Hand-written
//! and streaming (one record in memory): both are short headers around the
//! frames, and a reader of our own can name the byte offset of damage.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{Result, RobotIoError};
use crate::packets::PacketError;

const MAGIC_US: u32 = 0xa1b2_c3d4;
const MAGIC_NS: u32 = 0xa1b2_3c4d;
const LINKTYPE_ETHERNET: u32 = 1;
/// pcapng's Section Header Block type (the file's first four bytes).
const PCAPNG_SHB: u32 = 0x0A0D_0D0A;
/// pcapng's byte-order magic inside the section header.
const PCAPNG_BYTE_ORDER: u32 = 0x1A2B_3C4D;
/// Frames larger than this are not UDP sensor traffic; refuse rather than
/// allocate whatever a corrupt length says.
const MAX_SNAPLEN: u32 = 262_144;

/// An IPv4 address and UDP port.
pub type Endpoint = ([u8; 4], u16);

/// One UDP datagram out of a capture.
#[derive(Debug, Clone, PartialEq)]
pub struct UdpDatagram {
    pub time: f64,
    pub src: ([u8; 4], u16),
    pub dst: ([u8; 4], u16),
    pub payload: Vec<u8>,
}

/// Parses an Ethernet II / IPv4 / UDP frame (an optional 802.1Q tag is skipped).
pub fn parse_udp_frame(frame: &[u8]) -> Result<(Endpoint, Endpoint, &[u8]), PacketError> {
    if frame.len() < 14 {
        return Err(PacketError::NotUdp);
    }
    let mut off = 12;
    let mut ethertype = u16::from_be_bytes([frame[off], frame[off + 1]]);
    if ethertype == 0x8100 {
        off += 4;
        if frame.len() < off + 2 {
            return Err(PacketError::NotUdp);
        }
        ethertype = u16::from_be_bytes([frame[off], frame[off + 1]]);
    }
    off += 2;
    if ethertype != 0x0800 || frame.len() < off + 20 {
        return Err(PacketError::NotUdp);
    }
    let ip = &frame[off..];
    let ihl = ((ip[0] & 0x0F) as usize) * 4;
    if ip[0] >> 4 != 4 || ihl < 20 || ip[9] != 17 || ip.len() < ihl + 8 {
        return Err(PacketError::NotUdp);
    }
    let total_len = u16::from_be_bytes([ip[2], ip[3]]) as usize;
    let src_ip = [ip[12], ip[13], ip[14], ip[15]];
    let dst_ip = [ip[16], ip[17], ip[18], ip[19]];
    let udp = &ip[ihl..];
    let sport = u16::from_be_bytes([udp[0], udp[1]]);
    let dport = u16::from_be_bytes([udp[2], udp[3]]);
    let ulen = u16::from_be_bytes([udp[4], udp[5]]) as usize;
    if ulen < 8 || ulen > udp.len() || total_len < ihl + ulen {
        return Err(PacketError::Truncated { got: udp.len(), expected: ulen.max(8) });
    }
    Ok(((src_ip, sport), (dst_ip, dport), &udp[8..ulen]))
}

/// Builds an Ethernet II / IPv4 / UDP frame around `payload` (IPv4 header
/// checksum filled in; UDP checksum 0 = not computed, which IPv4 allows).
pub fn build_udp_frame(src: ([u8; 4], u16), dst: ([u8; 4], u16), payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(42 + payload.len());
    f.extend_from_slice(&[0xFF; 6]); // destination MAC: broadcast, as the RS-16 sends by default
    f.extend_from_slice(&[0x40, 0x2C, 0x76, 0x08, 0x4A, 0xCC]);
    f.extend_from_slice(&0x0800u16.to_be_bytes());
    let total = (20 + 8 + payload.len()) as u16;
    let mut ip = [0u8; 20];
    ip[0] = 0x45;
    ip[2..4].copy_from_slice(&total.to_be_bytes());
    ip[6] = 0x40; // don't fragment
    ip[8] = 64;
    ip[9] = 17;
    ip[12..16].copy_from_slice(&src.0);
    ip[16..20].copy_from_slice(&dst.0);
    let mut sum: u32 = 0;
    for w in ip.chunks(2) {
        sum += u16::from_be_bytes([w[0], w[1]]) as u32;
    }
    while sum > 0xFFFF {
        sum = (sum & 0xFFFF) + (sum >> 16);
    }
    ip[10..12].copy_from_slice(&(!(sum as u16)).to_be_bytes());
    f.extend_from_slice(&ip);
    f.extend_from_slice(&src.1.to_be_bytes());
    f.extend_from_slice(&dst.1.to_be_bytes());
    f.extend_from_slice(&((8 + payload.len()) as u16).to_be_bytes());
    f.extend_from_slice(&[0, 0]);
    f.extend_from_slice(payload);
    f
}

/// Reads records of a pcap or pcapng file one at a time.
pub struct PcapReader<R: Read> {
    inner: R,
    path: PathBuf,
    format: Format,
    /// The file's (classic) or the section's (pcapng) byte order is swapped.
    swapped: bool,
    /// pcapng, per interface of the section: (link type, seconds per timestamp unit).
    interfaces: Vec<(u16, f64)>,
    /// pcapng: time of the last timestamped packet (a Simple Packet Block has none).
    last_time: f64,
    /// Bytes consumed so far (the offset of the next record).
    pos: u64,
    /// Frames in the file that were not IPv4/UDP (skipped).
    pub skipped_frames: u64,
}

#[derive(Clone, Copy)]
enum Format {
    Classic { nanos: bool },
    Ng,
}

/// The largest pcapng block read into memory.
const MAX_BLOCK: u32 = MAX_SNAPLEN + 4096;

impl PcapReader<BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::new(BufReader::new(f), path)
    }
}

impl<R: Read> PcapReader<R> {
    /// Reads the file header (classic) or the first section header (pcapng).
    pub fn new(mut inner: R, path: &Path) -> Result<Self> {
        let mut magic = [0u8; 4];
        inner.read_exact(&mut magic).map_err(|_| RobotIoError::malformed(path, "shorter than a capture file's 4-byte magic"))?;
        if u32::from_le_bytes(magic) == PCAPNG_SHB {
            let mut me = Self { inner, path: path.to_path_buf(), format: Format::Ng, swapped: false, interfaces: Vec::new(), last_time: 0.0, pos: 0, skipped_frames: 0 };
            me.ng_section_header(magic)?;
            return Ok(me);
        }
        let mut hdr = [0u8; 24];
        hdr[..4].copy_from_slice(&magic);
        inner.read_exact(&mut hdr[4..]).map_err(|_| RobotIoError::malformed(path, "shorter than the 24-byte pcap header"))?;
        let magic_le = u32::from_le_bytes(magic);
        let (swapped, nanos) = match magic_le {
            MAGIC_US => (false, false),
            MAGIC_NS => (false, true),
            m if m.swap_bytes() == MAGIC_US => (true, false),
            m if m.swap_bytes() == MAGIC_NS => (true, true),
            m => return Err(RobotIoError::malformed(path, format!("not a pcap or pcapng capture (magic {m:#010x})"))),
        };
        let rd = |b: &[u8]| {
            let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            if swapped { v.swap_bytes() } else { v }
        };
        let linktype = rd(&hdr[20..24]);
        if linktype != LINKTYPE_ETHERNET {
            return Err(RobotIoError::malformed(path, format!("link type {linktype}, only Ethernet (1) is supported")));
        }
        Ok(Self { inner, path: path.to_path_buf(), format: Format::Classic { nanos }, swapped, interfaces: Vec::new(), last_time: 0.0, pos: 24, skipped_frames: 0 })
    }

    /// Whether the file is pcapng.
    pub fn is_pcapng(&self) -> bool {
        matches!(self.format, Format::Ng)
    }

    fn u32_at(&self, b: &[u8]) -> u32 {
        let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        if self.swapped { v.swap_bytes() } else { v }
    }

    fn u16_at(&self, b: &[u8]) -> u16 {
        let v = u16::from_le_bytes([b[0], b[1]]);
        if self.swapped { v.swap_bytes() } else { v }
    }

    fn bad(&self, at: u64, what: impl std::fmt::Display) -> RobotIoError {
        RobotIoError::malformed(&self.path, format!("byte {at}: {what}"))
    }

    /// Next raw frame with its time; `Ok(None)` at a clean end of file.
    /// Classic pcap: a record cut short at the end of the file (an
    /// interrupted capture) also ends the stream, with a warning. pcapng: a
    /// truncated or garbled block is an error naming its byte offset.
    pub fn next_frame(&mut self) -> Result<Option<(f64, Vec<u8>)>> {
        match self.format {
            Format::Classic { nanos, .. } => self.next_classic(nanos),
            Format::Ng => self.next_ng(),
        }
    }

    fn next_classic(&mut self, nanos: bool) -> Result<Option<(f64, Vec<u8>)>> {
        let mut rh = [0u8; 16];
        match read_full(&mut self.inner, &mut rh)? {
            0 => return Ok(None),
            16 => {}
            n => {
                tracing::warn!(path = %self.path.display(), "pcap ends inside a record header at byte {} ({n} of 16 bytes); stopping there", self.pos);
                return Ok(None);
            }
        }
        let sec = self.u32_at(&rh[0..4]) as f64;
        let frac = self.u32_at(&rh[4..8]) as f64;
        let incl = self.u32_at(&rh[8..12]);
        if incl > MAX_SNAPLEN {
            return Err(self.bad(self.pos, format_args!("record length {incl} exceeds {MAX_SNAPLEN}")));
        }
        let mut data = vec![0u8; incl as usize];
        let got = read_full(&mut self.inner, &mut data)?;
        if got < data.len() {
            tracing::warn!(path = %self.path.display(), "pcap ends inside the record at byte {} ({got} of {incl} bytes); stopping there", self.pos);
            return Ok(None);
        }
        self.pos += 16 + incl as u64;
        let t = sec + frac * if nanos { 1e-9 } else { 1e-6 };
        Ok(Some((t, data)))
    }

    /// Reads one pcapng block: (type, body, its offset). `first4`: the type
    /// bytes when already read. A Section Header Block sets the byte order
    /// before its length is read.
    fn ng_block(&mut self, first4: Option<[u8; 4]>) -> Result<Option<(u32, Vec<u8>, u64)>> {
        let at = self.pos;
        let mut h = [0u8; 8];
        let start = match first4 {
            Some(b) => {
                h[..4].copy_from_slice(&b);
                4
            }
            None => 0,
        };
        let got = read_full(&mut self.inner, &mut h[start..])? + start;
        if got == 0 {
            return Ok(None);
        }
        if got < 8 {
            return Err(self.bad(at, format_args!("pcapng ends inside a block header ({got} of 8 bytes; truncated capture)")));
        }
        let raw_type = u32::from_le_bytes([h[0], h[1], h[2], h[3]]);
        let mut body_prefix = Vec::new();
        if raw_type == PCAPNG_SHB {
            // The byte-order magic follows the length and decides how to read it.
            let mut bom = [0u8; 4];
            if read_full(&mut self.inner, &mut bom)? < 4 {
                return Err(self.bad(at, "pcapng ends inside a section header (truncated capture)"));
            }
            let swapped = match u32::from_le_bytes(bom) {
                PCAPNG_BYTE_ORDER => false,
                m if m.swap_bytes() == PCAPNG_BYTE_ORDER => true,
                m => return Err(self.bad(at + 8, format_args!("section header's byte-order magic {m:#010x} is not 0x1a2b3c4d"))),
            };
            // a new section: its own byte order and interfaces
            (self.swapped, self.interfaces, self.last_time) = (swapped, Vec::new(), 0.0);
            body_prefix.extend_from_slice(&bom);
        }
        let block_type = self.u32_at(&h[0..4]);
        let len = self.u32_at(&h[4..8]);
        if len < 12 || len % 4 != 0 || len > MAX_BLOCK || (raw_type == PCAPNG_SHB && len < 28) {
            return Err(self.bad(at, format_args!("pcapng block (type {block_type:#x}) has impossible length {len}")));
        }
        let mut body = body_prefix;
        let rest = len as usize - 12 - body.len();
        let mut tail = vec![0u8; rest + 4];
        let got = read_full(&mut self.inner, &mut tail)?;
        if got < tail.len() {
            return Err(self.bad(at, format_args!("pcapng block (type {block_type:#x}) of {len} bytes is cut short at byte {} (truncated capture)", at + 8 + body.len() as u64 + got as u64)));
        }
        let trailer = self.u32_at(&tail[rest..]);
        if trailer != len {
            return Err(self.bad(at, format_args!("pcapng block (type {block_type:#x}) says {len} bytes at its start and {trailer} at its end (garbled)")));
        }
        tail.truncate(rest);
        body.extend_from_slice(&tail);
        self.pos = at + len as u64;
        Ok(Some((block_type, body, at)))
    }

    fn ng_section_header(&mut self, first4: [u8; 4]) -> Result<()> {
        match self.ng_block(Some(first4))? {
            Some((PCAPNG_SHB, body, at)) => self.ng_check_version(&body, at),
            _ => Err(self.bad(0, "pcapng without a section header")),
        }
    }

    fn ng_check_version(&self, body: &[u8], at: u64) -> Result<()> {
        let major = self.u16_at(&body[4..6]);
        if major != 1 {
            return Err(self.bad(at, format_args!("pcapng version {major} (only 1 is defined)")));
        }
        Ok(())
    }

    /// An Interface Description Block: link type and timestamp resolution
    /// (option if_tsresol, default microseconds).
    fn ng_interface(&mut self, body: &[u8], at: u64) -> Result<()> {
        if body.len() < 8 {
            return Err(self.bad(at, "pcapng interface block shorter than 8 bytes"));
        }
        let linktype = self.u16_at(&body[0..2]);
        let mut unit = 1e-6;
        let mut p = 8;
        while p + 4 <= body.len() {
            let (code, n) = (self.u16_at(&body[p..p + 2]), self.u16_at(&body[p + 2..p + 4]) as usize);
            if code == 0 {
                break;
            }
            let Some(v) = body.get(p + 4..p + 4 + n) else {
                return Err(self.bad(at, format_args!("pcapng interface option {code} runs past its block")));
            };
            if code == 9 && n >= 1 {
                let r = v[0];
                unit = if r & 0x80 == 0 { 10f64.powi(-((r & 0x7f) as i32)) } else { 2f64.powi(-((r & 0x7f) as i32)) };
            }
            p += 4 + n.div_ceil(4) * 4;
        }
        self.interfaces.push((linktype, unit));
        Ok(())
    }

    fn next_ng(&mut self) -> Result<Option<(f64, Vec<u8>)>> {
        loop {
            let Some((block_type, body, at)) = self.ng_block(None)? else { return Ok(None) };
            match block_type {
                PCAPNG_SHB => self.ng_check_version(&body, at)?,
                1 => self.ng_interface(&body, at)?,
                // Enhanced Packet Block (6) and the obsolete Packet Block (2).
                6 | 2 => {
                    if body.len() < 20 {
                        return Err(self.bad(at, format_args!("pcapng packet block of {} body bytes (needs 20)", body.len())));
                    }
                    let iface = if block_type == 6 { self.u32_at(&body[0..4]) } else { self.u16_at(&body[0..2]) as u32 };
                    let ts = (self.u32_at(&body[4..8]) as u64) << 32 | self.u32_at(&body[8..12]) as u64;
                    let caplen = self.u32_at(&body[12..16]) as usize;
                    let Some(data) = body.get(20..20 + caplen) else {
                        return Err(self.bad(at, format_args!("pcapng packet of {caplen} captured bytes runs past its block")));
                    };
                    let Some(&(linktype, unit)) = self.interfaces.get(iface as usize) else {
                        return Err(self.bad(at, format_args!("pcapng packet on interface {iface}, which no interface block described")));
                    };
                    let t = ts as f64 * unit;
                    self.last_time = t;
                    if linktype as u32 != LINKTYPE_ETHERNET {
                        self.skipped_frames += 1;
                        continue;
                    }
                    return Ok(Some((t, data.to_vec())));
                }
                // Simple Packet Block: interface 0, no timestamp (the last one is kept).
                3 => {
                    if body.len() < 4 {
                        return Err(self.bad(at, "pcapng simple packet block without its length"));
                    }
                    let orig = self.u32_at(&body[0..4]) as usize;
                    let data = &body[4..4 + orig.min(body.len() - 4)];
                    let (Some(&(linktype, _)), t) = (self.interfaces.first(), self.last_time) else {
                        return Err(self.bad(at, "pcapng simple packet before any interface block"));
                    };
                    if linktype as u32 != LINKTYPE_ETHERNET {
                        self.skipped_frames += 1;
                        continue;
                    }
                    return Ok(Some((t, data.to_vec())));
                }
                // name resolution, statistics, custom blocks...: nothing for us
                _ => {}
            }
        }
    }

    /// Next UDP datagram, skipping frames that are not IPv4/UDP.
    pub fn next_udp(&mut self) -> Result<Option<UdpDatagram>> {
        while let Some((time, frame)) = self.next_frame()? {
            match parse_udp_frame(&frame) {
                Ok((src, dst, payload)) => return Ok(Some(UdpDatagram { time, src, dst, payload: payload.to_vec() })),
                Err(_) => self.skipped_frames += 1,
            }
        }
        Ok(None)
    }
}

fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(n)
}

/// Writes a microsecond-resolution, little-endian pcap file.
pub struct PcapWriter<W: Write> {
    inner: W,
}

impl PcapWriter<BufWriter<std::fs::File>> {
    pub fn create(path: &Path) -> Result<Self> {
        let f = std::fs::File::create(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::new(BufWriter::new(f))
    }
}

impl<W: Write> PcapWriter<W> {
    pub fn new(mut inner: W) -> Result<Self> {
        let mut h = Vec::with_capacity(24);
        h.extend_from_slice(&MAGIC_US.to_le_bytes());
        h.extend_from_slice(&2u16.to_le_bytes());
        h.extend_from_slice(&4u16.to_le_bytes());
        h.extend_from_slice(&0i32.to_le_bytes());
        h.extend_from_slice(&0u32.to_le_bytes());
        h.extend_from_slice(&65535u32.to_le_bytes());
        h.extend_from_slice(&LINKTYPE_ETHERNET.to_le_bytes());
        inner.write_all(&h)?;
        Ok(Self { inner })
    }

    pub fn write_frame(&mut self, time: f64, frame: &[u8]) -> Result<()> {
        let us_total = (time * 1e6).round().max(0.0) as u64;
        let mut rh = [0u8; 16];
        rh[0..4].copy_from_slice(&((us_total / 1_000_000) as u32).to_le_bytes());
        rh[4..8].copy_from_slice(&((us_total % 1_000_000) as u32).to_le_bytes());
        rh[8..12].copy_from_slice(&(frame.len() as u32).to_le_bytes());
        rh[12..16].copy_from_slice(&(frame.len() as u32).to_le_bytes());
        self.inner.write_all(&rh)?;
        self.inner.write_all(frame)?;
        Ok(())
    }

    pub fn write_udp(&mut self, time: f64, src: ([u8; 4], u16), dst: ([u8; 4], u16), payload: &[u8]) -> Result<()> {
        self.write_frame(time, &build_udp_frame(src, dst, payload))
    }

    pub fn finish(mut self) -> Result<W> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}
