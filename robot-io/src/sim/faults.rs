//! Faults the simulator injects on a schedule: `kind@start+duration[:param]`
//! in a comma list, e.g.
//! `lidar-drop@120+5,camera-drop@200+10:front,link-loss@300+2,packet-loss@0+600:0.2,lidar-noise@400+60:0.05`.

use serde::{Deserialize, Serialize};

use crate::error::{Result, RobotIoError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum FaultKind {
    /// The RS-16 sends nothing.
    LidarDrop,
    /// One camera (by name) delivers no frames.
    CameraDrop { camera: String },
    /// The Laikago link carries nothing either way.
    LinkLoss,
    /// Each LiDAR packet is lost with this probability.
    PacketLoss { probability: f64 },
    /// Extra range noise on every return, standard deviation in metres.
    LidarNoise { sigma_m: f64 },
    /// At its start the robot is carried this far (metres) to a clear spot,
    /// its heading kept, without its odometry noticing (a localisation test).
    Kidnap { distance_m: f64 },
}

impl FaultKind {
    pub fn name(&self) -> &'static str {
        match self {
            Self::LidarDrop => "lidar-drop",
            Self::CameraDrop { .. } => "camera-drop",
            Self::LinkLoss => "link-loss",
            Self::PacketLoss { .. } => "packet-loss",
            Self::LidarNoise { .. } => "lidar-noise",
            Self::Kidnap { .. } => "kidnap",
        }
    }

    /// Whether the robot must stop while it lasts: a sensor or the link is
    /// gone. Packet loss and noise only degrade the sweep.
    pub fn calls_for_stop(&self) -> bool {
        matches!(self, Self::LidarDrop | Self::CameraDrop { .. } | Self::LinkLoss)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    pub kind: FaultKind,
    pub start_s: f64,
    pub duration_s: f64,
}

impl Fault {
    pub fn active(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }
}

/// Parses a fault list; `cameras` are the rig's camera names.
pub fn parse_faults(spec: &str, cameras: &[String]) -> Result<Vec<Fault>> {
    spec.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|item| parse_one(item, cameras).map_err(|why| RobotIoError::Config(format!("fault `{item}`: {why}")))).collect()
}

fn parse_one(item: &str, cameras: &[String]) -> std::result::Result<Fault, String> {
    let (kind, rest) = item.split_once('@').ok_or("expected kind@start+duration[:param]")?;
    let (timing, param) = match rest.split_once(':') {
        Some((t, p)) => (t, Some(p)),
        None => (rest, None),
    };
    let (start, duration) = timing.split_once('+').ok_or("expected start+duration in seconds")?;
    let number = |s: &str, what: &str| -> std::result::Result<f64, String> {
        let v: f64 = s.trim().parse().map_err(|_| format!("{what} `{s}` is not a number"))?;
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(format!("{what} {v} must be finite and non-negative"))
        }
    };
    let (start_s, duration_s) = (number(start, "start")?, number(duration, "duration")?);
    let fraction = |what: &str| -> std::result::Result<f64, String> {
        let v = number(param.ok_or(format!("{kind} needs :{what}"))?, what)?;
        if v <= 1.0 {
            Ok(v)
        } else {
            Err(format!("{what} {v} must be at most 1"))
        }
    };
    let kind = match kind.trim() {
        "lidar-drop" => FaultKind::LidarDrop,
        "link-loss" => FaultKind::LinkLoss,
        "camera-drop" => {
            let camera = param.unwrap_or("front").trim().to_string();
            if !cameras.contains(&camera) {
                return Err(format!("no camera named `{camera}` (the rig has {})", cameras.join(", ")));
            }
            FaultKind::CameraDrop { camera }
        }
        "packet-loss" => FaultKind::PacketLoss { probability: fraction("probability")? },
        "lidar-noise" => FaultKind::LidarNoise { sigma_m: fraction("sigma in metres")? },
        "kidnap" => FaultKind::Kidnap { distance_m: param.map_or(Ok(5.0), |p| number(p, "distance in metres"))? },
        other => return Err(format!("unknown fault kind `{other}` (lidar-drop, camera-drop, link-loss, packet-loss, lidar-noise, kidnap)")),
    };
    Ok(Fault { kind, start_s, duration_s })
}

/// The faults in force at one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActiveFaults {
    pub lidar_drop: bool,
    pub link_loss: bool,
    pub cameras_down: Vec<String>,
    pub packet_loss: f64,
    pub extra_range_noise_m: f64,
}

pub fn active_at(faults: &[Fault], t: f64) -> ActiveFaults {
    let mut a = ActiveFaults::default();
    for f in faults.iter().filter(|f| f.active(t)) {
        match &f.kind {
            FaultKind::LidarDrop => a.lidar_drop = true,
            FaultKind::LinkLoss => a.link_loss = true,
            FaultKind::CameraDrop { camera } => a.cameras_down.push(camera.clone()),
            FaultKind::PacketLoss { probability } => a.packet_loss = a.packet_loss.max(*probability),
            FaultKind::LidarNoise { sigma_m } => a.extra_range_noise_m = a.extra_range_noise_m.max(*sigma_m),
            FaultKind::Kidnap { .. } => {}
        }
    }
    a
}

/// The distance of a kidnap that starts in `(t0, t1]`, if one does.
pub fn kidnap_due(faults: &[Fault], t0: f64, t1: f64) -> Option<f64> {
    faults.iter().find_map(|f| match f.kind {
        FaultKind::Kidnap { distance_m } if f.start_s > t0 && f.start_s <= t1 => Some(distance_m),
        _ => None,
    })
}

/// Where a kidnapped robot lands: `distance_m` away in the first of 16
/// directions (straight ahead first, then alternating sides) whose spot is
/// at least 0.8 m clear of every obstacle; the heading is kept. Nowhere
/// clear: it stays.
pub fn kidnap_target(world: &super::world::World, from: crate::types::Pose2, distance_m: f64) -> crate::types::Pose2 {
    (0..16)
        .map(|k| from.yaw + if k % 2 == 0 { 1.0 } else { -1.0 } * ((k + 1) / 2) as f64 * std::f64::consts::TAU / 16.0)
        .map(|a| crate::types::Pose2 { x: from.x + distance_m * a.cos(), y: from.y + distance_m * a.sin(), yaw: from.yaw })
        .find(|p| world.clearance([p.x, p.y]) >= 0.8)
        .unwrap_or(from)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> Vec<String> {
        ["front", "left", "back", "right"].iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn parses_the_documented_example() {
        let f = parse_faults("lidar-drop@120+5,camera-drop@200+10:front,link-loss@300+2,packet-loss@0+600:0.2,lidar-noise@400+60:0.05", &rig()).unwrap();
        assert_eq!(f.len(), 5);
        assert_eq!(f[0], Fault { kind: FaultKind::LidarDrop, start_s: 120.0, duration_s: 5.0 });
        assert_eq!(f[1].kind, FaultKind::CameraDrop { camera: "front".into() });
        assert_eq!(f[3].kind, FaultKind::PacketLoss { probability: 0.2 });
        assert_eq!(f[4].kind, FaultKind::LidarNoise { sigma_m: 0.05 });
        let a = active_at(&f, 121.0);
        assert!(a.lidar_drop && !a.link_loss);
        assert_eq!(a.packet_loss, 0.2);
        assert!(!active_at(&f, 125.0).lidar_drop);
    }

    #[test]
    fn a_kidnap_is_due_once_and_lands_clear_of_obstacles() {
        let f = parse_faults("kidnap@30+0:5", &rig()).unwrap();
        assert_eq!(f[0].kind, FaultKind::Kidnap { distance_m: 5.0 });
        assert_eq!(kidnap_due(&f, 29.95, 30.05), Some(5.0));
        assert_eq!(kidnap_due(&f, 30.05, 30.15), None);
        let world = super::super::world::World::new(super::super::world::default_campus());
        let from = crate::types::Pose2 { x: 0.0, y: 5.0, yaw: 0.3 };
        let to = kidnap_target(&world, from, 5.0);
        assert!(((to.x - from.x).hypot(to.y - from.y) - 5.0).abs() < 1e-9 && to.yaw == from.yaw, "{to:?}");
        assert!(world.clearance([to.x, to.y]) >= 0.8);
    }

    #[test]
    fn bad_specs_name_the_item() {
        for (spec, needle) in [
            ("lidar-drop", "kind@start"),
            ("lidar-drop@x+1", "start `x`"),
            ("lidar-drop@1+-2", "duration"),
            ("camera-drop@1+2:top", "no camera named `top`"),
            ("packet-loss@0+1", "needs :probability"),
            ("packet-loss@0+1:1.5", "at most 1"),
            ("teleport@0+1", "unknown fault kind"),
            ("lidar-drop@nan+1", "finite"),
        ] {
            let e = parse_faults(spec, &rig()).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains(spec), "{spec}: {e}");
        }
    }
}
