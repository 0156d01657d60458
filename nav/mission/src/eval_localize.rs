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
use crate::ndt_localiser::{thread_cpu_ns, NdtLocaliser, NdtLocaliserConfig, SweepTrace};
use crate::stages::{wrap_angle, WaypointPatrol};
use crate::{drive, ControlLoop, MissionError, RobotConfig};

#[derive(Debug, Clone, Serialize)]
pub struct MsPerScan {
    pub median: f64,
    pub p99: f64,
}

/// Where the localiser (and the mapper) learn where the people are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PeopleSource {
    /// Nobody is masked: every return is matched.
    None,
    /// The simulator's pedestrians within `PEOPLE_RANGE_M`, standing in for
    /// the tracker (the evaluation runs no cameras: four detectors per
    /// sweep on the CPU would take minutes of every simulated second).
    #[default]
    SimTruth,
}

/// The people the tracker stand-in reports: those within this range of the robot (metres).
pub const PEOPLE_RANGE_M: f64 = 15.0;

/// How the map of an evaluation is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MapPoses {
    /// Scan-to-map matching with loop closure: the robot's own map.
    #[default]
    Mapped,
    /// Every keyframe at the simulator's true pose: a perfect map, to tell
    /// the map's error from the matcher's.
    Truth,
}

/// The active pedestrians near the robot, world frame.
fn people_near(truth: &sheepdog_robot_io::sim::Truth<'_>, source: PeopleSource) -> Vec<[f64; 2]> {
    if source == PeopleSource::None {
        return Vec::new();
    }
    let r = truth.pose_world;
    truth.pedestrians.iter().filter(|p| p.active && (p.pos[0] - r.x).hypot(p.pos[1] - r.y) < PEOPLE_RANGE_M).map(|p| p.pos).collect()
}

/// A localiser that sees the people of a shared list (filled by the
/// evaluation from the simulator) beside those of the loop's perception.
struct WithPeople<L> {
    inner: L,
    people: std::sync::Arc<std::sync::Mutex<Vec<[f64; 2]>>>,
}

impl<L: crate::stages::Localiser> crate::stages::Localiser for WithPeople<L> {
    fn update(&mut self, obs: &sheepdog_robot_io::robot::Observations, people_world: &[[f64; 2]]) -> crate::stages::PoseEstimate {
        let mut people = self.people.lock().map(|p| p.clone()).unwrap_or_default();
        people.extend_from_slice(people_world);
        self.inner.update(obs, &people)
    }

    fn report(&self) -> crate::stages::LocaliserReport {
        self.inner.report()
    }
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
    /// The mean error in the true body frame (forward, left), metres: a
    /// bias here is a timing or map offset, not noise.
    pub along_track_mean_m: f64,
    pub cross_track_mean_m: f64,
    /// The raw odometry's largest error on the same run, for scale.
    pub odometry_max_error_m: f64,
    /// Sweeps whose match was refused (not converged, low NVTL, a jump).
    pub divergences: u64,
    /// Of which outside the kidnaps' windows (false alarms).
    pub divergences_outside_kidnaps: u64,
    /// Times the localiser declared itself lost, and re-localisations taken.
    pub lost: u64,
    pub lost_outside_kidnaps: u64,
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
    /// The same on the localiser's thread alone (Linux): with the scorer on
    /// that thread (the default) the sweep's whole cost, without the
    /// simulator's and other threads' time that the process figure counts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thread_cpu_ms_per_scan: Option<MsPerScan>,
    /// Wall time of the scan preparation (deskew, crop, people, voxel filter) and of the alignment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage_ms: Option<StageMs>,
    /// Where the people masked came from, and how much of a sweep fell on them.
    pub people: PeopleSource,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points_on_people: Option<PeopleShare>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nvtl: Option<NvtlSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub matched_points_median: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations_median: Option<f64>,
    pub backend: String,
    pub adapter: String,
    pub map_points: usize,
    /// Where the map came from: "built from seed N's patrol (D s)" or the file.
    pub map_source: String,
    pub robot_distance_m: f64,
    /// How the mapping run went, when the map was built here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_build: Option<MapBuildReport>,
    /// Every sweep's record (written apart with `--trace`, not in the report).
    #[serde(skip)]
    pub trace: Vec<SweepTrace>,
}

/// The mapping run: its keyframes and how far its own poses strayed from the truth.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct MapBuildReport {
    /// Where the keyframes were placed, and whose points were masked.
    pub poses: MapPoses,
    pub people: PeopleSource,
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

/// Patrols `scn` for its duration on odometry (no perception) and maps it
/// (the people of `people` masked; keyframes where `poses` says).
pub fn build_map(scn: &Scenario, device: &Device, config: MappingConfig, people: PeopleSource, poses: MapPoses) -> Result<(PointCloud, MapBuildReport), MissionError> {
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
        let t = sim.truth();
        let truth = t.pose_world;
        let near = people_near(&t, people);
        let step = match poses {
            MapPoses::Mapped => builder.observe(obs, &near),
            MapPoses::Truth => builder.observe_at(obs, &near, truth),
        };
        match step {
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
        poses,
        people,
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

/// What the evaluation's localiser is and sees.
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    pub people: PeopleSource,
    pub localiser: NdtLocaliserConfig,
}

/// Runs the loop with the NDT localiser on `map` over `scn` and scores it.
pub fn evaluate(scn: &Scenario, map_points: &[[f32; 3]], device: &Device, map_source: String, faults: Vec<Fault>, options: &EvalOptions) -> Result<LocalizeReport, MissionError> {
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
    let localiser = NdtLocaliser::new(&map, device, scn.start, cfg.robot_from_lidar(), options.localiser.clone())?;
    let stats = localiser.stats();
    let people = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None);
    parts.localiser = Box::new(WithPeople { inner: localiser, people: people.clone() });
    let mut control = ControlLoop::new(parts);
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let (mut k, mut n, mut se, mut se_yaw, mut max_e, mut odo_max) = (0u64, 0u64, 0.0, 0.0, 0.0f64, 0.0f64);
    let (mut sum_along, mut sum_cross) = (0.0f64, 0.0f64);
    // Per sweep step: its time and whether it lay inside a kidnap's window.
    let mut sweep_steps: Vec<(f64, bool)> = Vec::new();
    let wall = Instant::now();
    drive(&mut sim, &mut control, |sim, _, obs, out| {
        k += 1;
        let t = sim.truth();
        let truth = t.pose_world;
        if let Ok(mut p) = people.lock() {
            *p = people_near(&t, options.people);
        }
        // From the first sweep on (before it the estimate is the start pose).
        let e = out.pose.pose_world_from_robot;
        let (dx, dy) = (e.x - truth.x, e.y - truth.y);
        let d = dx.hypot(dy);
        let kidnapped = score_kidnaps(&mut kidnaps, obs.time_s, out.pose.healthy, d);
        if !obs.sweeps.is_empty() {
            sweep_steps.push((obs.time_s, kidnapped));
        }
        if !kidnapped && (out.pose.healthy || obs.time_s > 0.2) {
            let y = wrap_angle(e.yaw - truth.yaw);
            (n, se, se_yaw, max_e) = (n + 1, se + d * d, se_yaw + y * y, max_e.max(d));
            // The error in the true body frame: a lag of the estimate behind
            // the robot (a stamp off its sweep) is a negative along-track mean.
            let (sy, cy) = truth.yaw.sin_cos();
            (sum_along, sum_cross) = (sum_along + cy * dx + sy * dy, sum_cross - sy * dx + cy * dy);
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
    let breakdown = Breakdown::of(&st.trace, &sweep_steps);
    let n = n.max(1) as f64;
    Ok(LocalizeReport {
        seed: scn.seed,
        duration_s: scn.duration_s,
        rmse_m: (se / n).sqrt(),
        yaw_rmse_deg: (se_yaw / n).sqrt().to_degrees(),
        max_error_m: max_e,
        along_track_mean_m: sum_along / n,
        cross_track_mean_m: sum_cross / n,
        odometry_max_error_m: odo_max,
        divergences: lr.divergences,
        divergences_outside_kidnaps: breakdown.refused_outside,
        lost: st.lost,
        lost_outside_kidnaps: breakdown.lost_outside,
        recoveries: st.recoveries,
        kidnaps,
        kidnaps_recovered,
        sweeps: lr.sweeps,
        ms_per_scan: MsPerScan { median: lr.ms_quantile(0.5).unwrap_or(f64::NAN), p99: lr.ms_quantile(0.99).unwrap_or(f64::NAN) },
        cpu_ms_per_scan: quantiles(&st.cpu_ms_per_scan),
        thread_cpu_ms_per_scan: quantiles(&st.thread_cpu_ms_per_scan),
        stage_ms: breakdown.stage_ms,
        people: options.people,
        points_on_people: breakdown.on_people,
        nvtl: breakdown.nvtl,
        matched_points_median: breakdown.matched_points_median,
        iterations_median: breakdown.iterations_median,
        backend: device.backend_name().into(),
        adapter: device.adapter_name(),
        map_points: map_points.len(),
        map_source,
        robot_distance_m: sim.report(1.0).robot_distance_m,
        map_build: None,
        trace: st.trace,
    })
}

/// Wall time per stage of a sweep's localisation (medians and p99, milliseconds).
#[derive(Debug, Clone, Serialize)]
pub struct StageMs {
    pub prepare: MsPerScan,
    pub align: MsPerScan,
    /// The same in CPU time of the localiser's thread (Linux).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prepare_cpu: Option<MsPerScan>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub align_cpu: Option<MsPerScan>,
}

/// The share of a sweep's in-range returns that fell on people (and were dropped when masked).
#[derive(Debug, Clone, Serialize)]
pub struct PeopleShare {
    pub mean: f64,
    pub max: f64,
}

/// The finest-layer NVTL of the matches outside kidnap windows (median, 1st percentile, minimum).
#[derive(Debug, Clone, Serialize)]
pub struct NvtlSummary {
    pub median: f64,
    pub p01: f64,
    pub min: f64,
}

struct Breakdown {
    refused_outside: u64,
    lost_outside: u64,
    stage_ms: Option<StageMs>,
    on_people: Option<PeopleShare>,
    nvtl: Option<NvtlSummary>,
    matched_points_median: Option<f64>,
    iterations_median: Option<f64>,
}

impl Breakdown {
    /// The localiser's trace, each sweep told whether it lay inside a kidnap window (by its time).
    fn of(trace: &[SweepTrace], sweep_steps: &[(f64, bool)]) -> Self {
        // Both are in time order: a binary search finds a sweep's step.
        let inside = |t: f64| {
            let i = sweep_steps.partition_point(|s| s.0 < t - 1e-9);
            sweep_steps.get(i).is_some_and(|s| (s.0 - t).abs() < 1e-9 && s.1)
        };
        let outside: Vec<&SweepTrace> = trace.iter().filter(|s| !inside(s.time_s)).collect();
        let refused_outside = outside.iter().filter(|s| s.rejected.is_some()).count() as u64;
        // A lost episode starts at a sweep that is lost while the previous
        // one was not; that previous one's refusal caused it (the lost
        // sweep itself may be the one that recovers from a kidnap).
        let lost_outside = trace.windows(2).filter(|w| w[1].lost && !w[0].lost && !inside(w[0].time_s)).count() as u64;
        let col = |f: &dyn Fn(&SweepTrace) -> f64| -> Vec<f64> { trace.iter().map(f).collect() };
        let stage_ms = quantiles(&col(&|s| s.prepare_ms)).zip(quantiles(&col(&|s| s.align_ms))).map(|(prepare, align)| {
            let cpu = thread_cpu_ns().is_some();
            StageMs { prepare, align, prepare_cpu: quantiles(&col(&|s| s.prepare_cpu_ms)).filter(|_| cpu), align_cpu: quantiles(&col(&|s| s.align_cpu_ms)).filter(|_| cpu) }
        });
        let shares: Vec<f64> = trace.iter().filter(|s| s.in_range > 0).map(|s| s.on_people as f64 / s.in_range as f64).collect();
        let on_people = (!shares.is_empty()).then(|| PeopleShare { mean: shares.iter().sum::<f64>() / shares.len() as f64, max: shares.iter().copied().fold(0.0, f64::max) });
        let mut nv: Vec<f64> = outside.iter().filter(|s| !s.lost && s.iterations > 0).map(|s| s.nvtl).collect();
        nv.sort_by(f64::total_cmp);
        let at = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        let nvtl = (!nv.is_empty()).then(|| NvtlSummary { median: at(&nv, 0.5), p01: at(&nv, 0.01), min: nv[0] });
        let median = |mut v: Vec<f64>| -> Option<f64> {
            v.sort_by(f64::total_cmp);
            (!v.is_empty()).then(|| at(&v, 0.5))
        };
        Self {
            refused_outside,
            lost_outside,
            stage_ms,
            on_people,
            nvtl,
            matched_points_median: median(col(&|s| s.matched_points as f64)),
            iterations_median: median(trace.iter().filter(|s| s.iterations > 0).map(|s| s.iterations as f64).collect()),
        }
    }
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
