//! Where the shared, read-only data lives: `$SHEEPDOG_SHARED`, else
//! `../shared` beside the repository (or the working directory).

use std::path::{Path, PathBuf};

pub fn shared_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("SHEEPDOG_SHARED") {
        return PathBuf::from(dir);
    }
    let beside_repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    if beside_repo.is_dir() {
        return beside_repo;
    }
    PathBuf::from("../shared")
}

/// A file under the shared folder; panics with the path when it is missing,
/// so a test without its data fails instead of passing silently.
pub fn shared_file(rel: &str) -> PathBuf {
    let p = shared_dir().join(rel);
    assert!(p.is_file(), "test data missing: {} (set SHEEPDOG_SHARED to the shared folder)", p.display());
    p
}
