//! Where the shared, read-only data lives (robot-io's one lookup).

use std::path::PathBuf;

/// The shared folder: robot-io's one lookup (`$SHEEPDOG_SHARED`, else a
/// `shared/` beside the working directory or the executable).
pub fn shared_dir() -> PathBuf {
    sheepdog_robot_io::shared_dir()
}

/// A file under the shared folder; panics with the path when it is missing,
/// so a test without its data fails instead of passing silently.
pub fn shared_file(rel: &str) -> PathBuf {
    let p = shared_dir().join(rel);
    assert!(p.is_file(), "test data missing: {} (set SHEEPDOG_SHARED to the shared folder)", p.display());
    p
}
