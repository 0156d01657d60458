//! The ROS 2 messages the robot publishes and the one it takes in, as plain
//! structs with their CDR encoding and decoding, field for field in the
//! order of their `.msg` definitions (Jazzy: `sensor_msgs`, `std_msgs`,
//! `geometry_msgs`, `tf2_msgs`, `vision_msgs` 4.x), and the conversions from
//! the robot's own types.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::mcap::fox;
use crate::mcap::SocialFrame;
use crate::types::{CameraFrame, CameraInfo, LidarSweep, Pose2, RobotMode, VelocityCommand};

/// A ROS 2 message type: its name and its CDR form.
pub trait RosMessage: Sized {
    /// `package/msg/Name`, as `ros2 topic` prints it.
    const TYPE_NAME: &'static str;
    fn write(&self, w: &mut CdrWriter);
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The serialized message (encapsulation header included).
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }

    /// Parses a whole message; bytes left over are an error (a message of
    /// another type that happens to start alike).
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let m = Self::read(&mut r)?;
        // CDR pads a message to a multiple of 4 at most; more is another type
        if r.remaining() >= 4 {
            return Err(CdrError::BadValue { what: Self::TYPE_NAME, detail: format!("{} bytes left after the message", r.remaining()) });
        }
        Ok(m)
    }
}

/// The DDS type name rmw_zenoh puts in key expressions:
/// `sensor_msgs/msg/PointCloud2` -> `sensor_msgs::msg::dds_::PointCloud2_`.
pub fn dds_type_name(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((ns, name)) => format!("{}::dds_::{name}_", ns.replace('/', "::")),
        None => type_name.to_string(),
    }
}

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Seconds on the robot's clock (negative and non-finite clamp to 0).
    pub fn from_secs(t: f64) -> Self {
        let ns = if t.is_finite() { (t.max(0.0) * 1e9).round() as u64 } else { 0 };
        Self { sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }
    pub fn as_secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { sec: r.i32("stamp.sec")?, nanosec: r.u32("stamp.nanosec")? })
    }
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(t: f64, frame_id: &str) -> Self {
        Self { stamp: Time::from_secs(t), frame_id: frame_id.to_string() }
    }
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { stamp: Time::read(r)?, frame_id: r.string("header.frame_id")? })
    }
}

/// sensor_msgs/msg/PointField datatypes.
pub mod point_field {
    pub const UINT8: u8 = 2;
    pub const UINT16: u8 = 4;
    pub const FLOAT32: u8 = 7;
}

/// sensor_msgs/msg/PointField.
#[derive(Debug, Clone, PartialEq)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

/// sensor_msgs/msg/PointCloud2.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: Vec<u8>,
    pub is_dense: bool,
}

impl RosMessage for PointCloud2 {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/PointCloud2";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let (height, width) = (r.u32("height")?, r.u32("width")?);
        // a field is at least a 5-byte string, an offset, a type and a count
        let n = r.seq_len("fields", 13)?;
        let mut fields = Vec::with_capacity(n);
        for _ in 0..n {
            fields.push(PointField { name: r.string("field.name")?, offset: r.u32("field.offset")?, datatype: r.u8("field.datatype")?, count: r.u32("field.count")? });
        }
        Ok(Self { header, height, width, fields, is_bigendian: r.bool("is_bigendian")?, point_step: r.u32("point_step")?, row_step: r.u32("row_step")?, data: r.bytes("data")?, is_dense: r.bool("is_dense")? })
    }
}

/// Bytes per point of the published cloud: x, y, z, intensity (f32), ring (u16), packed.
pub const CLOUD_POINT_STEP: u32 = 18;

/// Every return of a sweep, in firing order, in the `lidar` frame: fields
/// x y z intensity (float32, as the RoboSense and Velodyne ROS drivers
/// publish them) and ring (uint16, 0 = lowest beam), packed.
pub fn point_cloud2(t: f64, sweep: &LidarSweep) -> PointCloud2 {
    let mut data = Vec::with_capacity(sweep.points.len() * CLOUD_POINT_STEP as usize);
    for p in &sweep.points {
        for v in [p.x, p.y, p.z, p.intensity as f32] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&(p.ring as u16).to_le_bytes());
    }
    let field = |name: &str, offset, datatype| PointField { name: name.into(), offset, datatype, count: 1 };
    let n = sweep.points.len() as u32;
    PointCloud2 {
        header: Header::new(t, fox::FRAME_LIDAR),
        height: 1,
        width: n,
        fields: vec![
            field("x", 0, point_field::FLOAT32),
            field("y", 4, point_field::FLOAT32),
            field("z", 8, point_field::FLOAT32),
            field("intensity", 12, point_field::FLOAT32),
            field("ring", 16, point_field::UINT16),
        ],
        is_bigendian: false,
        point_step: CLOUD_POINT_STEP,
        row_step: n * CLOUD_POINT_STEP,
        data,
        is_dense: true,
    }
}

/// sensor_msgs/msg/CompressedImage.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/CompressedImage";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { header: Header::read(r)?, format: r.string("format")?, data: r.bytes("data")? })
    }
}

/// A camera frame as JPEG in its optical frame (`camera_<name>`); a
/// simulated box camera, which has no pixels, gives a grey frame of its
/// size, the same the recording holds.
pub fn compressed_image(t: f64, frame: &CameraFrame, grey: &mut fox::GreyFrames) -> Option<CompressedImage> {
    let img = fox::compressed_image(t, frame, grey)?;
    Some(CompressedImage { header: Header::new(t, &fox::camera_frame_id(&frame.camera.name)), format: img.format, data: img.data.to_vec() })
}

/// geometry_msgs/msg/Vector3 (also Point's layout).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
    fn read(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        Ok(Self { x: r.f64(what)?, y: r.f64(what)?, z: r.f64(what)? })
    }
}

/// geometry_msgs/msg/Quaternion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    fn write(&self, w: &mut CdrWriter) {
        for v in [self.x, self.y, self.z, self.w] {
            w.f64(v);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { x: r.f64("quaternion.x")?, y: r.f64("quaternion.y")?, z: r.f64("quaternion.z")?, w: r.f64("quaternion.w")? })
    }
}

/// geometry_msgs/msg/TransformStamped (translation, rotation).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl TransformStamped {
    /// `parent` -> `child`: the pose of `child` in `parent`, as tf2 wants it.
    pub fn new(t: f64, parent: &str, child: &str, parent_from_child: &nalgebra::Isometry3<f64>) -> Self {
        let (tr, q) = (parent_from_child.translation.vector, parent_from_child.rotation.quaternion());
        Self {
            header: Header::new(t, parent),
            child_frame_id: child.to_string(),
            translation: Vector3 { x: tr.x, y: tr.y, z: tr.z },
            rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
        }
    }
}

/// tf2_msgs/msg/TFMessage.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";
    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.header.write(w);
            w.string(&t.child_frame_id);
            t.translation.write(w);
            t.rotation.write(w);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        // header (8 + 5), child (5), then 7 doubles
        let n = r.seq_len("transforms", 74)?;
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            transforms.push(TransformStamped { header: Header::read(r)?, child_frame_id: r.string("child_frame_id")?, translation: Vector3::read(r, "translation")?, rotation: Quaternion::read(r)? });
        }
        Ok(Self { transforms })
    }
}

/// world -> robot from the loop's pose estimate (for `/tf`).
pub fn tf_world_robot(t: f64, pose_world_from_robot: &Pose2) -> TfMessage {
    TfMessage { transforms: vec![TransformStamped::new(t, fox::FRAME_WORLD, fox::FRAME_ROBOT, &pose_world_from_robot.to_isometry(0.0))] }
}

/// robot -> lidar and robot -> every camera's optical frame (for `/tf_static`).
pub fn tf_rig(t: f64, robot_from_lidar: &nalgebra::Isometry3<f64>, cameras: &[CameraInfo]) -> TfMessage {
    let mut transforms = vec![TransformStamped::new(t, fox::FRAME_ROBOT, fox::FRAME_LIDAR, robot_from_lidar)];
    for c in cameras {
        transforms.push(TransformStamped::new(t, fox::FRAME_ROBOT, &fox::camera_frame_id(&c.name), &c.camera_from_robot.inverse()));
    }
    TfMessage { transforms }
}

/// geometry_msgs/msg/Twist: the teleoperation command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl RosMessage for Twist {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Twist";
    fn write(&self, w: &mut CdrWriter) {
        self.linear.write(w);
        self.angular.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { linear: Vector3::read(r, "linear")?, angular: Vector3::read(r, "angular")? })
    }
}

impl Twist {
    /// As a walking command in the body frame (x forward, y left, yaw
    /// CCW): linear.x, linear.y, angular.z; the other axes a quadruped
    /// cannot follow are ignored. `None` for a non-finite value: such a
    /// command is dropped, never clamped into motion.
    pub fn to_command(&self, now: f64) -> Option<VelocityCommand> {
        let (f, s, y) = (self.linear.x, self.linear.y, self.angular.z);
        if !(f.is_finite() && s.is_finite() && y.is_finite()) {
            return None;
        }
        Some(VelocityCommand { stamp: now, forward: f, side: s, yaw_rate: y, mode: RobotMode::Walk, body_height: 0.0 })
    }
}

/// vision_msgs/msg/ObjectHypothesis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObjectHypothesis {
    pub class_id: String,
    pub score: f64,
}

/// vision_msgs/msg/ObjectHypothesisWithPose (the pose: geometry_msgs/PoseWithCovariance).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectHypothesisWithPose {
    pub hypothesis: ObjectHypothesis,
    pub position: Vector3,
    pub orientation: Quaternion,
    pub covariance: [f64; 36],
}

/// vision_msgs/msg/BoundingBox2D (center: vision_msgs/Pose2D).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundingBox2D {
    pub center_x: f64,
    pub center_y: f64,
    pub theta: f64,
    pub size_x: f64,
    pub size_y: f64,
}

/// vision_msgs/msg/Detection2D.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection2D {
    pub header: Header,
    pub results: Vec<ObjectHypothesisWithPose>,
    pub bbox: BoundingBox2D,
    pub id: String,
}

/// vision_msgs/msg/Detection2DArray.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection2DArray {
    pub header: Header,
    pub detections: Vec<Detection2D>,
}

impl RosMessage for Detection2DArray {
    const TYPE_NAME: &'static str = "vision_msgs/msg/Detection2DArray";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.seq_len(self.detections.len());
        for d in &self.detections {
            d.header.write(w);
            w.seq_len(d.results.len());
            for h in &d.results {
                w.string(&h.hypothesis.class_id);
                w.f64(h.hypothesis.score);
                h.position.write(w);
                h.orientation.write(w);
                for c in h.covariance {
                    w.f64(c);
                }
            }
            for v in [d.bbox.center_x, d.bbox.center_y, d.bbox.theta, d.bbox.size_x, d.bbox.size_y] {
                w.f64(v);
            }
            w.string(&d.id);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        // header (13), results count (4), bbox (40), id (5)
        let n = r.seq_len("detections", 62)?;
        let mut detections = Vec::with_capacity(n);
        for _ in 0..n {
            let header = Header::read(r)?;
            // class id (5), score, pose (56), covariance (288)
            let k = r.seq_len("results", 357)?;
            let mut results = Vec::with_capacity(k);
            for _ in 0..k {
                let hypothesis = ObjectHypothesis { class_id: r.string("class_id")?, score: r.f64("score")? };
                let position = Vector3::read(r, "pose.position")?;
                let orientation = Quaternion::read(r)?;
                let mut covariance = [0.0; 36];
                for c in covariance.iter_mut() {
                    *c = r.f64("covariance")?;
                }
                results.push(ObjectHypothesisWithPose { hypothesis, position, orientation, covariance });
            }
            let bbox = BoundingBox2D { center_x: r.f64("bbox.center.x")?, center_y: r.f64("bbox.center.y")?, theta: r.f64("bbox.center.theta")?, size_x: r.f64("bbox.size_x")?, size_y: r.f64("bbox.size_y")? };
            detections.push(Detection2D { header, results, bbox, id: r.string("id")? });
        }
        Ok(Self { header, detections })
    }
}

/// The class id the detector's boxes carry (COCO's person).
pub const PERSON_CLASS: &str = "person";

/// The perception's boxes of one camera this cycle: the box (pixels,
/// centre and size), the class `person` with the detector's score, the
/// track id as `id`, in the camera's optical frame. The hypothesis' pose
/// is left at the identity with a zero covariance: the world position is
/// not a pose in the image.
pub fn detections(frame: &SocialFrame, camera: &str) -> Detection2DArray {
    let header = Header::new(frame.t_s, &fox::camera_frame_id(camera));
    let detections = frame
        .people
        .iter()
        .filter(|p| p.camera.as_deref() == Some(camera))
        .filter_map(|p| {
            let b = p.box_xyxy?;
            Some(Detection2D {
                header: header.clone(),
                results: vec![ObjectHypothesisWithPose { hypothesis: ObjectHypothesis { class_id: PERSON_CLASS.into(), score: p.score.unwrap_or(1.0) }, position: Vector3::default(), orientation: Quaternion::default(), covariance: [0.0; 36] }],
                bbox: BoundingBox2D { center_x: (b[0] + b[2]) / 2.0, center_y: (b[1] + b[3]) / 2.0, theta: 0.0, size_x: b[2] - b[0], size_y: b[3] - b[1] },
                id: p.id.to_string(),
            })
        })
        .collect();
    Detection2DArray { header, detections }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_twist_is_six_doubles_after_the_header() {
        let t = Twist { linear: Vector3 { x: 0.5, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: -0.25 } };
        let b = t.to_cdr();
        let mut want = vec![0, 1, 0, 0];
        for v in [0.5f64, 0.0, 0.0, 0.0, 0.0, -0.25] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(b, want);
        assert_eq!(Twist::from_cdr(&b).unwrap(), t);
        let c = t.to_command(3.0).unwrap();
        assert_eq!((c.forward, c.side, c.yaw_rate, c.mode), (0.5, 0.0, -0.25, RobotMode::Walk));
        let nan = Twist { linear: Vector3 { x: f64::NAN, y: 0.0, z: 0.0 }, ..t };
        assert_eq!(nan.to_command(3.0), None);
    }

    #[test]
    fn a_point_cloud_matches_its_hand_computed_bytes() {
        let sweep = LidarSweep { stamp: 0.0, points: vec![crate::types::LidarPoint { x: 1.0, y: -2.0, z: 0.5, intensity: 7, ring: 3, azimuth: 0.0, time: 0.0 }] };
        let b = point_cloud2(2.25, &sweep).to_cdr();
        let mut want: Vec<u8> = vec![0, 1, 0, 0];
        want.extend_from_slice(&2i32.to_le_bytes()); // stamp.sec
        want.extend_from_slice(&250_000_000u32.to_le_bytes()); // stamp.nanosec
        want.extend_from_slice(&[6, 0, 0, 0, b'l', b'i', b'd', b'a', b'r', 0]); // frame_id
        want.extend_from_slice(&[0, 0]); // pad to 4
        want.extend_from_slice(&1u32.to_le_bytes()); // height
        want.extend_from_slice(&1u32.to_le_bytes()); // width
        want.extend_from_slice(&5u32.to_le_bytes()); // 5 fields
        for (name, off, ty) in [("x", 0u32, 7u8), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4)] {
            while (want.len() - 4) % 4 != 0 {
                want.push(0);
            }
            want.extend_from_slice(&(name.len() as u32 + 1).to_le_bytes());
            want.extend_from_slice(name.as_bytes());
            want.push(0);
            while (want.len() - 4) % 4 != 0 {
                want.push(0);
            }
            want.extend_from_slice(&off.to_le_bytes());
            want.push(ty);
            want.extend_from_slice(&[0, 0, 0]);
            want.extend_from_slice(&1u32.to_le_bytes());
        }
        want.push(0); // is_bigendian
        want.extend_from_slice(&[0, 0, 0]);
        want.extend_from_slice(&18u32.to_le_bytes());
        want.extend_from_slice(&18u32.to_le_bytes());
        want.extend_from_slice(&18u32.to_le_bytes()); // data length
        for v in [1.0f32, -2.0, 0.5, 7.0] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        want.extend_from_slice(&3u16.to_le_bytes());
        want.push(1); // is_dense
        assert_eq!(b, want);
        let back = PointCloud2::from_cdr(&b).unwrap();
        assert_eq!(back, point_cloud2(2.25, &sweep));
    }

    #[test]
    fn detections_and_transforms_round_trip() {
        use crate::mcap::{PersonRecord, SocialFrame};
        let person = |id, camera: &str, b| PersonRecord { id, world_xy: [1.0, 2.0], velocity_xy: [0.0, 0.0], box_xyxy: Some(b), camera: Some(camera.into()), score: Some(0.875), confirmed: true };
        let frame = SocialFrame { t_s: 4.5, robot_xy_yaw: [0.0, 0.0, 0.0], people: vec![person(3, "front", [10.0, 20.0, 30.0, 60.0]), person(4, "left", [0.0, 0.0, 1.0, 1.0])], edges: vec![], crowds: vec![] };
        let d = detections(&frame, "front");
        assert_eq!(d.header.frame_id, "camera_front");
        assert_eq!(d.detections.len(), 1);
        let b = d.detections[0].bbox;
        assert_eq!((b.center_x, b.center_y, b.size_x, b.size_y), (20.0, 40.0, 20.0, 40.0));
        assert_eq!(Detection2DArray::from_cdr(&d.to_cdr()).unwrap(), d);
        let tf = tf_rig(1.0, &crate::types::robot_from_lidar(), &crate::types::default_camera_rig());
        assert_eq!(tf.transforms.len(), 5);
        assert_eq!(tf.transforms[0].translation.z, crate::types::LIDAR_HEIGHT_M);
        assert_eq!(TfMessage::from_cdr(&tf.to_cdr()).unwrap(), tf);
        assert_eq!(dds_type_name("tf2_msgs/msg/TFMessage"), "tf2_msgs::msg::dds_::TFMessage_");
    }
}
