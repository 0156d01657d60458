//! The localisation evaluation: a map built by the robot itself on one
//! seed's patrol (drifting odometry, pedestrians, scan-to-map mapping), then
//! the loop with the NDT localiser on another seed's patrol, its estimate
//! scored at every step against the simulator's true pose. Kidnaps (the
//! simulator carries the robot away) are scored apart: how soon the
//! localiser noticed (reported itself unhealthy) and how soon its estimate
//! was back within `KIDNAP_RECOVERED_M` of the truth; the steps in between
//! are left out of the RMSE.

use std::time::Instant;

use serde::Serialize;
use sheepdog_engine::Device;
use sheepdog_localization::{MappingConfig, NdtMap, NdtMapConfig, PointCloud};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::{Fault, FaultKind, Scenario, Sim};

use crate::control::LoopParts;
use crate::map_builder::MapBuilder;
use crate::ndt_localiser::{NdtLocaliser, NdtLocaliserConfig};
use crate::stages::{wrap_angle, WaypointPatrol};
use crate::{drive, ControlLoop, MissionError, RobotConfig};

#[derive(Debug, Clone, Serialize)]
pub struct MsPerScan {
    pub median: f64,
    pub p99: f64,
}

/// A kidnap counts as recovered when the estimate is this close again (metres).
pub const KIDNAP_RECOVERED_M: f64 = 0.2;
/// ... noticed within this long and recovered within this long (seconds).
pub const KIDNAP_DETECT_S: f64 = 1.0;
pub const KIDNAP_RECOVER_S: f64 = 5.0;

/// One kidnap and what the localiser made of it.
#[derive(Debug, Clone, Serialize)]
pub struct KidnapReport {
    pub at_s: f64,
    pub distance_m: f64,
    /// Seconds until the localiser reported itself unhealthy.
    pub detected_after_s: Option<f64>,
    /// Seconds until the estimate was within `KIDNAP_RECOVERED_M` of the truth, healthy.
    pub recovered_after_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct LocalizeReport {
    pub seed: u64,
    pub duration_s: f64,
    pub rmse_m: f64,
    pub yaw_rmse_deg: f64,
    pub max_error_m: f64,
    /// The raw odometry's largest error on the same run, for scale.
    pub odometry_max_error_m: f64,
    /// Sweeps whose match was refused (not converged, low NVTL, a jump).
    pub divergences: u64,
    /// Times the localiser declared itself lost, and re-localisations taken.
    pub lost: u64,
    pub recoveries: u64,
    pub kidnaps: Vec<KidnapReport>,
    /// Kidnaps noticed within `KIDNAP_DETECT_S` and recovered within `KIDNAP_RECOVER_S`.
    pub kidnaps_recovered: usize,
    pub sweeps: u64,
    pub ms_per_scan: MsPerScan,
    /// The same in CPU time over all threads (the share of a shared
    /// machine's cores the localiser itself used; Linux).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_ms_per_scan: Option<MsPerScan>,
    pub backend: String,
    pub adapter: String,
    pub map_points: usize,
    /// Where the map came from: "built from seed N's patrol (D s)" or the file.
    pub map_source: String,
    pub robot_distance_m: f64,
    /// How the mapping run went, when the map was built here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_build: Option<MapBuildReport>,
}

/// The mapping run: its keyframes and how far its own poses strayed from the truth.
#[derive(Debug, Clone, Serialize)]
pub struct MapBuildReport {
    pub seed: u64,
    pub duration_s: f64,
    pub sweeps: u64,
    pub keyframes: usize,
    pub failed_matches: u64,
    pub points: usize,
    /// The mapper's pose against the simulator's at each sweep.
    pub max_pose_error_m: f64,
    pub final_pose_error_m: f64,
    pub max_yaw_error_deg: f64,
    /// The raw odometry's error at the end of the mapping run.
    pub final_odometry_error_m: f64,
    pub loop_candidates: u64,
    pub loop_closures: u64,
    /// The keyframes' distance to the truth (mean, max): as scan-to-map
    /// matching placed them, and in the map (after loop closure).
    pub keyframe_error_before_loops_m: [f64; 2],
    pub keyframe_error_after_loops_m: [f64; 2],
}

/// The points of a map PCD.
pub fn read_map_points(path: &std::path::Path) -> Result<Vec<[f32; 3]>, MissionError> {
    Ok(sheepdog_localization::read_pcd(path)?.points)
}

/// Writes a map as binary PCD.
pub fn write_map(path: &std::path::Path, cloud: &PointCloud) -> Result<(), MissionError> {
    Ok(sheepdog_localization::write_pcd(path, cloud, sheepdog_localization::PcdEncoding::Binary)?)
}

/// The robot configuration of a simulated run: defaults, the scenario's start and patrol.
pub fn robot_config_of(scn: &Scenario) -> RobotConfig {
    RobotConfig { start_pose: scn.start, patrol: scn.world.patrol.clone(), patrol_speed_mps: scn.patrol_speed_mps, ..Default::default() }
}

/// Patrols `scn` for its duration on odometry (no perception) and maps it.
pub fn build_map(scn: &Scenario, device: &Device, config: MappingConfig) -> Result<(PointCloud, MapBuildReport), MissionError> {
    let cfg = robot_config_of(scn);
    let mut sim = Sim::new(scn)?;
    let rig = sim.cameras().to_vec();
    let mut control = ControlLoop::new(LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None));
    let mut builder = MapBuilder::new(device, scn.start, cfg.robot_from_lidar(), config);
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let (mut k, mut failed) = (0u64, None);
    let (mut max_e, mut last_e, mut max_yaw, mut odo_e) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut keyframe_truth = Vec::new();
    drive(&mut sim, &mut control, |sim, _, obs, _| {
        k += 1;
        let truth = sim.truth().pose_world;
        match builder.observe(obs, &[]) {
            Ok(Some(step)) => {
                if step.keyframe {
                    keyframe_truth.push(truth);
                }
                let p = step.pose_world_from_robot;
                last_e = (p[0] - truth.x).hypot(p[1] - truth.y);
                max_e = max_e.max(last_e);
                max_yaw = max_yaw.max(wrap_angle(p[5] - truth.yaw).abs());
                tracing::debug!(t = obs.time_s, error_m = last_e, yaw_error_deg = wrap_angle(p[5] - truth.yaw).to_degrees(), matched = step.matched, keyframe = step.keyframe, "mapping step");
            }
            Ok(None) => {}
            Err(e) => {
                failed = Some(e);
                return false;
            }
        }
        if let Some(s) = &obs.state {
            let raw = crate::stages::compose(scn.start, s.pose_odom_from_robot);
            odo_e = (raw.x - truth.x).hypot(raw.y - truth.y);
        }
        k < steps
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    let cloud = builder.map()?;
    let m = builder.mapper();
    let errors = |pick: fn(&sheepdog_localization::Keyframe) -> [f64; 6]| -> [f64; 2] {
        let e: Vec<f64> = m.keyframes().iter().zip(&keyframe_truth).map(|(k, t)| {
            let p = pick(k);
            (p[0] - t.x).hypot(p[1] - t.y)
        }).collect();
        [e.iter().sum::<f64>() / e.len().max(1) as f64, e.iter().copied().fold(0.0, f64::max)]
    };
    let report = MapBuildReport {
        seed: scn.seed,
        duration_s: scn.duration_s,
        sweeps: m.sweeps,
        keyframes: m.keyframes().len(),
        failed_matches: m.failed_matches,
        points: cloud.len(),
        max_pose_error_m: max_e,
        final_pose_error_m: last_e,
        max_yaw_error_deg: max_yaw.to_degrees(),
        final_odometry_error_m: odo_e,
        loop_candidates: m.loop_candidates,
        loop_closures: m.loop_closures,
        keyframe_error_before_loops_m: errors(|k| k.pose_before_loops),
        keyframe_error_after_loops_m: errors(|k| k.pose_world_from_robot),
    };
    tracing::info!(?report, "map built");
    Ok((cloud, report))
}

/// Runs the loop with the NDT localiser on `map` over `scn` and scores it.
pub fn evaluate(scn: &Scenario, map_points: &[[f32; 3]], device: &Device, map_source: String, faults: Vec<Fault>) -> Result<LocalizeReport, MissionError> {
    let map = NdtMap::build(map_points, &NdtMapConfig::default())?;
    let cfg = robot_config_of(scn);
    let mut kidnaps: Vec<KidnapReport> = faults
        .iter()
        .filter_map(|f| match f.kind {
            FaultKind::Kidnap { distance_m } => Some(KidnapReport { at_s: f.start_s, distance_m, detected_after_s: None, recovered_after_s: None }),
            _ => None,
        })
        .collect();
    let mut sim = Sim::with_faults(scn, faults)?;
    let rig = sim.cameras().to_vec();
    let localiser = NdtLocaliser::new(&map, device, scn.start, cfg.robot_from_lidar(), NdtLocaliserConfig::default())?;
    let stats = localiser.stats();
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None);
    parts.localiser = Box::new(localiser);
    let mut control = ControlLoop::new(parts);
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let (mut k, mut n, mut se, mut se_yaw, mut max_e, mut odo_max) = (0u64, 0u64, 0.0, 0.0, 0.0f64, 0.0f64);
    let wall = Instant::now();
    drive(&mut sim, &mut control, |sim, _, obs, out| {
        k += 1;
        let truth = sim.truth().pose_world;
        // From the first sweep on (before it the estimate is the start pose).
        let e = out.pose.pose_world_from_robot;
        let d = (e.x - truth.x).hypot(e.y - truth.y);
        let kidnapped = score_kidnaps(&mut kidnaps, obs.time_s, out.pose.healthy, d);
        if !kidnapped && (out.pose.healthy || obs.time_s > 0.2) {
            let y = wrap_angle(e.yaw - truth.yaw);
            (n, se, se_yaw, max_e) = (n + 1, se + d * d, se_yaw + y * y, max_e.max(d));
        }
        if let Some(s) = &obs.state {
            let raw = crate::stages::compose(scn.start, s.pose_odom_from_robot);
            odo_max = odo_max.max((raw.x - truth.x).hypot(raw.y - truth.y));
        }
        k < steps
    })?;
    tracing::info!(seconds = wall.elapsed().as_secs_f64(), "localisation run done");
    let lr = control.report().localiser;
    let st = stats.lock().map(|s| s.clone()).unwrap_or_default();
    let kidnaps_recovered = kidnaps.iter().filter(|k| k.detected_after_s.is_some_and(|t| t <= KIDNAP_DETECT_S) && k.recovered_after_s.is_some_and(|t| t <= KIDNAP_RECOVER_S)).count();
    let n = n.max(1) as f64;
    Ok(LocalizeReport {
        seed: scn.seed,
        duration_s: scn.duration_s,
        rmse_m: (se / n).sqrt(),
        yaw_rmse_deg: (se_yaw / n).sqrt().to_degrees(),
        max_error_m: max_e,
        odometry_max_error_m: odo_max,
        divergences: lr.divergences,
        lost: st.lost,
        recoveries: st.recoveries,
        kidnaps,
        kidnaps_recovered,
        sweeps: lr.sweeps,
        ms_per_scan: MsPerScan { median: lr.ms_quantile(0.5).unwrap_or(f64::NAN), p99: lr.ms_quantile(0.99).unwrap_or(f64::NAN) },
        cpu_ms_per_scan: quantiles(&st.cpu_ms_per_scan),
        backend: device.backend_name().into(),
        adapter: device.adapter_name(),
        map_points: map_points.len(),
        map_source,
        robot_distance_m: sim.report(1.0).robot_distance_m,
        map_build: None,
    })
}

/// Updates the kidnaps' detection and recovery times at one step; whether
/// the step lies inside a kidnap's window (after it, before its recovery).
fn score_kidnaps(kidnaps: &mut [KidnapReport], t: f64, healthy: bool, error_m: f64) -> bool {
    let mut inside = false;
    for k in kidnaps.iter_mut().filter(|k| t >= k.at_s) {
        let since = t - k.at_s;
        if k.detected_after_s.is_none() && !healthy {
            k.detected_after_s = Some(since);
        }
        if k.recovered_after_s.is_none() {
            if k.detected_after_s.is_some() && healthy && error_m < KIDNAP_RECOVERED_M {
                k.recovered_after_s = Some(since);
            } else {
                inside = true;
            }
        }
    }
    inside
}

fn quantiles(v: &[f64]) -> Option<MsPerScan> {
    if v.is_empty() {
        return None;
    }
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some(MsPerScan { median: at(0.5), p99: at(0.99) })
}
