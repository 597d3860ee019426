//! Commissioning a twin on a healthy baseline of its machine (docs/twin.md,
//! "Commissioning"). Pure: the baseline's windows, the machine file and the
//! map come in as values; replaying the session, writing the file and the
//! clock are the daemon's (`rotortwin commission`).
//!
//! 1. [`baseline`]: the windows' features per axis, their window-to-window
//!    spread, the speed and the ISO velocity, and whether they can serve
//!    (a [`Refusal`] names why not and what to record instead);
//! 2. [`calibrate`]: the declared uncertain plant parameters
//!    (`[asset.commissioning] free`) fitted by Levenberg-Marquardt until the
//!    model at the stated state reproduces the baseline's features, with
//!    priors, singular values and identifiability;
//! 3. the residual the fit leaves, per feature and as a function of speed,
//!    against the calibrated model's map: the twin's
//!    [`Correction`](super::commissioned::Correction)
//!    ([`super::reference::correction_from`]).

pub mod baseline;
pub mod calibrate;
pub mod spec;

pub use baseline::{Baseline, BaselineWindow};
pub use calibrate::{calibrate, Calibration, Fitted};
pub use spec::{CommissioningSpec, FreeParameter};

use thiserror::Error;

/// Why a baseline cannot serve, and what to record instead. Nothing is
/// written when a commissioning is refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Refusal {
    #[error("the baseline has {good} good windows of the twin's sensor; {needed} are needed for the stated uncertainty ({reason}). Record a longer healthy session (at least {needed} windows).")]
    TooFewWindows {
        good: usize,
        needed: usize,
        reason: String,
    },
    #[error("{faulty} of {total} windows had sensor-fault flags ({reasons}). Fix the sensor or its mounting, then record the healthy baseline again.")]
    SensorFaults {
        faulty: usize,
        total: usize,
        reasons: String,
    },
    #[error("the baseline's speed ({speed_rpm:.1} r/min median) is outside the twin's map ({lo:.1}-{hi:.1} r/min). Record at the asset's operating speed, or set [asset.speed] fixed_rpm to it.")]
    SpeedOutsideMap { speed_rpm: f64, lo: f64, hi: f64 },
    #[error("the stated state ({what}) is outside the twin's map ({range}). State the machine's clearance and eccentricity at installation within it.")]
    StateOutsideMap { what: String, range: String },
    #[error("the baseline's vibration is in ISO 20816-3 zone {zone} ({velocity_mm_s:.2} mm/s RMS, zone B ends at {zone_b_mm_s:.2} mm/s): not a healthy machine. Find and fix the cause, then record the baseline again.")]
    IsoZone {
        zone: char,
        velocity_mm_s: f64,
        zone_b_mm_s: f64,
    },
    #[error("the fit of the free parameters did not converge ({stop} after {iterations} iterations). Narrow the bounds in [asset.commissioning] free, or free fewer parameters.")]
    NotConverged { stop: String, iterations: usize },
    #[error("the baseline cannot tell these declared parameters apart: {parameters} (singular values over the largest: {relative}). Remove them from [asset.commissioning] free (or fix them to known values), or record a baseline over more speeds.")]
    Unidentifiable { parameters: String, relative: String },
    #[error("the model cannot be run at the baseline's state: {0}. Check the free parameters' bounds and the machine file.")]
    Model(String),
}

#[cfg(test)]
mod tests;
