//! `--ros2 [ENDPOINT]` and `--ros2-teleop` on `sheepdog sim` and `sheepdog
//! run`: the run's topics published to ROS 2 over Zenoh (robot-io's `ros2`
//! module, feature `ros2`, on by default), and Twist on /cmd_vel taken as
//! the command when asked for, on a loopback endpoint only.

use std::time::Duration;

use sheepdog_robot_io::types::VelocityCommand;

/// The ROS 2 flags, the same on every command that runs the control loop.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct Ros2Args {
    /// Publish the robot's topics to ROS 2 (rmw_zenoh) as a Zenoh router
    /// listening on ENDPOINT: /lidar/points, /camera/NAME/image/compressed,
    /// /camera/NAME/detections, /tf, /tf_static.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = "tcp/127.0.0.1:7447")]
    pub ros2: Option<String>,
    /// With --ros2: the ROS domain id (ROS_DOMAIN_ID of the ROS 2 side).
    #[arg(long, default_value_t = 0, requires = "ros2", value_parser = clap::value_parser!(u32).range(0..=232))]
    pub ros2_domain: u32,
    /// With --ros2: take geometry_msgs/Twist on /cmd_vel as the command
    /// (teleoperation, through the safety layer); refused unless the
    /// endpoint is loopback only.
    #[arg(long, requires = "ros2")]
    pub ros2_teleop: bool,
}

/// A Twist older than this no longer drives the robot (teleop tools repeat
/// their command at 10 Hz or more), seconds.
pub const TELEOP_MAX_AGE: Duration = Duration::from_millis(500);

#[cfg(feature = "ros2")]
pub type Topics = sheepdog_robot_io::ros2::RobotTopics;
#[cfg(not(feature = "ros2"))]
pub type Topics = std::convert::Infallible;

/// Opens the node when `--ros2` was given.
#[cfg(feature = "ros2")]
pub fn open(args: &Ros2Args) -> anyhow::Result<Option<Topics>> {
    use sheepdog_robot_io::ros2::{Ros2Node, Ros2Options, TELEOP_TOPIC};
    let Some(endpoint) = &args.ros2 else { return Ok(None) };
    let options = Ros2Options { listen: endpoint.clone(), domain: args.ros2_domain, teleop_topic: args.ros2_teleop.then(|| TELEOP_TOPIC.to_string()), ..Default::default() };
    let node = Ros2Node::open(options)?;
    let teleop = if args.ros2_teleop { "teleop on /cmd_vel (loopback)" } else { "teleop off" };
    eprintln!("ROS 2: node /sheepdog on {endpoint} (Zenoh router, zid {}), domain {}, {teleop}", node.zid(), args.ros2_domain);
    Ok(Some(sheepdog_robot_io::ros2::RobotTopics::new(node)))
}

#[cfg(not(feature = "ros2"))]
pub fn open(args: &Ros2Args) -> anyhow::Result<Option<Topics>> {
    anyhow::ensure!(args.ros2.is_none(), "--ros2: this sheepdog was built without the `ros2` feature");
    Ok(None)
}

/// The control loop's teleop source: the freshest Twist as a command.
#[cfg(feature = "ros2")]
pub fn teleop_source(topics: &Topics) -> Option<Box<dyn FnMut(f64) -> Option<VelocityCommand>>> {
    let inbox = topics.teleop()?;
    Some(Box::new(move |now| inbox.fresh(TELEOP_MAX_AGE).and_then(|t| t.to_command(now))))
}

#[cfg(not(feature = "ros2"))]
pub fn teleop_source(topics: &Topics) -> Option<Box<dyn FnMut(f64) -> Option<VelocityCommand>>> {
    match *topics {}
}
