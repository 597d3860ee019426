//! The `[record]` config table: whether and where the daemon records every
//! received message, and the recorder's rotation and compression, with its
//! checks and the runtime [`RecordSettings`] it builds.

use super::recording::RecorderOptions;
use rotortwin_model::machine::checks::Checks;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    pub enabled: bool,
    pub dir: String,
    pub rotate_size_mb: Option<f64>,
    pub rotate_interval_s: Option<f64>,
    pub zstd_level: u32,
    pub chunk_kb: u64,
    /// With recording off, keep a short rolling journal of received
    /// messages under `<state_dir>/journal`, so that a QoS 1 message is
    /// acknowledged only once it is on disk. Off: acknowledged once analysed.
    pub journal: bool,
    /// Commit (sync, then acknowledge) as soon as this many QoS 1
    /// acknowledgements are owed, besides every 100 ms. Keep it below the
    /// broker's in-flight window for the daemon (Mosquitto's
    /// `max_inflight_messages`, 20 by default); with no cap (0), a large
    /// value saves syncs.
    pub commit_at_messages: usize,
}

impl Default for RecordSection {
    fn default() -> Self {
        RecordSection {
            enabled: false,
            dir: "recordings".into(),
            rotate_size_mb: Some(512.0),
            rotate_interval_s: Some(3600.0),
            zstd_level: 3,
            chunk_kb: 1024,
            journal: true,
            commit_at_messages: 16,
        }
    }
}

/// What the daemon records, resolved from `[record]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSettings {
    pub enabled: bool,
    /// The folder recordings go into (`dir` under the state directory).
    pub dir: PathBuf,
    pub options: RecorderOptions,
    /// Where the journal goes when recording is off (None: no journal).
    pub journal_dir: Option<PathBuf>,
    pub commit_at_messages: usize,
}

/// The journal's files: rotated at this size, the newest `JOURNAL_FILES` kept.
pub const JOURNAL_FILE_BYTES: u64 = 64_000_000;
pub const JOURNAL_FILES: usize = 2;

impl RecordSettings {
    /// The journal's recorder options: the recording's compression, its own
    /// rotation and retention.
    pub fn journal_options(&self) -> RecorderOptions {
        RecorderOptions {
            rotate_bytes: Some(JOURNAL_FILE_BYTES),
            rotate_ns: None,
            keep_files: Some(JOURNAL_FILES),
            ..self.options.clone()
        }
    }
}

impl RecordSection {
    /// Checks the table; keys are relative to `issues`' prefix.
    pub fn validate(&self, issues: &mut Checks) {
        for (key, v) in [
            ("rotate_size_mb", self.rotate_size_mb),
            ("rotate_interval_s", self.rotate_interval_s),
        ] {
            if let Some(v) = v {
                issues.positive(key, v, "use a positive number, or remove the key");
            }
        }
        issues.within("zstd_level", self.zstd_level, 1..=19, "use 3");
        issues.within("chunk_kb", self.chunk_kb, 16..=65536, "use 1024");
        issues.within(
            "commit_at_messages",
            self.commit_at_messages,
            1..=100_000,
            "use 16 (below the broker's in-flight window of 20)",
        );
    }

    /// The runtime settings; a relative `dir` is under `state_dir`.
    pub fn settings(&self, state_dir: &Path) -> RecordSettings {
        RecordSettings {
            enabled: self.enabled,
            dir: state_dir.join(&self.dir),
            options: RecorderOptions {
                zstd_level: self.zstd_level,
                chunk_bytes: self.chunk_kb * 1024,
                rotate_bytes: self.rotate_size_mb.map(|mb| (mb * 1e6) as u64),
                rotate_ns: self.rotate_interval_s.map(|sec| (sec * 1e9) as u64),
                keep_files: None,
            },
            journal_dir: (!self.enabled && self.journal).then(|| state_dir.join("journal")),
            commit_at_messages: self.commit_at_messages,
        }
    }
}
