//! The perception cycle (DESIGN.md, "The cycle"; issue 5, item 6): the four
//! cameras' frames and one LiDAR sweep in, tracks and the social and crowd
//! graphs out, every stage timed.
//!
//! 1. detect: the engine's detector on every camera that delivered a frame,
//!    in one batch (or the boxes a camera already gives, as the simulator's do);
//! 2. embed: re-id embeddings of every person box, cropped from the pixels the
//!    detector already put on the device;
//! 3. project: the sweep into every camera at once, the depths inside the
//!    inner part of every box;
//! 4. locate: robust LiDAR depth and the visual fallback to a world position
//!    with its covariance ([`crate::person_position`]);
//! 5. track: [`crate::tracking::Tracker`] (F-RVO prediction, appearance then IoU);
//! 6. graphs: the social graph of the confirmed people seen this cycle within
//!    the working range, and the crowds with their stable IDs.
//!
//! A camera that stops delivering only narrows the coverage; a bad box is
//! dropped with a warning; the cycle itself fails only when the engine does.

use std::time::Instant;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use sheepdog_engine::detect::Detector;
use sheepdog_engine::embed::{pack, sizes_of, CropBox, Embedder};
use sheepdog_engine::pipeline::PERSON;
use sheepdog_engine::projection::{ProjectionBox, ProjectionCamera, Projector};
use sheepdog_engine::Device;

use crate::geometry::BoxXyxy;
use crate::person_position::{locate_person_behind, BoxDepth, PersonPosition, PinholeCamera, PositionConfig, PositionSource};
use crate::social_graph::{Crowd, CrowdTracker, Person, SocialGraph, SocialGraphConfig};
use crate::tracking::{Detection, Tracker, TrackerConfig};
use crate::Vec2;

/// Everything the cycle can be told (TOML, every key optional).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct PerceptionConfig {
    pub position: PositionConfig,
    pub tracker: TrackerConfig,
    pub graph: SocialGraphConfig,
    /// People farther than this from the robot stay out of the graphs, metres
    /// (0: no limit).
    pub working_range_m: f64,
    /// Two boxes in one camera whose intersection covers at least this
    /// fraction of the smaller one: the farther person is partly behind the
    /// nearer, and the nearer one's LiDAR surface is not theirs.
    pub occlusion_overlap: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            position: PositionConfig::default(),
            tracker: TrackerConfig::default(),
            graph: SocialGraphConfig::default(),
            working_range_m: 0.0,
            occlusion_overlap: 0.3,
        }
    }
}

/// Intersection of two boxes over the smaller one's area.
fn overlap_of_smaller(a: &BoxXyxy, b: &BoxXyxy) -> f64 {
    let w = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0.0);
    let h = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0.0);
    let smaller = a.area().min(b.area());
    if smaller > 0.0 {
        w * h / smaller
    } else {
        0.0
    }
}

/// One camera of the rig: its intrinsics and pose on the robot.
#[derive(Debug, Clone)]
pub struct RigCamera {
    pub camera: PinholeCamera,
}

/// What one camera delivered this cycle.
pub enum CameraInput<'a> {
    /// A picture: the detector finds the people.
    Image(&'a image::RgbaImage),
    /// Person boxes (x0, y0, x1, y1 pixels) from a camera that detects by
    /// itself, as the simulator's do; no pixels, so no embeddings.
    Boxes(&'a [[f64; 4]]),
    /// Nothing this cycle (a camera that stopped, a dropped frame).
    Missing,
}

/// The cycle's input. `sweep_lidar`: the sweep's points in the LiDAR frame.
pub struct CycleInput<'a> {
    pub time_s: f64,
    pub cameras: Vec<CameraInput<'a>>,
    pub sweep_lidar: &'a [[f32; 3]],
    pub pose_world_from_robot: Isometry3<f64>,
}

/// One person box of this cycle, in input order (camera by camera).
#[derive(Debug, Clone)]
pub struct Observation {
    pub camera: usize,
    pub box_px: BoxXyxy,
    /// Detector score (1 for given boxes).
    pub score: f32,
    pub embedding: Option<Vec<f32>>,
    pub position: Option<PersonPosition>,
    /// Track it went to (`None`: not located, or refused by the tracker).
    pub track_id: Option<u64>,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    pub detect_ms: f64,
    pub embed_ms: f64,
    pub project_ms: f64,
    pub locate_ms: f64,
    pub track_ms: f64,
    pub graphs_ms: f64,
    pub total_ms: f64,
}

impl StageTimings {
    /// Adds another cycle's timings (for means over a run).
    pub fn accumulate(&mut self, o: &StageTimings) {
        self.detect_ms += o.detect_ms;
        self.embed_ms += o.embed_ms;
        self.project_ms += o.project_ms;
        self.locate_ms += o.locate_ms;
        self.track_ms += o.track_ms;
        self.graphs_ms += o.graphs_ms;
        self.total_ms += o.total_ms;
    }

    pub fn scaled(&self, k: f64) -> StageTimings {
        StageTimings {
            detect_ms: self.detect_ms * k,
            embed_ms: self.embed_ms * k,
            project_ms: self.project_ms * k,
            locate_ms: self.locate_ms * k,
            track_ms: self.track_ms * k,
            graphs_ms: self.graphs_ms * k,
            total_ms: self.total_ms * k,
        }
    }
}

/// What one cycle produced.
#[derive(Debug, Clone)]
pub struct CycleOutput {
    pub observations: Vec<Observation>,
    pub graph: SocialGraph,
    pub crowds: Vec<Crowd>,
    pub timings: StageTimings,
}

#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("perception cycle: {0}")]
    Engine(#[from] sheepdog_engine::EngineError),
    #[error("perception cycle: {0}")]
    Input(String),
}

/// The assembled cycle. The detector and embedder are optional: without a
/// detector only cameras that give boxes contribute; without an embedder
/// the tracker matches by IoU alone.
pub struct PerceptionCycle {
    rig: Vec<RigCamera>,
    cfg: PerceptionConfig,
    detector: Option<Detector>,
    embedder: Option<Embedder>,
    projector: Projector,
    tracker: Tracker,
    crowds: CrowdTracker,
}

fn ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

impl PerceptionCycle {
    /// `robot_from_lidar`: where the LiDAR sits on the robot. `max_points`
    /// bounds a sweep (larger ones are an error, not a truncation).
    pub fn new(
        device: &Device,
        rig: Vec<RigCamera>,
        robot_from_lidar: Isometry3<f64>,
        detector: Option<Detector>,
        embedder: Option<Embedder>,
        cfg: PerceptionConfig,
        max_points: usize,
    ) -> Result<Self, PerceptionError> {
        if rig.is_empty() {
            return Err(PerceptionError::Input("the camera rig is empty".into()));
        }
        let cams: Vec<ProjectionCamera> = rig.iter().map(|c| projection_camera(&c.camera, &robot_from_lidar)).collect();
        // Box and depth capacities: far more people than a street holds.
        let projector = Projector::new(device, &cams, max_points, 512, 4096)?;
        Ok(Self {
            rig,
            tracker: Tracker::new(cfg.tracker.clone()),
            crowds: CrowdTracker::new(cfg.graph.clone()),
            cfg,
            detector,
            embedder,
            projector,
        })
    }

    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    pub fn config(&self) -> &PerceptionConfig {
        &self.cfg
    }

    /// One cycle.
    pub fn run(&mut self, input: &CycleInput<'_>) -> Result<CycleOutput, PerceptionError> {
        let start = Instant::now();
        let mut timings = StageTimings::default();
        if input.cameras.len() != self.rig.len() {
            return Err(PerceptionError::Input(format!("{} camera inputs for a rig of {}", input.cameras.len(), self.rig.len())));
        }

        // 1-2. Boxes per camera: the detector on the pictures (one batch), the
        // embedder on their person boxes (one more submission).
        let mut observations: Vec<Observation> = Vec::new();
        let pictures: Vec<(usize, &image::RgbaImage)> = input
            .cameras
            .iter()
            .enumerate()
            .filter_map(|(i, c)| if let CameraInput::Image(img) = c { Some((i, *img)) } else { None })
            .collect();
        let mut picture_boxes: Vec<Vec<Observation>> = vec![Vec::new(); self.rig.len()];
        if !pictures.is_empty() {
            match self.detector.as_mut() {
                None => tracing::warn!(cameras = pictures.len(), "camera pictures but no detector: those cameras are skipped"),
                Some(detector) => {
                    let t = Instant::now();
                    let images: Vec<&image::RgbaImage> = pictures.iter().map(|p| p.1).collect();
                    let (sizes, packed) = (sizes_of(&images), pack(&images));
                    let detections = detector.detect_packed(&sizes, &packed)?;
                    timings.detect_ms = ms(t);
                    let mut crops = Vec::new();
                    for (k, dets) in detections.iter().enumerate() {
                        let cam = pictures[k].0;
                        for d in dets.iter().filter(|d| d.class_id == PERSON) {
                            let [x0, y0, x1, y1] = d.box_xyxy;
                            crops.push(CropBox { image: k, xyxy: d.box_xyxy });
                            picture_boxes[cam].push(Observation {
                                camera: cam,
                                box_px: BoxXyxy::new(x0 as f64, y0 as f64, x1 as f64, y1 as f64),
                                score: d.score,
                                embedding: None,
                                position: None,
                                track_id: None,
                            });
                        }
                    }
                    if let (Some(embedder), Some(graph), false) = (self.embedder.as_mut(), detector.compiled_graph(), crops.is_empty()) {
                        let t = Instant::now();
                        let embeddings = embedder.embed_sharing(&sizes, &packed, &crops, graph)?;
                        let mut it = embeddings.into_iter();
                        for obs in picture_boxes.iter_mut().flatten() {
                            obs.embedding = it.next();
                        }
                        timings.embed_ms = ms(t);
                    }
                }
            }
        }
        for (cam, c) in input.cameras.iter().enumerate() {
            match c {
                CameraInput::Image(_) => observations.append(&mut picture_boxes[cam]),
                CameraInput::Boxes(boxes) => observations.extend(boxes.iter().map(|b| Observation {
                    camera: cam,
                    box_px: BoxXyxy::new(b[0], b[1], b[2], b[3]),
                    score: 1.0,
                    embedding: None,
                    position: None,
                    track_id: None,
                })),
                CameraInput::Missing => {}
            }
        }

        // 3. Depths inside the inner part of every usable box.
        let t = Instant::now();
        let usable: Vec<usize> = (0..observations.len()).filter(|&i| observations[i].box_px.is_finite() && observations[i].box_px.area() > 0.0).collect();
        let proj_boxes: Vec<ProjectionBox> = usable
            .iter()
            .map(|&i| {
                let o = &observations[i];
                let (c, (hw, hh)) = (o.box_px.center(), self.cfg.position.inner_half_size(&o.box_px));
                ProjectionBox { camera: o.camera, xyxy: [(c.x - hw) as f32, (c.y - hh) as f32, (c.x + hw) as f32, (c.y + hh) as f32] }
            })
            .collect();
        let points: Vec<[f32; 3]> = input.sweep_lidar.iter().copied().filter(|p| p.iter().all(|x| x.is_finite())).collect();
        if points.len() < input.sweep_lidar.len() {
            tracing::warn!(dropped = input.sweep_lidar.len() - points.len(), "non-finite LiDAR points dropped");
        }
        let projection = self.projector.project_with(&points, &proj_boxes, false)?;
        timings.project_ms = ms(t);

        // 4. World positions, front to back in each camera (lower foot point =
        // nearer on the ground): a person claims their LiDAR surface, and a
        // box overlapping a nearer one may not take that surface as its own.
        // The projection already kept only the inner box, so every depth
        // counts (placed at the box centre for the filter).
        let t = Instant::now();
        let mut order: Vec<usize> = (0..usable.len()).collect();
        order.sort_by(|&a, &b| {
            let (oa, ob) = (&observations[usable[a]], &observations[usable[b]]);
            oa.camera.cmp(&ob.camera).then(ob.box_px.y1.total_cmp(&oa.box_px.y1))
        });
        for (rank, &k) in order.iter().enumerate() {
            let i = usable[k];
            let (bbox, cam) = (observations[i].box_px, observations[i].camera);
            let claimed: Vec<f64> = order[..rank]
                .iter()
                .map(|&q| &observations[usable[q]])
                .filter(|o| o.camera == cam && overlap_of_smaller(&o.box_px, &bbox) >= self.cfg.occlusion_overlap)
                .filter_map(|o| o.position.as_ref().filter(|p| p.source == PositionSource::Lidar).and_then(|p| p.lidar_depth_m))
                .collect();
            let c = bbox.center();
            let d: Vec<BoxDepth> = projection.box_depths[k].iter().map(|&z| BoxDepth { u: c.x, v: c.y, depth_m: z as f64 }).collect();
            observations[i].position = locate_person_behind(&bbox, &d, &self.rig[cam].camera, &input.pose_world_from_robot, &self.cfg.position, &claimed);
        }
        timings.locate_ms = ms(t);

        // 5. Tracking.
        let t = Instant::now();
        let located: Vec<usize> = (0..observations.len()).filter(|&i| observations[i].position.is_some()).collect();
        let dets: Vec<Detection> = located
            .iter()
            .map(|&i| {
                let o = &observations[i];
                let p = o.position.as_ref();
                Detection {
                    camera: o.camera as u32,
                    box_px: Some(o.box_px),
                    position_world: p.map(|p| p.position_world),
                    position_covariance: p.map(|p| p.covariance_world),
                    embedding: o.embedding.clone(),
                }
            })
            .collect();
        let report = self.tracker.update(&dets, input.time_s);
        for (&i, id) in located.iter().zip(&report.assignment) {
            observations[i].track_id = *id;
        }
        timings.track_ms = ms(t);

        // 6. Graphs over the confirmed people seen this cycle.
        let t = Instant::now();
        let robot = Vec2::new(input.pose_world_from_robot.translation.x, input.pose_world_from_robot.translation.y);
        let mut people: Vec<Person> = Vec::new();
        for id in observations.iter().filter_map(|o| o.track_id) {
            if people.iter().any(|p| p.id == id) {
                continue;
            }
            let Some(track) = self.tracker.tracks().iter().find(|tr| tr.id == id && tr.is_confirmed()) else { continue };
            let Some(pos) = track.position_world() else { continue };
            if self.cfg.working_range_m <= 0.0 || (pos - robot).norm() <= self.cfg.working_range_m {
                people.push(Person { id, position_world: pos });
            }
        }
        let graph = SocialGraph::build(&people, &self.cfg.graph);
        let crowds = self.crowds.update(&graph, input.time_s).to_vec();
        timings.graphs_ms = ms(t);
        timings.total_ms = ms(start);
        Ok(CycleOutput { observations, graph, crowds, timings })
    }
}

/// The engine's view of a camera: intrinsics, distortion, and the LiDAR's
/// points into the camera's optical frame.
pub fn projection_camera(c: &PinholeCamera, robot_from_lidar: &Isometry3<f64>) -> ProjectionCamera {
    let camera_from_lidar = (c.pose_robot_from_camera.inverse() * robot_from_lidar).to_homogeneous();
    let [k1, k2, p1, p2, k3] = c.distortion;
    ProjectionCamera {
        width: c.width_px,
        height: c.height_px,
        fx: c.fx as f32,
        fy: c.fy as f32,
        cx: c.cx as f32,
        cy: c.cy as f32,
        k1: k1 as f32,
        k2: k2 as f32,
        k3: k3 as f32,
        p1: p1 as f32,
        p2: p2 as f32,
        camera_from_lidar: std::array::from_fn(|r| std::array::from_fn(|col| camera_from_lidar[(r, col)] as f32)),
        near: 0.3,
    }
}
