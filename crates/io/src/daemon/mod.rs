//! The daemon: typed config, the pure core (decode, per-sensor pipeline,
//! indicators, metrics), and the thin async shuttle around it (MQTT source,
//! MCAP recorder, Prometheus endpoint, health publisher, sd_notify).

pub mod commission;
pub mod config;
pub mod core;
pub mod error;
pub mod events;
pub mod faults;
pub mod http;
pub mod metrics;
pub mod notify;
pub mod outbox;
pub mod replay;
pub mod run;
mod shell;
pub mod sink;
pub mod state;
pub mod store;
pub mod summary;
pub mod twin;

pub use crate::clock;
pub use config::{load, Settings};
pub use core::{Action, Body, Core, Incoming, Input, WindowReport};
pub use error::DaemonError;
pub use metrics::Metrics;
