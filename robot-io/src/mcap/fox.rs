//! Foxglove's protobuf messages built from the robot's values: point
//! clouds, frame transforms, camera images, calibrations and annotations,
//! the social scene (people, edges, crowds) and log lines. Every message
//! goes with its schema (a `FileDescriptorSet`), so Foxglove and any
//! protobuf reader decode a recording without the `.proto` files.

use ::foxglove::messages as fm;
use nalgebra::Isometry3;

/// Foxglove's message types and their decoder, for readers of a recording.
pub use ::foxglove::messages;
pub use ::foxglove::Decode;

use super::social::{DistanceLevel, SocialFrame};
use crate::types::{CameraFrame, CameraInfo, LidarSweep, PersonBox, Pose2};

/// Frame names of a recording: `world` -> `robot` -> `lidar`, `camera_<name>`.
pub const FRAME_WORLD: &str = "world";
pub const FRAME_ROBOT: &str = "robot";
pub const FRAME_LIDAR: &str = "lidar";

/// The frame of a camera's optical axes (x right, y down, z forward).
pub fn camera_frame_id(camera: &str) -> String {
    format!("camera_{camera}")
}

pub fn timestamp(t: f64) -> fm::Timestamp {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    fm::Timestamp::new(
        (ns / 1_000_000_000).min(u32::MAX as u64) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

fn v3(x: f64, y: f64, z: f64) -> fm::Vector3 {
    fm::Vector3 { x, y, z }
}

fn yaw_quat(yaw: f64) -> fm::Quaternion {
    let (s, c) = (yaw / 2.0).sin_cos();
    fm::Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

fn pose_at(x: f64, y: f64, z: f64, q: fm::Quaternion) -> fm::Pose {
    fm::Pose {
        position: Some(v3(x, y, z)),
        orientation: Some(q),
    }
}

fn identity_pose() -> fm::Pose {
    pose_at(0.0, 0.0, 0.0, yaw_quat(0.0))
}

fn rgba(c: [f64; 4]) -> fm::Color {
    fm::Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    }
}

/// A planar pose as a Foxglove pose at height `z`.
pub fn pose2(p: &Pose2, z: f64) -> fm::Pose {
    pose_at(p.x, p.y, z, yaw_quat(p.yaw))
}

fn transform(t: f64, parent: &str, child: &str, iso: &Isometry3<f64>) -> fm::FrameTransform {
    let (tr, q) = (iso.translation.vector, iso.rotation.quaternion());
    fm::FrameTransform {
        timestamp: Some(timestamp(t)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(v3(tr.x, tr.y, tr.z)),
        rotation: Some(fm::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// world -> robot from the pose estimate.
pub fn world_to_robot(t: f64, pose_world_from_robot: &Pose2) -> fm::FrameTransforms {
    fm::FrameTransforms {
        transforms: vec![transform(
            t,
            FRAME_WORLD,
            FRAME_ROBOT,
            &pose_world_from_robot.to_isometry(0.0),
        )],
    }
}

/// The rig's fixed frames: robot -> lidar and robot -> every camera.
pub fn rig_transforms(
    t: f64,
    robot_from_lidar: &Isometry3<f64>,
    cameras: &[CameraInfo],
) -> fm::FrameTransforms {
    let mut transforms = vec![transform(t, FRAME_ROBOT, FRAME_LIDAR, robot_from_lidar)];
    for c in cameras {
        transforms.push(transform(
            t,
            FRAME_ROBOT,
            &camera_frame_id(&c.name),
            &c.camera_from_robot.inverse(),
        ));
    }
    fm::FrameTransforms { transforms }
}

/// Bytes per point of a recorded cloud: x, y, z (f32), intensity, ring (u8).
pub const POINT_STRIDE: u32 = 14;

/// How a sweep is thinned for the recording and the live view. A full
/// RS-16 sweep (about 23 000 returns) is some 130 MB per minute even
/// compressed; one return per voxel, with coordinates rounded to a
/// relative precision the eye cannot tell apart, keeps the picture at a
/// fraction of that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudOptions {
    /// Keep the first return (in firing order) of every voxel this size,
    /// metres, in the lidar frame; 0 keeps every return.
    pub voxel_m: f64,
    /// Mantissa bits kept of each coordinate (23: exact f32). 9 bits is a
    /// relative step of 1/512: at most 1.6 cm below 16 m, 3 cm to 32 m, 6 cm
    /// beyond (the RS-16's own range accuracy is 2 cm).
    pub mantissa_bits: u32,
}

impl Default for CloudOptions {
    fn default() -> Self {
        Self {
            voxel_m: 0.5,
            mantissa_bits: 9,
        }
    }
}

impl CloudOptions {
    /// Every return, exact.
    pub fn full() -> Self {
        Self {
            voxel_m: 0.0,
            mantissa_bits: 23,
        }
    }
}

/// `v` rounded to `bits` mantissa bits (to nearest; the low bits zero, which
/// the chunk compression then stores almost for free).
pub fn round_mantissa(v: f32, bits: u32) -> f32 {
    if bits >= 23 || !v.is_finite() {
        return v;
    }
    let drop = 23 - bits;
    let b = v.to_bits();
    let rounded = b.wrapping_add(1 << (drop - 1)) & !((1u32 << drop) - 1);
    f32::from_bits(rounded)
}

/// A sweep as a packed point cloud in the lidar frame, thinned by `opts`.
pub fn point_cloud(t: f64, sweep: &LidarSweep, opts: &CloudOptions) -> fm::PointCloud {
    let mut data = Vec::with_capacity(sweep.points.len() * POINT_STRIDE as usize);
    let mut seen = std::collections::HashSet::new();
    for p in &sweep.points {
        if opts.voxel_m > 0.0 {
            let k = |v: f32| (v as f64 / opts.voxel_m).floor() as i64;
            if !seen.insert((k(p.x), k(p.y), k(p.z))) {
                continue;
            }
        }
        for v in [p.x, p.y, p.z] {
            data.extend_from_slice(&round_mantissa(v, opts.mantissa_bits).to_le_bytes());
        }
        data.push(p.intensity);
        data.push(p.ring);
    }
    let field = |name: &str, offset: u32, ty: fm::packed_element_field::NumericType| {
        fm::PackedElementField {
            name: name.into(),
            offset,
            r#type: ty as i32,
        }
    };
    use fm::packed_element_field::NumericType::{Float32, Uint8};
    fm::PointCloud {
        timestamp: Some(timestamp(t)),
        frame_id: FRAME_LIDAR.into(),
        pose: Some(identity_pose()),
        point_stride: POINT_STRIDE,
        fields: vec![
            field("x", 0, Float32),
            field("y", 4, Float32),
            field("z", 8, Float32),
            field("intensity", 12, Uint8),
            field("ring", 13, Uint8),
        ],
        data: data.into(),
    }
}

/// A camera frame as JPEG. A simulated box camera has no pixels: its frame
/// is a plain grey image of the camera's size (the same bytes every time,
/// which the chunk compression stores almost for free), so the boxes have
/// an image to be drawn on.
pub fn compressed_image(
    t: f64,
    frame: &CameraFrame,
    grey: &mut GreyFrames,
) -> Option<fm::CompressedImage> {
    let (w, h) = (
        frame.camera.intrinsics.width,
        frame.camera.intrinsics.height,
    );
    let data = if frame.pixels.is_empty() {
        grey.get(w, h)?
    } else {
        let img = image::RgbImage::from_raw(w, h, frame.pixels.clone())?;
        let mut out = std::io::Cursor::new(Vec::new());
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
            .encode_image(&img)
            .ok()?;
        out.into_inner()
    };
    Some(fm::CompressedImage {
        timestamp: Some(timestamp(t)),
        frame_id: camera_frame_id(&frame.camera.name),
        data: data.into(),
        format: "jpeg".into(),
    })
}

/// Grey JPEG frames by size, encoded once.
#[derive(Default)]
pub struct GreyFrames(std::collections::BTreeMap<(u32, u32), Vec<u8>>);

impl GreyFrames {
    fn get(&mut self, w: u32, h: u32) -> Option<Vec<u8>> {
        if let Some(b) = self.0.get(&(w, h)) {
            return Some(b.clone());
        }
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return None;
        }
        let img = image::RgbImage::from_pixel(w, h, image::Rgb([96, 96, 96]));
        let mut out = std::io::Cursor::new(Vec::new());
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 50)
            .encode_image(&img)
            .ok()?;
        self.0.insert((w, h), out.into_inner());
        self.0.get(&(w, h)).cloned()
    }
}

/// The pinhole calibration of a camera (no distortion).
pub fn calibration(t: f64, c: &CameraInfo) -> fm::CameraCalibration {
    let i = &c.intrinsics;
    fm::CameraCalibration {
        timestamp: Some(timestamp(t)),
        frame_id: camera_frame_id(&c.name),
        width: i.width,
        height: i.height,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: vec![i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// One labelled box of an image.
pub struct LabelledBox {
    pub box_xyxy: [f64; 4],
    pub label: String,
    pub rgba: [f64; 4],
}

/// Boxes as line loops with their labels above them.
pub fn image_annotations(t: f64, boxes: &[LabelledBox]) -> fm::ImageAnnotations {
    let ts = Some(timestamp(t));
    let points = boxes
        .iter()
        .map(|b| {
            let [x0, y0, x1, y1] = b.box_xyxy;
            fm::PointsAnnotation {
                timestamp: ts,
                r#type: fm::points_annotation::Type::LineLoop as i32,
                points: vec![
                    fm::Point2 { x: x0, y: y0 },
                    fm::Point2 { x: x1, y: y0 },
                    fm::Point2 { x: x1, y: y1 },
                    fm::Point2 { x: x0, y: y1 },
                ],
                outline_color: Some(rgba(b.rgba)),
                thickness: 2.0,
                ..Default::default()
            }
        })
        .collect();
    let texts = boxes
        .iter()
        .map(|b| fm::TextAnnotation {
            timestamp: ts,
            position: Some(fm::Point2 {
                x: b.box_xyxy[0],
                y: (b.box_xyxy[1] - 4.0).max(12.0),
            }),
            text: b.label.clone(),
            font_size: 14.0,
            text_color: Some(rgba([1.0, 1.0, 1.0, 1.0])),
            background_color: Some(rgba([
                b.rgba[0] * 0.6,
                b.rgba[1] * 0.6,
                b.rgba[2] * 0.6,
                0.85,
            ])),
            ..Default::default()
        })
        .collect();
    fm::ImageAnnotations {
        timestamp: ts,
        points,
        texts,
        ..Default::default()
    }
}

/// The simulator's true boxes of a frame (what the box camera gives).
pub fn truth_boxes(boxes: &[PersonBox]) -> Vec<LabelledBox> {
    boxes
        .iter()
        .map(|b| LabelledBox {
            box_xyxy: b.bbox_px,
            label: format!("person {}", b.person_id),
            rgba: [0.3, 0.6, 1.0, 1.0],
        })
        .collect()
}

/// Height of the people's cylinders and of their labels, metres.
const PERSON_HEIGHT_M: f64 = 1.7;

fn text(x: f64, y: f64, z: f64, s: String, size: f64, c: [f64; 4]) -> fm::TextPrimitive {
    fm::TextPrimitive {
        pose: Some(pose_at(x, y, z, yaw_quat(0.0))),
        billboard: true,
        font_size: size,
        scale_invariant: true,
        color: Some(rgba(c)),
        text: s,
    }
}

fn entity(t: f64, id: String, lifetime_s: f64) -> fm::SceneEntity {
    let ns = (lifetime_s * 1e9) as i64;
    fm::SceneEntity {
        timestamp: Some(timestamp(t)),
        frame_id: FRAME_WORLD.into(),
        id,
        lifetime: Some(fm::Duration::new(
            (ns / 1_000_000_000) as i32,
            (ns % 1_000_000_000) as u32,
        )),
        ..Default::default()
    }
}

/// The social scene of a cycle: a cylinder per person with its id and a
/// velocity arrow, each edge coloured by its level with its distance, each
/// crowd's hull with its size. Every entity lives `lifetime_s` (a little
/// more than a cycle) and the update first clears the previous cycle's, so
/// people who left vanish.
pub fn scene_update(f: &SocialFrame, lifetime_s: f64) -> fm::SceneUpdate {
    let t = f.t_s;
    let mut entities = Vec::new();
    for p in &f.people {
        let [x, y] = p.world_xy;
        let colour = if p.confirmed {
            [0.2, 0.5, 1.0, 0.8]
        } else {
            [0.6, 0.6, 0.6, 0.5]
        };
        let mut e = entity(t, format!("person/{}", p.id), lifetime_s);
        e.cylinders.push(fm::CylinderPrimitive {
            pose: Some(pose_at(x, y, PERSON_HEIGHT_M / 2.0, yaw_quat(0.0))),
            size: Some(v3(0.5, 0.5, PERSON_HEIGHT_M)),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: Some(rgba(colour)),
        });
        let [vx, vy] = p.velocity_xy;
        let speed = vx.hypot(vy);
        if speed > 0.05 {
            e.arrows.push(fm::ArrowPrimitive {
                pose: Some(pose_at(x, y, 1.0, yaw_quat(vy.atan2(vx)))),
                shaft_length: speed,
                shaft_diameter: 0.06,
                head_length: 0.2,
                head_diameter: 0.15,
                color: Some(rgba([1.0, 1.0, 1.0, 0.9])),
            });
        }
        let label = if speed > 0.05 {
            format!("{} ({speed:.1} m/s)", p.id)
        } else {
            format!("{}", p.id)
        };
        e.texts.push(text(
            x,
            y,
            PERSON_HEIGHT_M + 0.3,
            label,
            14.0,
            [1.0, 1.0, 1.0, 1.0],
        ));
        entities.push(e);
    }
    for edge in &f.edges {
        let (Some(a), Some(b)) = (f.person(edge.a), f.person(edge.b)) else {
            continue;
        };
        let c = edge.level.rgba();
        let mut e = entity(t, format!("edge/{}-{}", edge.a, edge.b), lifetime_s);
        let z = 0.05;
        e.lines.push(fm::LinePrimitive {
            r#type: fm::line_primitive::Type::LineStrip as i32,
            pose: Some(identity_pose()),
            thickness: if edge.level == DistanceLevel::Safe {
                0.03
            } else {
                0.08
            },
            points: vec![
                fm::Point3 {
                    x: a.world_xy[0],
                    y: a.world_xy[1],
                    z,
                },
                fm::Point3 {
                    x: b.world_xy[0],
                    y: b.world_xy[1],
                    z,
                },
            ],
            color: Some(rgba(c)),
            ..Default::default()
        });
        if edge.level != DistanceLevel::Safe {
            let (mx, my) = (
                (a.world_xy[0] + b.world_xy[0]) / 2.0,
                (a.world_xy[1] + b.world_xy[1]) / 2.0,
            );
            e.texts.push(text(
                mx,
                my,
                0.3,
                format!("{:.1} m", edge.distance_m),
                12.0,
                c,
            ));
        }
        entities.push(e);
    }
    for crowd in &f.crowds {
        let mut e = entity(t, format!("crowd/{}", crowd.id), lifetime_s);
        let z = 0.02;
        let ring: Vec<fm::Point3> = crowd
            .hull_xy
            .iter()
            .map(|h| fm::Point3 {
                x: h[0],
                y: h[1],
                z,
            })
            .collect();
        if !ring.is_empty() {
            e.lines.push(fm::LinePrimitive {
                r#type: fm::line_primitive::Type::LineLoop as i32,
                pose: Some(identity_pose()),
                thickness: 0.1,
                points: ring,
                color: Some(rgba([1.0, 0.2, 0.8, 1.0])),
                ..Default::default()
            });
        }
        let [cx, cy] = crowd.centroid_xy;
        e.texts.push(text(
            cx,
            cy,
            2.4,
            format!("crowd {}: {} people", crowd.id, crowd.size),
            16.0,
            [1.0, 0.4, 0.9, 1.0],
        ));
        entities.push(e);
    }
    let deletions = vec![fm::SceneEntityDeletion {
        timestamp: Some(timestamp(t)),
        r#type: fm::scene_entity_deletion::Type::All as i32,
        id: String::new(),
    }];
    fm::SceneUpdate {
        deletions,
        entities,
    }
}

/// The perception's boxes of one camera, coloured by the worst distance
/// level of the person's edges, labelled with id and score.
pub fn perception_boxes(f: &SocialFrame, camera: &str) -> Vec<LabelledBox> {
    let worst = |id: u64| {
        f.edges
            .iter()
            .filter(|e| e.a == id || e.b == id)
            .map(|e| e.level)
            .max_by_key(|l| match l {
                DistanceLevel::Safe => 0,
                DistanceLevel::Warning => 1,
                DistanceLevel::Danger => 2,
            })
    };
    f.people
        .iter()
        .filter(|p| p.camera.as_deref() == Some(camera))
        .filter_map(|p| {
            let b = p.box_xyxy?;
            let colour = match worst(p.id) {
                Some(l) => l.rgba(),
                None if p.confirmed => [0.2, 0.5, 1.0, 1.0],
                None => [0.7, 0.7, 0.7, 1.0],
            };
            let label = match p.score {
                Some(s) => format!("{} {:.2}", p.id, s),
                None => p.id.to_string(),
            };
            Some(LabelledBox {
                box_xyxy: b,
                label,
                rgba: [colour[0], colour[1], colour[2], 1.0],
            })
        })
        .collect()
}

/// A log line (`level`: Foxglove's, 2 = info).
pub fn log(t: f64, level: fm::log::Level, name: &str, message: &str) -> fm::Log {
    fm::Log {
        timestamp: Some(timestamp(t)),
        level: level as i32,
        message: message.into(),
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

/// An occupancy grid (0 free .. 100 occupied, 255 unknown; row 0 at the
/// origin's y) as a `foxglove.Grid` of one u8 field `occupancy`.
pub fn grid(t: f64, origin: &Pose2, cell_m: f64, columns: u32, cells: &[u8]) -> fm::Grid {
    fm::Grid {
        timestamp: Some(timestamp(t)),
        frame_id: FRAME_WORLD.into(),
        pose: Some(pose2(origin, 0.0)),
        column_count: columns,
        cell_size: Some(fm::Vector2 {
            x: cell_m,
            y: cell_m,
        }),
        row_stride: columns,
        cell_stride: 1,
        fields: vec![fm::PackedElementField {
            name: "occupancy".into(),
            offset: 0,
            r#type: fm::packed_element_field::NumericType::Uint8 as i32,
        }],
        data: cells.to_vec().into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::LidarPoint;

    #[test]
    fn mantissa_rounding_is_within_half_a_step_and_exact_at_23_bits() {
        for v in [0.1f32, 1.0, 2.345_67, -12.3456, 47.99, 1e-3] {
            let r = round_mantissa(v, 10);
            assert!(((r - v) / v).abs() <= 1.0 / 2048.0 + 1e-7, "{v} -> {r}");
            assert_eq!(r.to_bits() & 0x1fff, 0);
            assert_eq!(round_mantissa(v, 23), v);
        }
    }

    #[test]
    fn the_voxel_filter_keeps_the_first_return_of_each_voxel() {
        let p = |x: f32, ring: u8| LidarPoint {
            x,
            y: 0.05,
            z: 0.05,
            intensity: 7,
            ring,
            azimuth: 0.0,
            time: 0.0,
        };
        let sweep = LidarSweep {
            stamp: 0.0,
            points: vec![p(0.05, 0), p(0.1, 1), p(0.5, 2), p(0.3, 3), p(0.45, 4)],
        };
        let full = point_cloud(0.0, &sweep, &CloudOptions::full());
        assert_eq!(full.data.len(), 5 * POINT_STRIDE as usize);
        let thin = point_cloud(
            0.0,
            &sweep,
            &CloudOptions {
                voxel_m: 0.4,
                mantissa_bits: 23,
            },
        );
        // voxels [0, 0.4) and [0.4, 0.8): the first of each, in order
        let rings: Vec<u8> = thin
            .data
            .chunks(POINT_STRIDE as usize)
            .map(|c| c[13])
            .collect();
        assert_eq!(rings, vec![0, 2]);
        assert_eq!(
            f32::from_le_bytes(thin.data[14..18].try_into().unwrap()),
            0.5
        );
    }
}

/// The planar pose of a recorded `foxglove.PoseInFrame` (the `/robot/pose`
/// channel); None when the payload does not decode or lacks a pose.
pub fn decode_pose2(data: &[u8]) -> Option<Pose2> {
    let msg = <fm::PoseInFrame as Decode>::decode(data).ok()?;
    let pose = msg.pose?;
    let (p, q) = (pose.position?, pose.orientation?);
    let yaw = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    Some(Pose2 { x: p.x, y: p.y, yaw })
}
