//! sheepdog robot I/O layer (see DESIGN.md): the robot's world as data.
//!
//! - [`types`]: sensor and command values (SI units, named frames);
//! - [`rs16`]: RoboSense RS-LiDAR-16 MSOP/DIFOP decode and encode, sweep assembly;
//! - [`lidar_udp`]: the RS-16's UDP sockets (bound interface, sensor address filter) and live recording;
//! - [`pcap`]: classic pcap capture files of Ethernet/IPv4/UDP;
//! - [`laikago`]: Unitree legged SDK high-level UDP link (HighCmd/HighState);
//! - [`packets`]: bad-packet accounting shared by every decoder;
//! - [`robot`]: the `Robot` interface the control loop talks to (real or simulated);
//! - [`replay`]: a recording as a `Robot`, so the control loop runs on recorded data;
//! - [`lidar_rx`]: the RS-16 on UDP, drained into the driver;
//! - [`video`]: video files and streams through the ffmpeg binary, as camera frames;
//! - [`sim`]: the campus simulator as a stepped world, speaking the real protocols on loopback;
//! - [`ros2`] (feature `ros2`): the robot's topics over Zenoh as rmw_zenoh publishes them, Twist in for teleoperation.

pub mod audio;
pub mod box_camera;
pub mod camera;
pub mod capture;
pub mod error;
pub mod laikago;
pub mod lidar_rx;
pub mod lidar_udp;
pub mod mcap;
pub mod packets;
pub mod pcap;
pub mod robot;
pub mod real;
pub mod replay;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod rs16;
pub mod sim;
pub mod types;
#[cfg(feature = "testing")]
pub mod testing;
pub mod v4l2;
pub mod video;

pub use error::{Result, RobotIoError};

/// Where the shared read-only data lives, the one lookup every command,
/// test and benchmark uses: `$SHEEPDOG_SHARED` when set; else the first
/// `shared/` folder beside the working directory or one of its parents,
/// then beside the executable or one of its parents (a binary under
/// `target/` of a checkout next to `shared/` finds it from anywhere);
/// else `../shared`. Nothing of the build machine is baked into the binary.
pub fn shared_dir() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("SHEEPDOG_SHARED").filter(|p| !p.is_empty()) {
        return p.into();
    }
    let cwd = std::env::current_dir().ok();
    let exe = std::env::current_exe().ok().and_then(|e| e.parent().map(std::path::Path::to_path_buf));
    for start in [cwd, exe].into_iter().flatten() {
        if let Some(found) = start.ancestors().map(|a| a.join("shared")).find(|c| c.is_dir()) {
            return found;
        }
    }
    std::path::PathBuf::from("../shared")
}
