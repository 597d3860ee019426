//! The daemon: typed config, the pure core (decode, per-sensor pipeline,
//! indicators, metrics), and the thin async shuttle around it (MQTT source,
//! MCAP recorder, Prometheus endpoint, health publisher, sd_notify).

pub mod config;
pub mod core;
pub mod http;
pub mod metrics;
pub mod replay;
pub mod run;
pub mod summary;
pub mod twin;

pub use config::{load, Settings};
pub use core::{Core, Incoming, Output, WindowReport};
pub use metrics::Metrics;
