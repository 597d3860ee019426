//! # rotortwin-monitor
//!
//! Condition monitoring, pure computation over the model crate and the
//! codecs: time comes in as a value, and nothing here touches a file, the
//! network or a clock.
//! - [`monitor`]: the per-sensor pipeline (reorder, gaps, windows) and the
//!   vibration indicators (ISO 20816 zone, lines, envelope);
//! - [`twin`]: the model map, features, drift estimator and conformance;
//! - [`alarm`]: the ISA-18.2 alarm state machine;
//! - [`synth`]: synthetic sessions from the model.

// Numerical kernels index small matrices by (row, column) on purpose.
#![allow(clippy::needless_range_loop)]

pub mod alarm;
pub mod monitor;
pub mod synth;
pub mod twin;
