//! The RS-16 on UDP: one socket the sensor sends MSOP and DIFOP packets to,
//! drained without blocking into the driver ([`crate::capture::LidarPipeline`]).
//! The same receiver serves the real sensor and the simulated one.

use std::net::{IpAddr, SocketAddr, UdpSocket};

use crate::capture::LidarPipeline;
use crate::error::Result;
use crate::robot::RawPacket;
use crate::rs16::{DIFOP_MAGIC, DIFOP_PORT, MSOP_MAGIC, MSOP_PORT, PACKET_LEN};
use crate::types::{LidarSweep, Stamp};

/// Byte offset of the MSOP header's packet index (big-endian u32).
const MSOP_INDEX_AT: usize = 1242;

pub struct LidarReceiver {
    socket: UdpSocket,
    /// Only packets from this address count; others are dropped and counted.
    sensor: Option<IpAddr>,
    pub pipeline: LidarPipeline,
    expected_index: Option<u32>,
    /// Packets missing from the index sequence (lost on the wire).
    pub lost_packets: u64,
    /// Packets from an address other than the sensor's.
    pub foreign_packets: u64,
    /// Keep the raw payloads in the observations (for recording).
    pub keep_packets: bool,
    buf: Vec<u8>,
}

impl LidarReceiver {
    /// Binds `local` (non-blocking); with `sensor`, packets from any other
    /// address are refused.
    pub fn bind(local: SocketAddr, sensor: Option<IpAddr>) -> Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            sensor,
            pipeline: LidarPipeline::default(),
            expected_index: None,
            lost_packets: 0,
            foreign_packets: 0,
            keep_packets: false,
            buf: vec![0u8; 2048],
        })
    }

    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.socket.local_addr()?)
    }

    /// Everything the driver dropped or the wire lost so far.
    pub fn dropped(&self) -> u64 {
        self.pipeline.drops.total() + self.lost_packets + self.foreign_packets
    }

    pub fn packets(&self) -> u64 {
        self.pipeline.stats.msop + self.pipeline.stats.difop
    }

    /// Takes in every waiting datagram; completed sweeps go to `sweeps`,
    /// raw payloads (when kept) to `packets`.
    pub fn drain(&mut self, now: Stamp, sweeps: &mut Vec<LidarSweep>, packets: &mut Vec<RawPacket>) -> Result<()> {
        loop {
            let (n, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(x) => x,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e.into()),
            };
            if self.sensor.is_some_and(|ip| ip != from.ip()) {
                self.foreign_packets += 1;
                continue;
            }
            let bytes = &self.buf[..n];
            if self.keep_packets {
                let port = if bytes.starts_with(&DIFOP_MAGIC) { DIFOP_PORT } else { MSOP_PORT };
                packets.push(RawPacket { stamp: now, port, bytes: bytes.to_vec() });
            }
            if n == PACKET_LEN && bytes.starts_with(&MSOP_MAGIC) {
                let idx = u32::from_be_bytes([bytes[MSOP_INDEX_AT], bytes[MSOP_INDEX_AT + 1], bytes[MSOP_INDEX_AT + 2], bytes[MSOP_INDEX_AT + 3]]);
                count_gap(&mut self.expected_index, &mut self.lost_packets, idx);
            }
            sweeps.extend(self.pipeline.push(&self.buf[..n]));
        }
    }

}

/// A gap in a valid packet's index is packets lost on the wire; a
/// repeated or older index (signed distance < 0) is not a loss.
fn count_gap(expected_index: &mut Option<u32>, lost: &mut u64, idx: u32) {
    if let Some(expected) = *expected_index {
        let ahead = idx.wrapping_sub(expected) as i32;
        if ahead < 0 {
            return;
        }
        *lost += ahead as u64;
    }
    *expected_index = Some(idx.wrapping_add(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_gaps_count_losses_not_duplicates() {
        let (mut expected, mut lost) = (None, 0);
        for idx in [10u32, 11, 11, 14, 12, 15] {
            count_gap(&mut expected, &mut lost, idx);
        }
        // 12 and 13 missing after 11; the late 12 and the duplicate 11 are not losses.
        assert_eq!(lost, 2);
        let (mut expected, mut lost) = (None, 0);
        for idx in [u32::MAX - 1, u32::MAX, 1] {
            count_gap(&mut expected, &mut lost, idx);
        }
        assert_eq!(lost, 1);
    }

    #[test]
    fn packets_from_strangers_are_refused() {
        let mut rx = LidarReceiver::bind("127.0.0.1:0".parse().unwrap(), Some("127.0.0.2".parse().unwrap())).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(&[0u8; PACKET_LEN], rx.local_addr().unwrap()).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let (mut s, mut p) = (Vec::new(), Vec::new());
        rx.drain(0.0, &mut s, &mut p).unwrap();
        assert_eq!(rx.foreign_packets, 1);
        assert_eq!(rx.pipeline.stats.datagrams, 0);
    }
}
