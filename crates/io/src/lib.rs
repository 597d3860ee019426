//! # rotortwin-io
//!
//! The I/O shell: the MQTT source, MCAP recording and replay ([`ingest`]),
//! and the daemon ([`daemon`]): its config, the core state machine, metrics,
//! the HTTP endpoint and the async event loop.

pub mod clock;
pub mod daemon;
pub mod files;
pub mod ingest;
