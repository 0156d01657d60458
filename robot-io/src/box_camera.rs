//! Box cameras over UDP: a camera that detects people by itself (the
//! simulator's) sends one JSON datagram per frame, `{"camera":0,"stamp":1.2,
//! "boxes":[[x0,y0,x1,y1,person_id,visible_fraction],...]}`, to a port of the
//! robot computer. This is how `sheepdog sim --serve` exposes its cameras to
//! `sheepdog run`; a real camera is an image directory or V4L2 instead.

use std::net::{IpAddr, SocketAddr, UdpSocket};

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::packets::{DropCounter, PacketError};
use crate::types::{CameraFrame, CameraInfo, PersonBox, PixelFormat};

/// A datagram is at most this long (about 900 boxes).
pub const MAX_DATAGRAM: usize = 60_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Wire {
    camera: u8,
    stamp: f64,
    boxes: Vec<[f64; 6]>,
}

/// Encodes a frame's boxes as its datagram.
pub fn encode(frame: &CameraFrame) -> Vec<u8> {
    let wire = Wire {
        camera: frame.camera.id,
        stamp: frame.stamp,
        boxes: frame.truth_boxes.iter().map(|b| [b.bbox_px[0], b.bbox_px[1], b.bbox_px[2], b.bbox_px[3], b.person_id as f64, b.visible_fraction]).collect(),
    };
    serde_json::to_vec(&wire).unwrap_or_default()
}

/// Decodes a datagram into a frame of `rig`'s camera; every value checked.
pub fn decode(bytes: &[u8], rig: &[CameraInfo]) -> std::result::Result<CameraFrame, PacketError> {
    if bytes.len() > MAX_DATAGRAM {
        return Err(PacketError::Oversized { got: bytes.len(), expected: MAX_DATAGRAM });
    }
    let w: Wire = serde_json::from_slice(bytes).map_err(|e| {
        tracing::debug!("box-camera datagram: {e}");
        PacketError::BadHeader
    })?;
    let camera = rig.iter().find(|c| c.id == w.camera).ok_or(PacketError::OutOfRange { field: "box-camera camera id" })?;
    if !w.stamp.is_finite() {
        return Err(PacketError::OutOfRange { field: "box-camera stamp" });
    }
    let (wd, ht) = (camera.intrinsics.width as f64, camera.intrinsics.height as f64);
    let mut truth_boxes = Vec::with_capacity(w.boxes.len());
    for b in &w.boxes {
        let ok = b.iter().all(|v| v.is_finite()) && b[0] <= b[2] && b[1] <= b[3] && b[0] >= -wd && b[2] <= 2.0 * wd && b[1] >= -ht && b[3] <= 2.0 * ht && b[4] >= 0.0 && b[4] <= u32::MAX as f64;
        if !ok {
            return Err(PacketError::OutOfRange { field: "box-camera box" });
        }
        truth_boxes.push(PersonBox { person_id: b[4] as u32, bbox_px: [b[0], b[1], b[2], b[3]], visible_fraction: b[5].clamp(0.0, 1.0) });
    }
    Ok(CameraFrame { stamp: w.stamp, camera: camera.clone(), format: PixelFormat::Rgb8, pixels: Vec::new(), truth_boxes })
}

/// The robot computer's end: one socket for every box camera.
pub struct BoxCameraReceiver {
    socket: UdpSocket,
    rig: Vec<CameraInfo>,
    sender: Option<IpAddr>,
    pub drops: DropCounter,
    pub foreign: u64,
    buf: Vec<u8>,
}

impl BoxCameraReceiver {
    /// Binds `local`; with `sender`, datagrams from other addresses are refused.
    pub fn bind(local: SocketAddr, rig: Vec<CameraInfo>, sender: Option<IpAddr>) -> Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, rig, sender, drops: DropCounter::new("box-camera"), foreign: 0, buf: vec![0u8; 65_536] })
    }

    /// Every frame waiting; bad datagrams are counted and dropped.
    pub fn drain(&mut self, out: &mut Vec<CameraFrame>) -> Result<()> {
        loop {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    if self.sender.is_some_and(|ip| ip != from.ip()) {
                        self.foreign += 1;
                        continue;
                    }
                    match decode(&self.buf[..n], &self.rig) {
                        Ok(f) => out.push(f),
                        Err(e) => self.drops.record(&e),
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e.into()),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::default_camera_rig;

    #[test]
    fn frames_round_trip_and_bad_datagrams_are_refused() {
        let rig = default_camera_rig();
        let f = CameraFrame {
            stamp: 1.25,
            camera: rig[2].clone(),
            format: PixelFormat::Rgb8,
            pixels: Vec::new(),
            truth_boxes: vec![PersonBox { person_id: 7, bbox_px: [10.0, 20.0, 30.5, 90.0], visible_fraction: 0.8 }],
        };
        assert_eq!(decode(&encode(&f), &rig).unwrap(), f);
        for bad in [&b"{"[..], br#"{"camera":9,"stamp":0,"boxes":[]}"#, br#"{"camera":0,"stamp":0,"boxes":[[5,5,1,1,0,1]]}"#, br#"{"camera":0,"stamp":0,"boxes":[[0,0,1e9,1,0,1]]}"#] {
            assert!(decode(bad, &rig).is_err(), "{}", String::from_utf8_lossy(bad));
        }
    }
}
