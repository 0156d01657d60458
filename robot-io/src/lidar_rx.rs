//! The RS-16 on UDP: one socket the sensor sends MSOP and DIFOP packets to,
//! drained without blocking into the driver ([`crate::capture::LidarPipeline`]).
//! The same receiver serves the real sensor and the simulated one.

use std::net::{IpAddr, SocketAddr, UdpSocket};

use crate::capture::LidarPipeline;
use crate::error::Result;
use crate::robot::RawPacket;
use crate::rs16::{DIFOP_MAGIC, DIFOP_PORT, MSOP_PORT};
use crate::types::{LidarSweep, Stamp};

pub struct LidarReceiver {
    socket: UdpSocket,
    /// Only packets from this address count; others are dropped and counted.
    sensor: Option<IpAddr>,
    pub pipeline: LidarPipeline,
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
            foreign_packets: 0,
            keep_packets: false,
            buf: vec![0u8; 2048],
        })
    }

    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.socket.local_addr()?)
    }

    /// Everything the driver dropped (malformed, duplicated, stale), the
    /// wire lost (gaps in the packet index, after validation, by signed
    /// wrap-around) or a stranger sent, so far.
    pub fn dropped(&self) -> u64 {
        self.pipeline.drops.total() + self.pipeline.decoder.sequence.lost + self.foreign_packets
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
            sweeps.extend(self.pipeline.push(&self.buf[..n]));
        }
    }

}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_from_strangers_are_refused() {
        let mut rx = LidarReceiver::bind("127.0.0.1:0".parse().unwrap(), Some("127.0.0.2".parse().unwrap())).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(&[0u8; crate::rs16::PACKET_LEN], rx.local_addr().unwrap()).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let (mut s, mut p) = (Vec::new(), Vec::new());
        rx.drain(0.0, &mut s, &mut p).unwrap();
        assert_eq!(rx.foreign_packets, 1);
        assert_eq!(rx.pipeline.stats.datagrams, 0);
    }
}
