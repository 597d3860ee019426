//! The state directory's files: the twins' alarm and filter state
//! (`alarms.json`) that a restart reads back, written atomically.

use rotortwin_monitor::twin::Snapshot;
use std::path::Path;

/// Writes via a temporary file and a rename, so a crash leaves the old file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d)?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Saves the twins' state (errors are logged: the daemon keeps running).
pub fn save(path: &Path, snaps: &[(String, Snapshot)]) {
    match serde_json::to_vec(snaps) {
        Ok(b) => {
            if let Err(e) = write_atomic(path, &b) {
                tracing::error!(error = %e, file = %path.display(), "cannot persist the alarm state");
            }
        }
        Err(e) => tracing::error!(error = %e, "cannot serialise the alarm state"),
    }
}

/// Reads back the saved state (None when missing or unreadable: a fresh
/// start, with a warning for a damaged file).
pub fn load(path: &Path) -> Option<Vec<(String, Snapshot)>> {
    let bytes = std::fs::read(path).ok()?;
    match serde_json::from_slice::<Vec<(String, Snapshot)>>(&bytes) {
        Ok(snaps) => {
            tracing::info!(file = %path.display(), assets = snaps.len(), "alarm state restored");
            Some(snaps)
        }
        Err(e) => {
            tracing::warn!(error = %e, file = %path.display(), "alarm state unreadable; starting fresh");
            None
        }
    }
}
