//! The state directory's files: the twins' alarm and filter state
//! (`alarms.json`) that a restart reads back, written atomically.

use rotortwin_monitor::twin::Snapshot;
use std::path::Path;

/// The previous good copy of a state file, kept beside it.
fn backup_of(path: &Path) -> std::path::PathBuf {
    path.with_extension("json.bak")
}

/// Writes durably and atomically: a temporary file, fsynced, renamed over
/// the old one, and the folder fsynced so that the rename survives a power
/// loss. A crash at any point leaves the old file or the new one whole.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_replacing(path, bytes, None)
}

/// A temporary file's name beside `path`, unique to this process and this
/// write: two processes (or threads) writing the same file at once each
/// write their own, and the last rename wins whole.
fn temporary_for(path: &Path) -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.{n}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// As [`write_atomic`]; with `keep`, the old file is first renamed to it
/// (between the two renames only `keep` exists, which [`load`] reads).
fn write_replacing(path: &Path, bytes: &[u8], keep: Option<&Path>) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(d) = dir {
        std::fs::create_dir_all(d)?;
    }
    let tmp = temporary_for(path);
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Some(keep) = keep.filter(|_| path.exists()) {
        std::fs::rename(path, keep)?;
    }
    std::fs::rename(&tmp, path)?;
    if let Some(d) = dir {
        // A folder opened read-only can be fsynced on Linux; where it
        // cannot, the rename is still atomic, only its durability waits.
        if let Ok(f) = std::fs::File::open(d) {
            let _ = f.sync_all();
        }
    }
    Ok(())
}

/// Saves the twins' state, the previous copy kept as `<name>.json.bak`
/// (errors are logged: the daemon keeps running).
pub fn save(path: &Path, snaps: &[(String, Snapshot)]) {
    match serde_json::to_vec(snaps) {
        Ok(b) => {
            if let Err(e) = write_replacing(path, &b, Some(&backup_of(path))) {
                tracing::error!(error = %e, file = %path.display(), "cannot persist the alarm state");
            }
        }
        Err(e) => tracing::error!(error = %e, "cannot serialise the alarm state"),
    }
}

/// Reads back the saved state: the file, or its previous copy when the
/// file is missing or damaged (a crash between the two renames of
/// [`write_atomic`], or a disk that lost it). None when neither can be read:
/// a fresh start, with a warning for a damaged file.
pub fn load(path: &Path) -> Option<Vec<(String, Snapshot)>> {
    for p in [path.to_path_buf(), backup_of(path)] {
        let Ok(bytes) = std::fs::read(&p) else { continue };
        match serde_json::from_slice::<Vec<(String, Snapshot)>>(&bytes) {
            Ok(snaps) => {
                tracing::info!(file = %p.display(), assets = snaps.len(), "alarm state restored");
                return Some(snaps);
            }
            Err(e) => tracing::warn!(error = %e, file = %p.display(), "alarm state unreadable"),
        }
    }
    None
}

/// Saves where each sensor's stream stands (durably; errors are logged).
pub fn save_sequences(path: &Path, points: &[crate::daemon::core::SequencePoint]) {
    let r = serde_json::to_vec(points)
        .map_err(std::io::Error::other)
        .and_then(|b| write_atomic(path, &b));
    if let Err(e) = r {
        tracing::error!(error = %e, file = %path.display(), "cannot persist the sequence numbers");
    }
}

/// Reads the saved stream positions; none (a fresh numbering) when the
/// file is missing or damaged.
pub fn load_sequences(path: &Path) -> Vec<crate::daemon::core::SequencePoint> {
    let Ok(bytes) = std::fs::read(path) else {
        return Vec::new();
    };
    serde_json::from_slice(&bytes).unwrap_or_else(|e| {
        tracing::warn!(error = %e, file = %path.display(), "sequence numbers unreadable; numbering starts afresh");
        Vec::new()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snaps(tag: &str) -> Vec<(String, Snapshot)> {
        let s = serde_json::from_str(r#"{"alarms": [], "windows": 7, "passes": 7, "evaluated": 7}"#).unwrap();
        vec![(tag.to_string(), s)]
    }

    #[test]
    fn a_saved_state_should_come_back_and_leave_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state/alarms.json");
        save(&p, &snaps("mill-1"));
        save(&p, &snaps("mill-2"));
        assert_eq!(load(&p).unwrap()[0].0, "mill-2");
        let left: Vec<_> = std::fs::read_dir(p.parent().unwrap())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        // The previous copy is kept.
        assert!(backup_of(&p).exists());
        // Other files (the map cache, a commissioning) keep no copy.
        let other = dir.path().join("state/cache.json");
        write_atomic(&other, b"1").unwrap();
        write_atomic(&other, b"2").unwrap();
        assert_eq!(std::fs::read(&other).unwrap(), b"2");
        assert!(!backup_of(&other).exists());
    }

    #[test]
    fn writers_of_one_file_at_once_should_each_use_their_own_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cache/map.json");
        let a = temporary_for(&p);
        let b = temporary_for(&p);
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent());
        // Eight threads writing the same file: each rename lands whole.
        let bodies: Vec<Vec<u8>> = (0..8u8).map(|k| vec![b'a' + k; 100_000]).collect();
        std::thread::scope(|s| {
            for b in &bodies {
                let p = &p;
                s.spawn(move || write_atomic(p, b).unwrap());
            }
        });
        let got = std::fs::read(&p).unwrap();
        assert!(bodies.contains(&got), "a torn file of {} bytes", got.len());
    }

    #[test]
    fn a_damaged_state_file_should_fall_back_to_the_previous_copy() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("alarms.json");
        save(&p, &snaps("old"));
        save(&p, &snaps("new"));
        // Torn or zeroed by the disk: the copy before it is read.
        std::fs::write(&p, b"[[\"new\", {\"alarms\": [").unwrap();
        assert_eq!(load(&p).unwrap()[0].0, "old");
        // A crash between the renames: no file, only the copy.
        std::fs::remove_file(&p).unwrap();
        assert_eq!(load(&p).unwrap()[0].0, "old");
        // Neither readable: a fresh start.
        std::fs::write(backup_of(&p), b"junk").unwrap();
        assert!(load(&p).is_none());
    }
}
