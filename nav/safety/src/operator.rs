//! The operator's stop: SIGINT or SIGTERM (Ctrl-C, `kill`, systemd stopping
//! the service), or a stop file that exists (`touch /run/sheepdog/stop`).
//!
//! The first SIGINT/SIGTERM only sets a flag, so the control loop can send
//! zero velocity and shut down in order; a second one while the flag is set
//! ends the process at once (exit status 1), so a stuck loop can still be
//! killed by pressing Ctrl-C again. The signal latches; the stop file does
//! not: removing it lets the robot go on.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use signal_hook::consts::{SIGINT, SIGTERM};
use signal_hook::SigId;

use crate::SafetyError;

/// The operator's stop request, polled once per control tick.
#[derive(Debug)]
pub struct OperatorStop {
    signalled: Arc<AtomicBool>,
    stop_file: Option<PathBuf>,
    handlers: Vec<SigId>,
}

impl OperatorStop {
    /// Registers the SIGINT and SIGTERM handlers and remembers the stop file.
    /// Fails if a handler cannot be registered or the stop file's directory
    /// does not exist (touching it could then never stop the robot).
    pub fn install(stop_file: Option<PathBuf>) -> Result<Self, SafetyError> {
        let mut stop = Self::without_signals(stop_file)?;
        for (signal, name) in [(SIGINT, "SIGINT"), (SIGTERM, "SIGTERM")] {
            let err = |source| SafetyError::Signal { signal: name, source };
            // Registered first so it sees the flag as it was before this
            // signal: only a repeated signal ends the process.
            stop.handlers.push(signal_hook::flag::register_conditional_shutdown(signal, 1, Arc::clone(&stop.signalled)).map_err(err)?);
            stop.handlers.push(signal_hook::flag::register(signal, Arc::clone(&stop.signalled)).map_err(err)?);
        }
        Ok(stop)
    }

    /// The stop file alone, no signal handlers (for tools and tests that must
    /// not take over the process's signals).
    pub fn without_signals(stop_file: Option<PathBuf>) -> Result<Self, SafetyError> {
        if let Some(path) = &stop_file {
            check_stop_file_dir(path)?;
            if path.exists() {
                tracing::warn!("operator stop file {} already exists: the robot will not move until it is removed", path.display());
            }
        }
        Ok(Self { signalled: Arc::new(AtomicBool::new(false)), stop_file, handlers: Vec::new() })
    }

    /// Whether a stop is requested now: a signal was seen, or the stop file
    /// exists.
    pub fn requested(&self) -> bool {
        self.signalled.load(Ordering::SeqCst) || self.stop_file.as_deref().is_some_and(Path::exists)
    }

    /// Requests a stop from inside the program (as a signal would).
    pub fn request(&self) {
        self.signalled.store(true, Ordering::SeqCst);
    }

    /// The stop file watched, if any.
    pub fn stop_file(&self) -> Option<&Path> {
        self.stop_file.as_deref()
    }
}

impl Drop for OperatorStop {
    fn drop(&mut self) {
        for id in self.handlers.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// The stop file's directory must exist; a bare file name means the working
/// directory.
fn check_stop_file_dir(path: &Path) -> Result<(), SafetyError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => Err(SafetyError::StopFileDir { path: path.to_path_buf() }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sheepdog-safety-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("stop")
    }

    #[test]
    fn stop_file_requests_while_it_exists() {
        let path = scratch("file");
        let _ = std::fs::remove_file(&path);
        let stop = OperatorStop::without_signals(Some(path.clone())).unwrap();
        assert!(!stop.requested());
        std::fs::write(&path, b"").unwrap();
        assert!(stop.requested());
        std::fs::remove_file(&path).unwrap();
        assert!(!stop.requested(), "the stop file does not latch");
        stop.request();
        assert!(stop.requested());
        assert!(!OperatorStop::without_signals(None).unwrap().requested());
    }

    #[test]
    fn stop_file_in_a_missing_directory_is_an_error() {
        let err = OperatorStop::without_signals(Some(PathBuf::from("/nonexistent-sheepdog-dir/stop"))).unwrap_err();
        assert!(matches!(err, SafetyError::StopFileDir { .. }));
        assert!(err.to_string().contains("/nonexistent-sheepdog-dir/stop"));
        OperatorStop::without_signals(Some(PathBuf::from("stop-here"))).unwrap();
    }

    /// The only test that raises a signal: the one in-process handler sets the
    /// flag, which latches.
    #[test]
    fn sigint_sets_the_latching_flag() {
        let path = scratch("signal");
        let _ = std::fs::remove_file(&path);
        let stop = OperatorStop::install(Some(path)).unwrap();
        assert!(!stop.requested());
        signal_hook::low_level::raise(SIGINT).unwrap();
        assert!(stop.requested());
        assert!(stop.requested(), "latched");
    }
}
