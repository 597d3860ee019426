//! Sessions on disk: MCAP recording and bounded-memory replay.
//!
//! A recording holds every received message verbatim (payload bytes as they
//! came off the wire), one channel per topic with its schema and message
//! encoding, in zstd-compressed chunks. A metadata record `rotortwin.session`
//! holds the daemon config and the SHA-256 of each machine file; the machine
//! files themselves are attachments. Replay reads the file linearly with
//! mcap's sans-io reader and a record-length limit, so memory stays bounded
//! whatever the file claims, and messages come back in the order they were
//! received, which makes replay through the same decode path bit for bit.

mod reader;
mod schema;
#[cfg(test)]
mod tests;
mod writer;

pub use reader::{reader_from_bytes, ReplayOptions, SessionReader};
pub use schema::{sparkplug_descriptor_set, ChannelKind, ACCEL_V1_SCHEMA, SPEED_V1_SCHEMA};
pub use writer::{Recorder, RecorderOptions, RETRY_AFTER_FAILURE_NS};

use std::collections::BTreeMap;
use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SessionError {
    #[error("cannot open `{path}`: {source}; check the path and permissions")]
    Open { path: PathBuf, source: std::io::Error },
    #[error("I/O error on `{path}`: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("`{path}` is not a valid MCAP file or is corrupt: {source}")]
    Corrupt { path: PathBuf, source: mcap::McapError },
    #[error("`{path}` ends early (truncated after {messages} messages); the complete part was read")]
    Truncated { path: PathBuf, messages: u64 },
    #[error("MCAP write error on `{path}`: {source}")]
    Write { path: PathBuf, source: mcap::McapError },
    #[error("recording suspended after a write error; `{path}` is tried in {retry_in_s:.1} s (check free disk space)")]
    Suspended { path: PathBuf, retry_in_s: f64 },
}

impl SessionError {
    /// Bounded label for metrics.
    pub fn reason(&self) -> &'static str {
        match self {
            SessionError::Open { .. } => "open",
            SessionError::Io { .. } => "io",
            SessionError::Corrupt { .. } => "corrupt",
            SessionError::Truncated { .. } => "truncated",
            SessionError::Write { .. } => "write",
            SessionError::Suspended { .. } => "suspended",
        }
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    pub topic: String,
    /// When rotortwin received it (UTC ns).
    pub log_time_ns: u64,
    pub payload: Vec<u8>,
}

/// What a recording says about itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionHeader {
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments: (name, media type, bytes).
    pub attachments: Vec<(String, String, Vec<u8>)>,
}
