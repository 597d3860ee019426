//! The twin in step with the data, per asset: conformance of the measured
//! window with the model's prediction (the paper's 5 % / 10 % tolerances),
//! drift estimation of bearing clearance and roller eccentricity, sensor
//! health, and the alarms. Pure: windows and time come in as values.
//!
//! The model runs twice over: ahead of time, [`map::SensitivityMap`] holds
//! its features over a grid of speed, clearance and eccentricity, which the
//! drift fit searches; and, with `prediction = "live"` (the default),
//! [`live::LivePredictor`] runs it for each window at the measured speed
//! and the current estimates, warm-started from the previous window, as the
//! prediction conformance checks against (the map's interpolation is the
//! fallback).
//!
//! Units: SI (m, m/s^2, Hz, s) inside; the operator's units (um, mm, mm/s)
//! only at the edges: the settings, the alarms' limits and values, and the
//! [`Estimates`].
//! - [`asset`]: the twin of an asset and its step per window;
//! - [`vocabulary`]: alarm kinds, severities and events;
//! - [`settings`]: the `[asset.twin]` config table;
//! - [`bank`]: the twin's alarms, handled as one;
//! - [`conformance`]: the paper's checks of a window against the model;
//! - [`sensor`]: the sensor-fault rules;
//! - [`snapshot`]: what a restart keeps;
//! - [`commissioned`], [`reference`]: what the twin predicts relative to;
//! - [`lines`]: measured lines the model does not predict;
//! - [`features`], [`map`], [`live`], [`model`], [`estimator`]: the model's
//!   features, their map, the live run, the model run and the drift estimator.

pub mod asset;
pub mod bank;
pub mod commission;
pub mod commissioned;
pub mod conformance;
pub mod estimator;
pub mod evidence;
pub mod features;
pub mod lines;
pub mod live;
pub mod map;
pub mod model;
pub mod reference;
pub mod schedule;
pub mod sensitivity;
pub mod sensor;
pub mod settings;
pub mod shared;
pub mod snapshot;
pub mod split;
mod validate;
pub mod vocabulary;

pub use asset::{AssetTwin, Axis, Estimate, Estimates, TwinStep, TwinWindow, MAX_SHELVE_S};
pub use conformance::{Check, Conformance};
pub use settings::TwinSettings;
pub use snapshot::Snapshot;
pub use vocabulary::{AlarmEvent, Kind, Severity};
