//! Condition-monitoring indicators of a vibration monitor, as pure functions:
//! velocity RMS over the ISO 10816/20816 band, the ISO 20816-3 zone, and the
//! bearing defect frequencies. The per-sensor pipeline (issue 4) builds on these.

pub mod config;
pub mod defects;
pub mod indicators;
pub mod iso;
pub mod mounting;
pub mod pipeline;
pub mod velocity;

pub use iso::{Foundation, MachineGroup, Zone};
pub use pipeline::PipelineConfig;
