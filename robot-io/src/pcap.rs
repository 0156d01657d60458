//! Classic libpcap capture files (magic a1b2c3d4, either byte order, micro-
//! or nanosecond timestamps) carrying Ethernet/IPv4/UDP frames. Hand-written:
//! the format is a 24-byte header and 16-byte record headers.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{Result, RobotIoError};
use crate::packets::PacketError;

const MAGIC_US: u32 = 0xa1b2_c3d4;
const MAGIC_NS: u32 = 0xa1b2_3c4d;
const LINKTYPE_ETHERNET: u32 = 1;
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

/// Reads records of a pcap file one at a time.
pub struct PcapReader<R: Read> {
    inner: R,
    path: PathBuf,
    swapped: bool,
    nanos: bool,
    /// Frames in the file that were not IPv4/UDP (skipped).
    pub skipped_frames: u64,
}

impl PcapReader<BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| RobotIoError::file(path, e))?;
        Self::new(BufReader::new(f), path)
    }
}

impl<R: Read> PcapReader<R> {
    pub fn new(mut inner: R, path: &Path) -> Result<Self> {
        let mut hdr = [0u8; 24];
        inner.read_exact(&mut hdr).map_err(|_| RobotIoError::malformed(path, "shorter than the 24-byte pcap header"))?;
        let magic_le = u32::from_le_bytes([hdr[0], hdr[1], hdr[2], hdr[3]]);
        let (swapped, nanos) = match magic_le {
            MAGIC_US => (false, false),
            MAGIC_NS => (false, true),
            m if m.swap_bytes() == MAGIC_US => (true, false),
            m if m.swap_bytes() == MAGIC_NS => (true, true),
            m => return Err(RobotIoError::malformed(path, format!("not a classic pcap file (magic {m:#010x}; pcapng is not supported)"))),
        };
        let rd = |b: &[u8]| {
            let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            if swapped { v.swap_bytes() } else { v }
        };
        let linktype = rd(&hdr[20..24]);
        if linktype != LINKTYPE_ETHERNET {
            return Err(RobotIoError::malformed(path, format!("link type {linktype}, only Ethernet (1) is supported")));
        }
        Ok(Self { inner, path: path.to_path_buf(), swapped, nanos, skipped_frames: 0 })
    }

    fn u32_at(&self, b: &[u8]) -> u32 {
        let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        if self.swapped { v.swap_bytes() } else { v }
    }

    /// Next raw frame with its time; `Ok(None)` at a clean end of file. A
    /// record cut short at the end of the file (an interrupted capture) also
    /// ends the stream, with a warning.
    pub fn next_frame(&mut self) -> Result<Option<(f64, Vec<u8>)>> {
        let mut rh = [0u8; 16];
        match read_full(&mut self.inner, &mut rh)? {
            0 => return Ok(None),
            16 => {}
            n => {
                tracing::warn!(path = %self.path.display(), "pcap ends inside a record header ({n} of 16 bytes); stopping there");
                return Ok(None);
            }
        }
        let sec = self.u32_at(&rh[0..4]) as f64;
        let frac = self.u32_at(&rh[4..8]) as f64;
        let incl = self.u32_at(&rh[8..12]);
        if incl > MAX_SNAPLEN {
            return Err(RobotIoError::malformed(&self.path, format!("record length {incl} exceeds {MAX_SNAPLEN}")));
        }
        let mut data = vec![0u8; incl as usize];
        let got = read_full(&mut self.inner, &mut data)?;
        if got < data.len() {
            tracing::warn!(path = %self.path.display(), "pcap ends inside a record ({got} of {incl} bytes); stopping there");
            return Ok(None);
        }
        let t = sec + frac * if self.nanos { 1e-9 } else { 1e-6 };
        Ok(Some((t, data)))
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
