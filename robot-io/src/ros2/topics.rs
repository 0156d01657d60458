//! What the robot publishes as ROS 2 topics, and when: every sweep as a
//! point cloud, every camera frame as JPEG, the perception's boxes per
//! camera per cycle, world -> robot at 20 Hz on `/tf`, the rig's fixed
//! frames once a second on `/tf_static`. A failed publish never stops the
//! run; the first error is kept for the end.

use super::graph::Qos;
use super::messages::{self, RosMessage};
use super::node::{Ros2Error, Ros2Node, Ros2Stats, TeleopInbox};
use crate::mcap::fox::GreyFrames;
use crate::mcap::SocialFrame;
use crate::robot::Observations;
use crate::types::{CameraInfo, Pose2};

pub const TOPIC_POINTS: &str = "/lidar/points";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_TF_STATIC: &str = "/tf_static";

/// `/camera/<name>/image/compressed` (image_transport's name for JPEG).
pub fn image_topic(camera: &str) -> String {
    format!("/camera/{camera}/image/compressed")
}

/// `/camera/<name>/detections`.
pub fn detections_topic(camera: &str) -> String {
    format!("/camera/{camera}/detections")
}

/// world -> robot on `/tf` at this rate, Hz.
const TF_HZ: f64 = 20.0;
/// The rig's fixed frames on `/tf_static` at this rate, Hz (repeated so a
/// late subscriber has them without a history cache).
const RIG_HZ: f64 = 1.0;

/// The run's ROS 2 topics on one node.
pub struct RobotTopics {
    node: Ros2Node,
    rig: Option<(nalgebra::Isometry3<f64>, Vec<CameraInfo>)>,
    next_tf_t: f64,
    next_rig_t: f64,
    grey: GreyFrames,
    first_err: Option<Ros2Error>,
}

impl RobotTopics {
    pub fn new(node: Ros2Node) -> Self {
        Self { node, rig: None, next_tf_t: 0.0, next_rig_t: 0.0, grey: GreyFrames::default(), first_err: None }
    }

    pub fn node(&self) -> &Ros2Node {
        &self.node
    }

    pub fn stats(&self) -> &Ros2Stats {
        &self.node.stats
    }

    pub fn teleop(&self) -> Option<TeleopInbox> {
        self.node.teleop()
    }

    /// robot -> lidar and robot -> cameras, published once a second.
    pub fn set_rig(&mut self, robot_from_lidar: nalgebra::Isometry3<f64>, cameras: &[CameraInfo]) {
        self.rig = Some((robot_from_lidar, cameras.to_vec()));
    }

    fn send<M: RosMessage>(&mut self, topic: &str, qos: Qos, msg: &M) {
        if let Err(e) = self.node.publish(topic, qos, msg) {
            if self.first_err.is_none() {
                tracing::warn!("ROS 2: {topic}: {e}");
                self.first_err = Some(e);
            }
        }
    }

    /// One step's sweeps and camera frames, and the rig when it is due.
    pub fn observe(&mut self, obs: &Observations) {
        let t = obs.time_s;
        if t + 1e-9 >= self.next_rig_t {
            if let Some((lidar, cams)) = self.rig.take() {
                self.next_rig_t = t + 1.0 / RIG_HZ;
                let tf = messages::tf_rig(t, &lidar, &cams);
                self.send(TOPIC_TF_STATIC, Qos::DEFAULT, &tf);
                self.rig = Some((lidar, cams));
            }
        }
        for s in &obs.sweeps {
            let cloud = messages::point_cloud2(t, s);
            self.send(TOPIC_POINTS, Qos::SENSOR_DATA, &cloud);
        }
        for f in &obs.frames {
            if let Some(img) = messages::compressed_image(t, f, &mut self.grey) {
                self.send(&image_topic(&f.camera.name), Qos::SENSOR_DATA, &img);
            }
        }
    }

    /// The loop's pose estimate: world -> robot at 20 Hz.
    pub fn estimate(&mut self, t: f64, pose_world_from_robot: &Pose2) {
        if t + 1e-9 < self.next_tf_t {
            return;
        }
        self.next_tf_t = t + 1.0 / TF_HZ;
        let tf = messages::tf_world_robot(t, pose_world_from_robot);
        self.send(TOPIC_TF, Qos { depth: 100, ..Qos::DEFAULT }, &tf);
    }

    /// A perception cycle: the boxes of every camera (empty arrays too, so
    /// a subscriber sees the boxes go away).
    pub fn social(&mut self, frame: &SocialFrame, cameras: &[String]) {
        for c in cameras {
            let d = messages::detections(frame, c);
            self.send(&detections_topic(c), Qos::DEFAULT, &d);
        }
    }

    /// The first publishing error of the run, if any.
    pub fn finish(self) -> Result<Ros2Stats, Ros2Error> {
        match self.first_err {
            Some(e) => Err(e),
            None => Ok(self.node.stats),
        }
    }
}
