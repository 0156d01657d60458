//! The perception evaluation: the one control loop in the simulator, the
//! robot walking back and forth near the central crossing of the scene, and
//! what the robot would act on scored against the simulator's truth: the
//! cycle's own social graph (too-close pairs) and crowd graph, the confirmed
//! tracks in it (coverage, MOTA and IDF1 on world positions, ID switches,
//! position error), overall and by range band.
//!
//! Truth is every active pedestrian within the working range whom the
//! robot's LiDAR could see if no one else stood in between (static
//! obstacles hide people, other people do not excuse a miss): a missed person
//! makes missed pairs. People in a band around the edge of the working range
//! are don't-care: neither missing them nor tracking them counts. Tracks are
//! matched to people by position (Hungarian, within `match_radius_m`), never
//! through the simulator's box owners. Positions are compared in the robot's
//! own world frame (the truth moved by the localiser's error at that
//! instant), so odometry drift is not counted as perception error.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use sheepdog_engine::Device;
use sheepdog_perception::hungarian::{max_weight_assignment, WeightMatrix};
use sheepdog_perception::mot_metrics::{evaluate_frames, position_similarity, ScoredFrame};
use sheepdog_perception::perception::{CycleOutput, PerceptionConfig, StageTimings};
use sheepdog_perception::social_graph::{EdgeLabel, SocialGraphConfig};
use sheepdog_perception::Vec2;
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::Pose2;

use crate::control::LoopParts;
use crate::stages::{HoldPosition, Mission, WaypointPatrol};
use crate::{drive, ControlLoop, MissionError, PerceptionStage, RobotConfig};

/// How the evaluation runs and scores.
#[derive(Debug, Clone, Serialize)]
pub struct PerceptionEvalConfig {
    /// The cycle's settings (the estimator's own defaults unless changed).
    pub cycle: PerceptionConfig,
    /// People within this range of the robot are scored, metres.
    pub working_range_m: f64,
    /// People within this distance of the working range's edge are don't-care.
    pub dont_care_m: f64,
    /// A track and a person farther apart than this are not the same, metres.
    pub match_radius_m: f64,
    /// The robot walks between its start and a point this far ahead (0: it stands).
    pub walk_m: f64,
    pub walk_speed_mps: f64,
}

impl Default for PerceptionEvalConfig {
    fn default() -> Self {
        Self {
            cycle: PerceptionConfig { working_range_m: 10.0, ..PerceptionConfig::default() },
            working_range_m: 10.0,
            dont_care_m: 0.5,
            match_radius_m: 1.0,
            walk_m: 4.0,
            walk_speed_mps: 0.5,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct ErrorStats {
    pub median: f64,
    pub p90: f64,
    pub n: usize,
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PrecisionRecall {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// True items (pairs, crowds) over the run.
    pub truth: usize,
}

/// The figures of one range band.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct BandReport {
    pub position_error_m: ErrorStats,
    pub coverage: f64,
    pub mota: f64,
    pub idf1: f64,
    pub id_switches_per_100: f64,
    /// True person-frames scored, and those matched by a confirmed track.
    pub person_frames: usize,
    pub track_frames: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct PerceptionReport {
    pub seed: u64,
    pub sim_seconds: f64,
    pub cycles: usize,
    pub pedestrians: usize,
    /// Position error of matched tracks within the working range.
    pub position_error_m: ErrorStats,
    pub pairs: PrecisionRecall,
    pub crowds: PrecisionRecall,
    /// Share of true person-frames matched by a confirmed track in the graph.
    pub coverage: f64,
    pub mota: f64,
    pub idf1: f64,
    pub id_switches_per_100: f64,
    pub track_frames: usize,
    pub by_range: BTreeMap<String, BandReport>,
    pub timings_ms_per_cycle: StageTimings,
    pub robot_walked_m: f64,
    /// The detector against the rendered pictures' truth boxes (only when
    /// the cameras draw pictures and the detector runs on them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detection: Option<DetectionReport>,
}

/// The detector's boxes against the truth boxes of the pictures it ran on:
/// one-to-one at IoU >= [`DETECTION_IOU`]; a truth box of a person less than
/// [`DETECTION_MIN_VISIBLE`] visible is don't-care (a detection on it counts
/// neither way). By the person's true range from the robot; a false
/// detection counts in the band of the range the cycle located it at, and
/// in none when it was not located (it still counts in the totals).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DetectionReport {
    pub recall: f64,
    pub precision: f64,
    pub truth_boxes: usize,
    pub detections: usize,
    pub iou_threshold: f64,
    /// Nearest band first.
    pub by_range: Vec<DetectionBand>,
    /// Share of the scored true person-frames (within the working range,
    /// outside the don't-care band) that some camera's picture of the cycle
    /// shows at least [`DETECTION_MIN_VISIBLE`] visible: what any detector
    /// could find once people hide people and the cameras' gaps hide more
    /// (tracks kept through an occlusion can cover beyond it).
    pub camera_visible_share: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct DetectionBand {
    /// The band's true range from the robot, e.g. `5-10m`.
    pub band: &'static str,
    pub recall: f64,
    pub precision: f64,
    /// Scored truth boxes of people in the band, and detections matched to them.
    pub truth_boxes: usize,
    pub matched: usize,
    /// Detections matched to no one, located in the band.
    pub false_detections: usize,
}

/// A detection and a truth box are the same person at this overlap.
pub const DETECTION_IOU: f64 = 0.5;
/// Truth boxes of people less visible than this are don't-care.
pub const DETECTION_MIN_VISIBLE: f64 = 0.4;
const DETECTION_BANDS: [(f64, f64, &str); 4] = [(0.0, 5.0, "0-5m"), (5.0, 10.0, "5-10m"), (10.0, 20.0, "10-20m"), (20.0, f64::INFINITY, "20m+")];

/// Running counts per detection band: (truth, matched, false).
#[derive(Default)]
struct DetectionScores {
    bands: [(usize, usize, usize); 4],
    false_unlocated: usize,
    pictures: usize,
    /// Scored true person-frames, and those some picture shows.
    scored_people: usize,
    visible_people: usize,
}

fn detection_band(range: f64) -> usize {
    DETECTION_BANDS.iter().position(|b| range >= b.0 && range < b.1).unwrap_or(DETECTION_BANDS.len() - 1)
}

impl DetectionScores {
    /// How many of the cycle's scored true people some picture shows.
    fn add_visibility(&mut self, c: &CycleTruth, stage: &PerceptionStage) {
        if stage.last_picture_truth.iter().all(Option::is_none) {
            return;
        }
        let shown: BTreeSet<u32> = stage.last_picture_truth.iter().flatten().flatten().filter(|b| b.visible_fraction >= DETECTION_MIN_VISIBLE).map(|b| b.person_id).collect();
        for g in c.truth.iter().filter(|g| !g.3) {
            self.scored_people += 1;
            self.visible_people += shown.contains(&g.0) as usize;
        }
    }

    /// One cycle: every camera that gave the detector a picture.
    fn add(&mut self, sim: &Sim, stage: &PerceptionStage, out: &CycleOutput, estimate: Pose2) {
        let t = sim.truth();
        let range_of = |id: u32| t.pedestrians.iter().find(|p| p.id == id).map(|p| (p.pos[0] - t.pose_world.x).hypot(p.pos[1] - t.pose_world.y));
        for (cam, truth) in stage.last_picture_truth.iter().enumerate() {
            let Some(truth) = truth else { continue };
            self.pictures += 1;
            let dets: Vec<&sheepdog_perception::perception::Observation> = out.observations.iter().filter(|o| o.camera == cam).collect();
            let mut w = WeightMatrix::filled(dets.len(), truth.len(), f64::NEG_INFINITY);
            for (i, d) in dets.iter().enumerate() {
                for (j, g) in truth.iter().enumerate() {
                    let [x0, y0, x1, y1] = g.bbox_px;
                    let iou = d.box_px.iou(&sheepdog_perception::geometry::BoxXyxy::new(x0, y0, x1, y1));
                    if iou >= DETECTION_IOU {
                        w.set(i, j, iou);
                    }
                }
            }
            let assignment: Vec<Option<usize>> = max_weight_assignment(&w).into_iter().enumerate().map(|(i, j)| j.filter(|&j| w.get(i, j).is_finite())).collect();
            for (i, m) in assignment.iter().enumerate() {
                match m {
                    Some(j) => {
                        if truth[*j].visible_fraction >= DETECTION_MIN_VISIBLE {
                            let band = detection_band(range_of(truth[*j].person_id).unwrap_or(f64::INFINITY));
                            self.bands[band].1 += 1;
                        }
                    }
                    None => match &dets[i].position {
                        Some(p) => self.bands[detection_band((p.position_world - Vec2::new(estimate.x, estimate.y)).norm())].2 += 1,
                        None => self.false_unlocated += 1,
                    },
                }
            }
            for g in truth.iter().filter(|g| g.visible_fraction >= DETECTION_MIN_VISIBLE) {
                self.bands[detection_band(range_of(g.person_id).unwrap_or(f64::INFINITY))].0 += 1;
            }
        }
    }

    fn report(&self) -> Option<DetectionReport> {
        if self.pictures == 0 {
            return None;
        }
        let ratio = |a: usize, b: usize| if b == 0 { f64::NAN } else { a as f64 / b as f64 };
        let by_range = DETECTION_BANDS
            .iter()
            .zip(&self.bands)
            .map(|(b, &(truth, matched, fp))| DetectionBand { band: b.2, recall: ratio(matched, truth), precision: ratio(matched, matched + fp), truth_boxes: truth, matched, false_detections: fp })
            .collect();
        let (truth, matched, fp) = self.bands.iter().fold((0, 0, self.false_unlocated), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
        Some(DetectionReport { recall: ratio(matched, truth), precision: ratio(matched, matched + fp), truth_boxes: truth, detections: matched + fp, iou_threshold: DETECTION_IOU, by_range, camera_visible_share: ratio(self.visible_people, self.scored_people) })
    }
}

const BANDS: [(f64, f64, &str); 2] = [(0.0, 5.0, "0-5m"), (5.0, 10.0, "5-10m")];

/// What one cycle gives the scorer: truth (id, position in the robot's
/// world frame, range, don't-care) and ours (track id, position).
struct CycleTruth {
    /// The robot's estimated position, where our ranges start.
    robot: Vec2,
    truth: Vec<(u32, Vec2, f64, bool)>,
    ours: Vec<(u64, Vec2)>,
    /// Ours index -> truth index.
    matched: Vec<Option<usize>>,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn stats(mut v: Vec<f64>) -> ErrorStats {
    ErrorStats { median: percentile(&mut v, 0.5), p90: percentile(&mut v, 0.9), n: v.len() }
}

fn pr(tp: usize, fp: usize, fn_: usize) -> PrecisionRecall {
    let ratio = |a: usize, b: usize| if a + b == 0 { f64::NAN } else { a as f64 / (a + b) as f64 };
    let (p, r) = (ratio(tp, fp), ratio(tp, fn_));
    PrecisionRecall { precision: p, recall: r, f1: 2.0 * p * r / (p + r), truth: tp + fn_ }
}

/// Runs the loop on `scn` and scores it.
pub fn evaluate(scn: &Scenario, device: &Device, robot_cfg: &RobotConfig, cfg: &PerceptionEvalConfig) -> Result<PerceptionReport, MissionError> {
    evaluate_with(scn, device, robot_cfg, cfg, None, None)
}

/// [`evaluate`] with the networks for cameras that draw pictures
/// (`scn.camera.pixels`): the detector finds the people, the re-id network
/// describes them, and the detections are scored against the truth boxes.
pub fn evaluate_with(
    scn: &Scenario,
    device: &Device,
    robot_cfg: &RobotConfig,
    cfg: &PerceptionEvalConfig,
    detector: Option<sheepdog_engine::Detector>,
    embedder: Option<sheepdog_engine::Embedder>,
) -> Result<PerceptionReport, MissionError> {
    if scn.camera.pixels && detector.is_none() {
        return Err(MissionError::Robot(sheepdog_robot_io::RobotIoError::Config("the cameras draw pictures (camera.pixels) but no detector was given".into())));
    }
    let mut sim = Sim::new(scn)?;
    let rig = sim.cameras().to_vec();
    let stage = PerceptionStage::new(device, &rig, robot_cfg.robot_from_lidar(), detector, embedder, cfg.cycle.clone())?;
    let mission: Box<dyn Mission> = if cfg.walk_m > 0.0 {
        let s = scn.start;
        let ahead = [s.x + cfg.walk_m * s.yaw.cos(), s.y + cfg.walk_m * s.yaw.sin()];
        Box::new(WaypointPatrol::new(vec![ahead, [s.x, s.y]], cfg.walk_speed_mps))
    } else {
        Box::new(HoldPosition)
    };
    let mut control = ControlLoop::new(LoopParts::standard(robot_cfg, &rig, mission, Some(stage)));
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let mut cycles: Vec<CycleTruth> = Vec::new();
    let mut scores = Scores::default();
    let mut detection = DetectionScores::default();
    let (mut timings, mut k) = (StageTimings::default(), 0u64);
    let (mut walked, mut last_pose): (f64, Option<Pose2>) = (0.0, None);
    let graph_cfg = cfg.cycle.graph.clone();
    drive(&mut sim, &mut control, |sim, control, _obs, step| {
        k += 1;
        let truth = sim.truth();
        if let Some(p) = last_pose {
            walked += (truth.pose_world.x - p.x).hypot(truth.pose_world.y - p.y);
        }
        last_pose = Some(truth.pose_world);
        if let Some(out) = &step.cycle {
            timings.accumulate(&out.timings);
            let c = cycle_truth(sim, out, step.pose.pose_world_from_robot, cfg);
            scores.add_graph(&c, out, &graph_cfg);
            if let Some(stage) = control.perception() {
                detection.add(sim, stage, out, step.pose.pose_world_from_robot);
                detection.add_visibility(&c, stage);
            }
            cycles.push(c);
        }
        k < steps
    })?;
    let n = cycles.len();
    let mut report = finish(scn, cfg, cycles, scores, timings.scaled(1.0 / n.max(1) as f64), walked);
    report.detection = detection.report();
    Ok(report)
}

/// The truth of one cycle in the robot's world frame, and our people matched to it.
fn cycle_truth(sim: &Sim, out: &CycleOutput, estimate: Pose2, cfg: &PerceptionEvalConfig) -> CycleTruth {
    let t = sim.truth();
    let true_pose = t.pose_world;
    // Moves a true world point into the frame the robot believes in.
    let (s, c) = (estimate.yaw - true_pose.yaw).sin_cos();
    let to_estimate = |p: [f64; 2]| {
        let (dx, dy) = (p[0] - true_pose.x, p[1] - true_pose.y);
        Vec2::new(estimate.x + c * dx - s * dy, estimate.y + s * dx + c * dy)
    };
    let lidar_height = sheepdog_robot_io::types::LIDAR_HEIGHT_M;
    let mut truth = Vec::new();
    for p in t.pedestrians.iter().filter(|p| p.active) {
        let range = (p.pos[0] - true_pose.x).hypot(p.pos[1] - true_pose.y);
        if range >= cfg.working_range_m + cfg.dont_care_m || range < 0.3 {
            continue;
        }
        // Hidden by the world (not by people): out of the truth.
        let dir = [(p.pos[0] - true_pose.x) / range, (p.pos[1] - true_pose.y) / range, 0.0];
        if sim.world().cast_ray([true_pose.x, true_pose.y, lidar_height], dir, range - p.radius_m).is_some() {
            continue;
        }
        let dont_care = range >= cfg.working_range_m - cfg.dont_care_m;
        truth.push((p.id, to_estimate(p.pos), range, dont_care));
    }
    let ours: Vec<(u64, Vec2)> = out.graph.people.iter().map(|p| (p.id, p.position_world)).collect();
    let mut w = WeightMatrix::filled(ours.len(), truth.len(), f64::NEG_INFINITY);
    for (i, o) in ours.iter().enumerate() {
        for (j, g) in truth.iter().enumerate() {
            let s = position_similarity(o.1, g.1, cfg.match_radius_m);
            if s >= 0.5 {
                w.set(i, j, 10.0 + s);
            }
        }
    }
    let matched = max_weight_assignment(&w).into_iter().enumerate().map(|(i, j)| j.filter(|&j| w.get(i, j).is_finite())).collect();
    CycleTruth { robot: Vec2::new(estimate.x, estimate.y), truth, ours, matched }
}

/// Pair and crowd counts.
#[derive(Default)]
struct Scores {
    pairs: (usize, usize, usize),
    crowds: (usize, usize, usize),
}

/// Connected components (size >= 2) of `pairs` over `nodes`.
fn components(nodes: &BTreeSet<u32>, pairs: &BTreeSet<(u32, u32)>) -> Vec<BTreeSet<u32>> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for &n in nodes {
        if seen.contains(&n) {
            continue;
        }
        let (mut comp, mut stack) = (BTreeSet::new(), vec![n]);
        while let Some(x) = stack.pop() {
            if comp.insert(x) {
                stack.extend(pairs.iter().filter_map(|&(a, b)| if a == x { Some(b) } else if b == x { Some(a) } else { None }));
            }
        }
        seen.extend(comp.iter().copied());
        if comp.len() >= 2 {
            out.push(comp);
        }
    }
    out
}

fn jaccard(a: &BTreeSet<u32>, b: &BTreeSet<u32>) -> f64 {
    a.intersection(b).count() as f64 / a.union(b).count().max(1) as f64
}

impl Scores {
    /// The cycle's own too-close edges and crowds against the truth's.
    fn add_graph(&mut self, c: &CycleTruth, out: &CycleOutput, graph_cfg: &SocialGraphConfig) {
        // Our people stand for the person they matched; unmatched ones for
        // no one (a placeholder ID that matches no truth).
        let placeholder = |i: usize| u32::MAX - i as u32;
        let who: BTreeMap<u64, (u32, bool)> = c
            .ours
            .iter()
            .enumerate()
            .map(|(i, o)| match c.matched[i] {
                Some(j) => (o.0, (c.truth[j].0, c.truth[j].3)),
                None => (o.0, (placeholder(i), false)),
            })
            .collect();
        let scored: BTreeSet<u32> = c.truth.iter().filter(|g| !g.3).map(|g| g.0).collect();
        let dont_care: BTreeSet<u32> = c.truth.iter().filter(|g| g.3).map(|g| g.0).collect();
        let mut truth_pairs = BTreeSet::new();
        for (a, ga) in c.truth.iter().enumerate() {
            for gb in &c.truth[a + 1..] {
                if (ga.1 - gb.1).norm() < graph_cfg.warning_m && !(ga.3 || gb.3) {
                    truth_pairs.insert((ga.0.min(gb.0), ga.0.max(gb.0)));
                }
            }
        }
        let ours_pairs: BTreeSet<(u32, u32)> = out
            .graph
            .edges
            .iter()
            .filter(|e| e.label != EdgeLabel::Safe)
            .filter_map(|e| {
                let (a, b) = (who.get(&e.a)?, who.get(&e.b)?);
                // An edge touching a don't-care person counts neither way.
                (!(a.1 || b.1 || dont_care.contains(&a.0) || dont_care.contains(&b.0))).then_some((a.0.min(b.0), a.0.max(b.0)))
            })
            .collect();
        self.pairs.0 += ours_pairs.intersection(&truth_pairs).count();
        self.pairs.1 += ours_pairs.difference(&truth_pairs).count();
        self.pairs.2 += truth_pairs.difference(&ours_pairs).count();
        let truth_crowds = components(&scored, &truth_pairs);
        let ours_crowds: Vec<BTreeSet<u32>> = out
            .crowds
            .iter()
            .map(|cr| cr.members.iter().filter_map(|m| who.get(m).map(|w| w.0)).collect::<BTreeSet<u32>>())
            .filter(|cr| cr.len() >= 2 && !cr.iter().all(|m| dont_care.contains(m)))
            .collect();
        let tp = truth_crowds.iter().filter(|g| ours_crowds.iter().any(|o| jaccard(g, o) >= 0.5)).count();
        self.crowds.0 += tp;
        self.crowds.2 += truth_crowds.len() - tp;
        self.crowds.1 += ours_crowds.iter().filter(|o| !truth_crowds.iter().any(|g| jaccard(g, o) >= 0.5)).count();
    }
}

/// MOT frames on world positions for the people whose true range is in
/// `[lo, hi)`: their tracks, and unmatched tracks whose estimated range is.
fn mot_frames(cycles: &[CycleTruth], lo: f64, hi: f64, cfg: &PerceptionEvalConfig) -> Vec<ScoredFrame> {
    cycles
        .iter()
        .map(|c| {
            let gt: Vec<usize> = (0..c.truth.len()).filter(|&j| !c.truth[j].3 && c.truth[j].2 >= lo && c.truth[j].2 < hi).collect();
            let hyp: Vec<usize> = (0..c.ours.len())
                .filter(|&i| match c.matched[i] {
                    Some(j) => gt.contains(&j),
                    None => {
                        // An unmatched track counts where it claims to be,
                        // unless that is the don't-care band.
                        let r = c.truth_range_estimate(i);
                        r >= lo && r < hi && r < cfg.working_range_m - cfg.dont_care_m
                    }
                })
                .collect();
            let mut similarity = WeightMatrix::filled(gt.len(), hyp.len(), 0.0);
            for (a, &j) in gt.iter().enumerate() {
                for (b, &i) in hyp.iter().enumerate() {
                    similarity.set(a, b, position_similarity(c.ours[i].1, c.truth[j].1, cfg.match_radius_m));
                }
            }
            ScoredFrame { gt_ids: gt.iter().map(|&j| c.truth[j].0 as i64).collect(), hyp_ids: hyp.iter().map(|&i| c.ours[i].0 as i64).collect(), similarity }
        })
        .collect()
}

impl CycleTruth {
    /// How far our person `i` claims to be from the robot.
    fn truth_range_estimate(&self, i: usize) -> f64 {
        (self.ours[i].1 - self.robot).norm()
    }
}

fn band(cycles: &[CycleTruth], lo: f64, hi: f64, cfg: &PerceptionEvalConfig) -> BandReport {
    let frames = mot_frames(cycles, lo, hi, cfg);
    let r = evaluate_frames(&frames, 0.5);
    let mut errors = Vec::new();
    for c in cycles {
        for (i, m) in c.matched.iter().enumerate() {
            if let Some(j) = *m {
                let g = &c.truth[j];
                if !g.3 && g.2 >= lo && g.2 < hi {
                    errors.push((c.ours[i].1 - g.1).norm());
                }
            }
        }
    }
    BandReport {
        position_error_m: stats(errors),
        coverage: r.recall,
        mota: r.mota,
        idf1: r.idf1,
        id_switches_per_100: 100.0 * r.id_switches as f64 / r.clear.matches.max(1) as f64,
        person_frames: r.clear.gt,
        track_frames: r.clear.matches,
    }
}

fn finish(scn: &Scenario, cfg: &PerceptionEvalConfig, cycles: Vec<CycleTruth>, scores: Scores, timings: StageTimings, walked: f64) -> PerceptionReport {
    let all = band(&cycles, 0.0, cfg.working_range_m, cfg);
    let by_range = BANDS.iter().map(|&(lo, hi, name)| (name.to_string(), band(&cycles, lo, hi, cfg))).collect();
    let (p, c) = (scores.pairs, scores.crowds);
    PerceptionReport {
        seed: scn.seed,
        sim_seconds: scn.duration_s,
        cycles: cycles.len(),
        pedestrians: scn.crowd.count,
        position_error_m: all.position_error_m,
        pairs: pr(p.0, p.1, p.2),
        crowds: pr(c.0, c.1, c.2),
        coverage: all.coverage,
        mota: all.mota,
        idf1: all.idf1,
        id_switches_per_100: all.id_switches_per_100,
        track_frames: all.track_frames,
        by_range,
        timings_ms_per_cycle: timings,
        robot_walked_m: walked,
        detection: None,
    }
}
