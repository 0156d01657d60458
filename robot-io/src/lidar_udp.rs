//! The RS-16's UDP side: MSOP and DIFOP sockets bound to one configured
//! interface (never every interface by default), taking datagrams only from
//! the configured sensor address, and recording them to MCAP.
//!
//! Anyone on the robot's network can send UDP to ports 6699/7788; binding
//! the interface that faces the sensor and filtering on the sensor's
//! address keeps other hosts (and replayed captures from them) out of the
//! perception. A host that can forge the sensor's source address on that
//! segment is not stopped by this; isolating the sensor's link (a
//! dedicated port or VLAN) is.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::capture::{CaptureStats, LidarPipeline};
use crate::error::Result;
use crate::mcap::Recorder;
use crate::packets::{DropCounter, PeerFilter};
use crate::rs16::{DIFOP_PORT, MSOP_PORT};
use crate::types::LidarSweep;

/// Where the LiDAR sockets listen and whom they hear (a `[lidar_udp]`
/// table of the robot's configuration; every field has a default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Rs16UdpConfig {
    /// Local interface address to bind (default loopback; the robot's
    /// computer binds the address on the sensor's network, 192.168.1.102
    /// for a factory-set RS-16).
    pub bind_ip: IpAddr,
    pub msop_port: u16,
    pub difop_port: u16,
    /// The sensor's address; datagrams from anywhere else are dropped
    /// (counted as `foreign_sender`). `None` takes every sender.
    pub sensor_ip: Option<IpAddr>,
}

impl Default for Rs16UdpConfig {
    fn default() -> Self {
        Self { bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST), msop_port: MSOP_PORT, difop_port: DIFOP_PORT, sensor_ip: None }
    }
}

/// The bound MSOP and DIFOP sockets with their sender filter.
pub struct Rs16Socket {
    msop: UdpSocket,
    difop: UdpSocket,
    peer: PeerFilter,
    /// Datagrams dropped before decoding (`foreign_sender`).
    pub drops: DropCounter,
}

impl Rs16Socket {
    /// Binds both ports on `config.bind_ip` (port 0 picks a free port).
    pub fn bind(config: &Rs16UdpConfig) -> std::io::Result<Self> {
        let msop = UdpSocket::bind((config.bind_ip, config.msop_port))?;
        let difop = UdpSocket::bind((config.bind_ip, config.difop_port))?;
        msop.set_read_timeout(Some(Duration::from_millis(20)))?;
        difop.set_nonblocking(true)?;
        Ok(Self { msop, difop, peer: PeerFilter::ip(config.sensor_ip), drops: DropCounter::new("rs16-udp") })
    }

    /// The bound (MSOP, DIFOP) addresses.
    pub fn local_addrs(&self) -> std::io::Result<(SocketAddr, SocketAddr)> {
        Ok((self.msop.local_addr()?, self.difop.local_addr()?))
    }

    /// Waits briefly (about 20 ms) for traffic and calls `on` with
    /// (port, payload) for each datagram from the sensor; others are
    /// counted and dropped.
    pub fn poll(&mut self, buf: &mut [u8], mut on: impl FnMut(u16, &[u8]) -> Result<()>) -> Result<()> {
        for (sock, port) in [(&self.msop, MSOP_PORT), (&self.difop, DIFOP_PORT)] {
            match sock.recv_from(buf) {
                Ok((n, from)) => match self.peer.check(from) {
                    Ok(()) => on(port, &buf[..n])?,
                    Err(e) => self.drops.record(&e),
                },
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }
}

/// Records live RS-16 traffic for `duration` into `mcap`: raw packets and
/// decoded sweeps. Datagrams from other senders are counted in the
/// returned stats under `foreign_sender`.
pub fn record_rs16_udp(config: &Rs16UdpConfig, duration: Duration, mcap: &Path) -> Result<CaptureStats> {
    let mut sock = Rs16Socket::bind(config)?;
    let mut rec = Recorder::create(mcap)?;
    let mut pipe = LidarPipeline::default();
    let start = Instant::now();
    let mut buf = vec![0u8; 2048];
    while start.elapsed() < duration {
        let t = start.elapsed().as_secs_f64();
        sock.poll(&mut buf, |port, payload| {
            rec.packet(t, port, payload)?;
            let sweeps: Vec<LidarSweep> = pipe.push(payload).collect();
            for s in &sweeps {
                rec.sweep(t, s)?;
            }
            Ok(())
        })?;
    }
    pipe.finish();
    rec.finish()?;
    let mut stats = pipe.stats;
    for (kind, n) in sock.drops.by_kind() {
        *stats.dropped.entry(kind.to_string()).or_insert(0) += n;
    }
    Ok(stats)
}
