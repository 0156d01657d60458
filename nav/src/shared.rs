//! Where the read-only shared material lives: `$SHEEPDOG_SHARED`, else `../shared`
//! beside the repository root (DESIGN.md; the data is never copied into the repo).

use std::path::PathBuf;

/// The shared directory. The fallback is resolved from this crate's location at
/// build time so that tests find it whatever their working directory.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os("SHEEPDOG_SHARED") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")),
    }
}

/// A path inside the shared directory.
pub fn shared_path(relative: &str) -> PathBuf {
    shared_dir().join(relative)
}
