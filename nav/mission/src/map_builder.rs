//! Mapping beside the loop: every sweep the loop sees, deskewed, in the
//! robot frame, without the people the perception saw, goes to the
//! localisation crate's scan-to-map [`Mapper`] with the odometry's
//! increment since the previous sweep as its prior. `sheepdog sim
//! --build-map` and `sheepdog eval localize` feed it from the loop's
//! observations and write its map as PCD; `sheepdog map --record` feeds it
//! from a recording ([`map_recording`]: the recorded RS-16 packets through
//! the same driver, the recorded robot state as the odometry).

use std::path::Path;

use nalgebra::Isometry3;
use sheepdog_engine::Device;
use sheepdog_localization::{write_pcd, Mapper, MappingConfig, MappingStep, PcdEncoding, PointCloud};
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::Pose2;

use crate::ndt_localiser::{prepare_scan, relative, NdtLocaliserConfig};

pub struct MapBuilder {
    mapper: Mapper,
    robot_from_lidar: Isometry3<f64>,
    scan: NdtLocaliserConfig,
    last_odom: Option<Pose2>,
    /// Odometry at the previous sweep.
    odom_at_sweep: Option<Pose2>,
    velocity: [f64; 3],
}

impl MapBuilder {
    pub fn new(device: &Device, start_world: Pose2, robot_from_lidar: Isometry3<f64>, config: MappingConfig) -> Self {
        let start = [start_world.x, start_world.y, 0.0, 0.0, 0.0, start_world.yaw];
        // The sweep is kept finer than the localiser matches it: the map is made of it.
        let scan = NdtLocaliserConfig { scan_leaf_m: config.keyframe_leaf_m, ..Default::default() };
        Self { mapper: Mapper::new(device, start, config), robot_from_lidar, scan, last_odom: None, odom_at_sweep: None, velocity: [0.0; 3] }
    }

    /// One loop step's observations; the mapping step when a sweep came.
    pub fn observe(&mut self, obs: &Observations, people_world: &[[f64; 2]]) -> sheepdog_localization::Result<Option<MappingStep>> {
        if let Some(s) = &obs.state {
            self.last_odom = Some(s.pose_odom_from_robot);
            self.velocity = [s.forward, s.side, s.yaw_rate];
        }
        let (Some(sweep), Some(odom)) = (obs.sweeps.last(), self.last_odom) else { return Ok(None) };
        let inc = self.odom_at_sweep.map_or(Pose2::default(), |prev| relative(prev, odom));
        self.odom_at_sweep = Some(odom);
        let p = self.mapper.pose();
        let here = Pose2 { x: p[0], y: p[1], yaw: p[5] };
        let scan = prepare_scan(sweep, &self.robot_from_lidar, self.velocity, crate::stages::compose(here, inc), people_world, &self.scan);
        self.mapper.add_scan(&scan, &[inc.x, inc.y, 0.0, 0.0, 0.0, inc.yaw]).map(Some)
    }

    /// One loop step's observations with the robot's pose known (the
    /// simulator's truth at the sweep): the sweep placed there, unmatched.
    pub fn observe_at(&mut self, obs: &Observations, people_world: &[[f64; 2]], pose_world: Pose2) -> sheepdog_localization::Result<Option<MappingStep>> {
        if let Some(s) = &obs.state {
            self.last_odom = Some(s.pose_odom_from_robot);
            self.velocity = [s.forward, s.side, s.yaw_rate];
        }
        let (Some(sweep), Some(_)) = (obs.sweeps.last(), self.last_odom) else { return Ok(None) };
        let scan = prepare_scan(sweep, &self.robot_from_lidar, self.velocity, pose_world, people_world, &self.scan);
        self.mapper.add_scan_at(&scan, &[pose_world.x, pose_world.y, 0.0, 0.0, 0.0, pose_world.yaw]).map(Some)
    }

    pub fn mapper(&self) -> &Mapper {
        &self.mapper
    }

    /// The map so far, voxel-filtered.
    pub fn map(&self) -> sheepdog_localization::Result<PointCloud> {
        self.mapper.map_cloud()
    }

    /// Writes the map as binary PCD; returns its point count.
    pub fn write(&self, path: &Path) -> sheepdog_localization::Result<usize> {
        let cloud = self.map()?;
        write_pcd(path, &cloud, PcdEncoding::Binary)?;
        Ok(cloud.len())
    }
}

/// What mapping a recording did (and, when the recording holds the
/// simulator's true pose, how far the map's keyframes are from it).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RecordingMapReport {
    pub sweeps: u64,
    pub keyframes: usize,
    pub failed_matches: u64,
    pub loop_candidates: u64,
    pub loop_closures: u64,
    pub points: usize,
    /// Keyframe distance to the recorded truth (mean, max), before and after loop closure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keyframe_error_before_loops_m: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keyframe_error_after_loops_m: Option<[f64; 2]>,
}

/// The pose of a recorded `foxglove.PoseInFrame` message (planar).
/// The recorded true pose: a `foxglove.PoseInFrame` (today's recordings) or
/// the JSON of older ones.
fn recorded_pose(data: &[u8]) -> Option<Pose2> {
    sheepdog_robot_io::mcap::fox::decode_pose2(data).or_else(|| recorded_pose_json(data))
}

fn recorded_pose_json(data: &[u8]) -> Option<Pose2> {
    let v: serde_json::Value = serde_json::from_slice(data).ok()?;
    let p = &v["pose"];
    let (x, y) = (p["position"]["x"].as_f64()?, p["position"]["y"].as_f64()?);
    let (qz, qw) = (p["orientation"]["z"].as_f64()?, p["orientation"]["w"].as_f64()?);
    Some(Pose2 { x, y, yaw: 2.0 * qz.atan2(qw) })
}

fn lerp_pose(a: Pose2, b: Pose2, w: f64) -> Pose2 {
    Pose2 { x: a.x + w * (b.x - a.x), y: a.y + w * (b.y - a.y), yaw: a.yaw + w * crate::stages::wrap_angle(b.yaw - a.yaw) }
}

/// A recorded state (and the true pose recorded with it) at a time.
#[derive(Clone, Copy)]
struct Recorded {
    t: f64,
    state: sheepdog_robot_io::types::RobotState,
    truth: Option<Pose2>,
}

/// The odometry (and truth) at `t`, interpolated between two recorded
/// states: recordings keep the state at a few hertz, far below the sweep rate.
fn interpolate(a: &Recorded, b: &Recorded, t: f64) -> Recorded {
    let w = if b.t > a.t { ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0) } else { 1.0 };
    let mut state = b.state;
    state.pose_odom_from_robot = lerp_pose(a.state.pose_odom_from_robot, b.state.pose_odom_from_robot, w);
    let truth = match (a.truth, b.truth) {
        (Some(p), Some(q)) => Some(lerp_pose(p, q, w)),
        (p, q) => q.or(p),
    };
    Recorded { t, state, truth }
}

/// Maps a recording from `start_world` (or, when None, the first recorded
/// true pose, else the origin): every sweep the RS-16 driver rebuilds from
/// the recorded packets, with the odometry interpolated to its time
/// between the recorded robot states around it.
pub fn map_recording(path: &Path, device: &Device, start_world: Option<Pose2>, robot_from_lidar: Isometry3<f64>, config: MappingConfig) -> Result<(MapBuilder, RecordingMapReport), crate::MissionError> {
    use sheepdog_robot_io::mcap::{LidarReplayer, McapReader, TOPIC_POSE, TOPIC_STATE};
    let mut reader = McapReader::open(path)?;
    let mut replayer = LidarReplayer::default();
    let mut truth: Option<Pose2> = None;
    let mut prev: Option<Recorded> = None;
    let mut pending: Vec<(f64, sheepdog_robot_io::types::LidarSweep)> = Vec::new();
    let mut builder: Option<MapBuilder> = None;
    let mut keyframe_truth: Vec<Option<Pose2>> = Vec::new();
    let mut sweeps = Vec::new();
    let mut bad_states = 0u64;
    let mut feed = |at: &Recorded, sweep: sheepdog_robot_io::types::LidarSweep, builder: &mut Option<MapBuilder>| -> Result<(), crate::MissionError> {
        let b = builder.get_or_insert_with(|| MapBuilder::new(device, start_world.or(at.truth).unwrap_or_default(), robot_from_lidar, config.clone()));
        let obs = Observations { time_s: at.t, state: Some(at.state), sweeps: vec![sweep], ..Default::default() };
        if let Some(step) = b.observe(&obs, &[])? {
            if step.keyframe {
                keyframe_truth.push(at.truth);
            }
        }
        Ok(())
    };
    while let Some(m) = reader.next_message()? {
        let Some(topic) = reader.channels.get(&m.channel_id).map(|c| c.topic.clone()) else { continue };
        let t = m.log_time_ns as f64 * 1e-9;
        match topic.as_str() {
            TOPIC_STATE => match serde_json::from_slice::<serde_json::Value>(&m.data).ok().and_then(|v| serde_json::from_value(v["state"].clone()).ok()) {
                Some(state) => {
                    let cur = Recorded { t, state, truth };
                    // Sweeps before the first state have no odometry: dropped.
                    if let Some(p) = prev {
                        for (ts, sweep) in pending.drain(..) {
                            feed(&interpolate(&p, &cur, ts), sweep, &mut builder)?;
                        }
                    }
                    pending.clear();
                    prev = Some(cur);
                }
                None => bad_states += 1,
            },
            TOPIC_POSE => truth = recorded_pose(&m.data).or(truth),
            _ => replayer.push(&topic, &m, &mut sweeps),
        }
        pending.extend(sweeps.drain(..).map(|s| (t, s)));
    }
    if let Some(p) = prev {
        for (ts, sweep) in pending.drain(..) {
            feed(&Recorded { t: ts, ..p }, sweep, &mut builder)?;
        }
    }
    if bad_states > 0 {
        tracing::warn!(bad_states, "{}: robot state messages that did not parse were skipped", path.display());
    }
    let builder = builder.ok_or_else(|| crate::MissionError::Config { path: path.to_path_buf(), what: "no LiDAR sweep with a robot state before it: nothing to map (record with `sim --record FILE --raw-packets`: the mapper reads the RS-16 packets)".into() })?;
    let m = builder.mapper();
    let errors = |pick: fn(&sheepdog_localization::Keyframe) -> [f64; 6]| -> Option<[f64; 2]> {
        let e: Vec<f64> = m.keyframes().iter().zip(&keyframe_truth).filter_map(|(k, t)| t.map(|t| (pick(k)[0] - t.x).hypot(pick(k)[1] - t.y))).collect();
        (!e.is_empty()).then(|| [e.iter().sum::<f64>() / e.len() as f64, e.iter().copied().fold(0.0, f64::max)])
    };
    let report = RecordingMapReport {
        sweeps: m.sweeps,
        keyframes: m.keyframes().len(),
        failed_matches: m.failed_matches,
        loop_candidates: m.loop_candidates,
        loop_closures: m.loop_closures,
        points: 0,
        keyframe_error_before_loops_m: errors(|k| k.pose_before_loops),
        keyframe_error_after_loops_m: errors(|k| k.pose_world_from_robot),
    };
    Ok((builder, report))
}
