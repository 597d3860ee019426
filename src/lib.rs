//! # rotortwin
//!
//! A condition-monitoring digital twin of a ring-die pellet-mill rotor.
//!
//! This crate is the binary's library: the command line ([`cli`]) and the
//! figures ([`plot`]). It re-exports the workspace's library crates under
//! their module names, so `rotortwin::model::Rotor` and
//! `rotortwin::daemon::Core` name the same items as the crates do:
//! - `rotortwin-model` (pure): [`machine`], [`model`], [`analysis`], [`solve`],
//!   [`calibrate`];
//! - `rotortwin-codec` (pure): the payload decoders, under [`ingest`];
//! - `rotortwin-monitor` (pure): [`monitor`], [`twin`], [`alarm`], [`synth`];
//! - `rotortwin-io`: [`ingest`] (MQTT, MCAP) and [`daemon`].
//!
//! docs/architecture.md draws the crates and the flow of data through them.

// Numerical kernels index small matrices by (row, column) on purpose.
#![allow(clippy::needless_range_loop)]

pub use rotortwin_io::{daemon, files, ingest};
pub use rotortwin_model::{analysis, calibrate, machine, model, progress, solve};
pub use rotortwin_monitor::{alarm, monitor, synth, twin};

pub mod cli;
pub mod plot;
