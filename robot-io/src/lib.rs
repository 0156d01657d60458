//! sheepdog robot I/O layer (see DESIGN.md): the robot's world as data.
//!
//! - [`types`]: sensor and command values (SI units, named frames);
//! - [`rs16`]: RoboSense RS-LiDAR-16 MSOP/DIFOP decode and encode, sweep assembly;
//! - [`pcap`]: classic pcap capture files of Ethernet/IPv4/UDP;
//! - [`laikago`]: Unitree legged SDK high-level UDP link (HighCmd/HighState);
//! - [`packets`]: bad-packet accounting shared by every decoder.

pub mod error;
pub mod laikago;
pub mod packets;
pub mod pcap;
pub mod rs16;
pub mod types;

pub use error::{Result, RobotIoError};
