//! Where the read-only shared material lives (robot-io's one lookup; the
//! data is never copied into the repo).

use std::path::PathBuf;

/// The shared directory: robot-io's one lookup (`$SHEEPDOG_SHARED`, else
/// a `shared/` beside the working directory or the executable).
pub fn shared_dir() -> PathBuf {
    sheepdog_robot_io::shared_dir()
}

/// A path inside the shared directory.
pub fn shared_path(relative: &str) -> PathBuf {
    shared_dir().join(relative)
}
