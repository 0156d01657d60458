//! Where the read-only shared material lives: `$SHEEPDOG_SHARED`, else `../shared`
//! beside the repository root (DESIGN.md; the data is never copied into the repo).

use std::path::{Path, PathBuf};

/// The shared directory: `$SHEEPDOG_SHARED` if set; else `../shared` beside the
/// repository this crate was built from (so tests find it from any working
/// directory); else `../shared` relative to the working directory (a binary
/// run from a checkout elsewhere).
pub fn shared_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("SHEEPDOG_SHARED").filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    let beside_repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared");
    if beside_repo.is_dir() {
        beside_repo
    } else {
        PathBuf::from("../shared")
    }
}

/// A path inside the shared directory.
pub fn shared_path(relative: &str) -> PathBuf {
    shared_dir().join(relative)
}
