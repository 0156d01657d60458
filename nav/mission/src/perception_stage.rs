//! The perception cycle fed from the loop's observations: the latest frame
//! of every camera (pictures for the detector, or the boxes a camera gives
//! by itself, as the simulator's do) and each new LiDAR sweep; one cycle per
//! sweep, at the LiDAR's 10 Hz.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sheepdog_engine::Device;
use sheepdog_perception::perception::{CameraInput, CycleInput, CycleOutput, PerceptionConfig, PerceptionCycle, RigCamera};
use sheepdog_perception::person_position::PinholeCamera;
use sheepdog_robot_io::types::{CameraFrame, CameraInfo, LidarSweep, PersonBox, PixelFormat, Pose2};

use crate::MissionError;

/// A camera whose latest frame is older than this counts as missing, seconds.
pub const STALE_FRAME_S: f64 = 0.25;

/// Room for one sweep: the RS-16 gives about 30,000 returns a sweep.
const MAX_SWEEP_POINTS: usize = 60_000;

/// The latest frame of one camera, as the cycle takes it.
enum Latest {
    None,
    Picture { stamp: f64, image: image::RgbaImage },
    Boxes { stamp: f64, boxes: Vec<[f64; 4]> },
}

pub struct PerceptionStage {
    cycle: PerceptionCycle,
    latest: Vec<Latest>,
    /// The simulator's truth boxes of each camera's latest frame (empty
    /// from a real camera): for evaluations only.
    latest_truth: Vec<Vec<PersonBox>>,
    /// Per camera, the truth boxes of the picture the last cycle ran the
    /// detector on (`None`: that camera gave no picture to that cycle).
    pub last_picture_truth: Vec<Option<Vec<PersonBox>>>,
}

/// The robot-io rig as the perception cycle sees it.
pub fn rig_of(cameras: &[CameraInfo]) -> Vec<RigCamera> {
    cameras
        .iter()
        .map(|c| RigCamera {
            camera: PinholeCamera {
                width_px: c.intrinsics.width,
                height_px: c.intrinsics.height,
                fx: c.intrinsics.fx,
                fy: c.intrinsics.fy,
                cx: c.intrinsics.cx,
                cy: c.intrinsics.cy,
                distortion: [0.0; 5],
                pose_robot_from_camera: c.camera_from_robot.inverse(),
            },
        })
        .collect()
}

/// A planar pose as an isometry on the ground.
pub fn isometry_of(p: Pose2) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p.x, p.y, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, p.yaw))
}

impl PerceptionStage {
    /// A stage over `cameras`; `detector` for cameras that deliver pictures.
    pub fn new(
        device: &Device,
        cameras: &[CameraInfo],
        robot_from_lidar: Isometry3<f64>,
        detector: Option<sheepdog_engine::Detector>,
        embedder: Option<sheepdog_engine::Embedder>,
        config: PerceptionConfig,
    ) -> Result<Self, MissionError> {
        let cycle = PerceptionCycle::new(device, rig_of(cameras), robot_from_lidar, detector, embedder, config, MAX_SWEEP_POINTS)?;
        Ok(Self { cycle, latest: cameras.iter().map(|_| Latest::None).collect(), latest_truth: vec![Vec::new(); cameras.len()], last_picture_truth: vec![None; cameras.len()] })
    }

    pub fn cycle(&self) -> &PerceptionCycle {
        &self.cycle
    }

    /// Keeps a camera's newest frame.
    pub fn take_frame(&mut self, frame: &CameraFrame) {
        let Some(slot) = self.latest.get_mut(frame.camera.id as usize) else {
            tracing::warn!(camera = frame.camera.id, "frame from a camera outside the rig: dropped");
            return;
        };
        let (w, h) = (frame.camera.intrinsics.width, frame.camera.intrinsics.height);
        *slot = if frame.pixels.is_empty() {
            Latest::Boxes { stamp: frame.stamp, boxes: frame.truth_boxes.iter().map(|b| b.bbox_px).collect() }
        } else {
            match (frame.format, image::RgbImage::from_raw(w, h, frame.pixels.clone())) {
                (PixelFormat::Rgb8, Some(rgb)) => Latest::Picture { stamp: frame.stamp, image: image::DynamicImage::ImageRgb8(rgb).to_rgba8() },
                _ => {
                    tracing::warn!(camera = %frame.camera.name, "frame of {} bytes does not fit {w}x{h} RGB: dropped", frame.pixels.len());
                    return;
                }
            }
        };
        self.latest_truth[frame.camera.id as usize] = frame.truth_boxes.clone();
    }

    /// One cycle on a sweep with the cameras' latest frames.
    pub fn run(&mut self, sweep: &LidarSweep, now: f64, pose: Pose2) -> Result<CycleOutput, MissionError> {
        let fresh = |stamp: f64| now - stamp <= STALE_FRAME_S;
        let mut picture_truth = vec![None; self.latest.len()];
        let cameras: Vec<CameraInput<'_>> = self
            .latest
            .iter()
            .zip(&self.latest_truth)
            .zip(&mut picture_truth)
            .map(|((l, truth), picture_truth)| match l {
                Latest::Picture { stamp, image } if fresh(*stamp) => {
                    *picture_truth = Some(truth.clone());
                    CameraInput::Image(image)
                }
                Latest::Boxes { stamp, boxes } if fresh(*stamp) => CameraInput::Boxes(boxes),
                _ => CameraInput::Missing,
            })
            .collect();
        let points: Vec<[f32; 3]> = sweep.points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let out = self.cycle.run(&CycleInput { time_s: now, cameras, sweep_lidar: &points, pose_world_from_robot: isometry_of(pose) })?;
        self.last_picture_truth = picture_truth;
        Ok(out)
    }
}
