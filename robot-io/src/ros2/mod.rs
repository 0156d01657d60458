//! ROS 2 over Zenoh without a ROS installation: the robot's sensors and
//! perception published as `rmw_zenoh` publishes them (ROS 2 type names,
//! RIHS01 type hashes, CDR, liveliness tokens, attachments), so a ROS 2
//! Jazzy machine running `rmw_zenoh_cpp` sees the topics, and
//! geometry_msgs/Twist taken in for teleoperation when asked for (loopback
//! only). Stages: [`cdr`] (the wire encoding), [`messages`] (the message
//! types and conversions), [`type_hash`] (RIHS01), [`graph`] (key
//! expressions, tokens, GIDs, attachments), [`node`] (the Zenoh session),
//! [`topics`] (what is published when); [`peer`] is the other side (a
//! client that subscribes as a ROS 2 node would), for tests and tools.

pub mod cdr;
pub mod graph;
pub mod messages;
pub mod node;
pub mod peer;
pub mod topics;
pub mod type_hash;

pub use node::{Ros2Error, Ros2Node, Ros2Options, Ros2Stats, TeleopInbox, DEFAULT_ENDPOINT, TELEOP_TOPIC};
pub use topics::RobotTopics;
