//! The `[asset.commissioning]` config table: which plant parameters the
//! commissioning fits, within which bounds, and what a baseline must offer.

use crate::twin::features::N;
use serde::{Deserialize, Serialize};

/// A sensor gain key: `sensor.gain_x` or `sensor.gain_y`, the ratio of the
/// true to the nominal sensitivity of the twin's sensor's axis.
pub const GAIN_KEYS: [&str; 2] = ["sensor.gain_x", "sensor.gain_y"];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeParameter {
    /// A machine-file key as `--set` takes it
    /// (`gear.transmission_error_amplitude_um`, `bearings.1.stiffness_n_per_m`),
    /// or a sensor gain ([`GAIN_KEYS`]).
    pub key: String,
    /// Bounds (exclusive) in the key's unit; the fit works on their logit.
    pub lower: f64,
    pub upper: f64,
    /// The prior's standard deviation of ln(value / nominal): how far the
    /// plant may be from the machine file before the data say so (Tikhonov).
    pub prior_log_sigma: f64,
}

impl FreeParameter {
    fn new(key: &str, nominal: f64, factor: f64, prior_log_sigma: f64) -> Self {
        FreeParameter {
            key: key.into(),
            lower: nominal / factor,
            upper: nominal * factor,
            prior_log_sigma,
        }
    }
}

/// The default pedestal hypotheses: each pedestal 10 % softer than the
/// machine file's. On the foreign plants C and D, whose soft pedestals
/// are 15 % soft (not on the grid), the true side's member won and read
/// bearing 1 within 4 % (docs/twin.md, "Pedestal hypotheses").
pub const DEFAULT_PEDESTAL_FACTORS: [f64; 1] = [0.9];

/// The most pedestal factors a commissioning takes (each costs a
/// calibration and a small map, and a fit per window pair in replay).
pub const MAX_PEDESTAL_FACTORS: usize = 4;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommissioningSpec {
    /// The parameters the fit may move. Empty: the default set
    /// ([`CommissioningSpec::default_free`]), chosen from what the
    /// default sensor's features identify (docs/twin.md, "Identifiability").
    pub free: Vec<FreeParameter>,
    /// Fewest good windows a baseline must have.
    pub min_windows: usize,
    /// The largest standard error of a correction (log units) the baseline
    /// may leave: more windows are needed for a noisier machine.
    pub max_correction_sigma: f64,
    /// The largest share of windows with sensor-fault flags.
    pub max_fault_share: f64,
    /// Levenberg-Marquardt iterations at most.
    pub max_iterations: usize,
    /// A singular value below this share of the largest names a direction
    /// the baseline cannot see.
    pub rcond: f64,
    /// With a sensor at each bearing: the pedestal hypotheses, as factors
    /// on each bearing's pedestal stiffness in the machine file. Each is
    /// commissioned on the baseline as the machine file is, and the
    /// two-bearing fit weighs them by their evidence over the running
    /// windows (docs/twin.md, "Pedestal hypotheses"). Default
    /// [`DEFAULT_PEDESTAL_FACTORS`]; empty: none.
    pub pedestal_factors: Vec<f64>,
}

impl Default for CommissioningSpec {
    fn default() -> Self {
        CommissioningSpec {
            free: Vec::new(),
            min_windows: 20,
            max_correction_sigma: 0.02,
            max_fault_share: 0.05,
            max_iterations: 60,
            rcond: 0.01,
            pedestal_factors: DEFAULT_PEDESTAL_FACTORS.to_vec(),
        }
    }
}

impl CommissioningSpec {
    /// The default free set for a machine file whose sensor sits at the
    /// bearing `bearing` (1-based): the sensor's two gains, the gear's
    /// transmission-error amplitude and the pedestal stiffness under the
    /// sensor. `nominal(key)` is the machine file's value of a key.
    pub fn default_free(bearing: usize, nominal: &dyn Fn(&str) -> Option<f64>) -> Vec<FreeParameter> {
        let mut out = vec![
            FreeParameter::new(GAIN_KEYS[0], 1.0, 1.5, 0.05),
            FreeParameter::new(GAIN_KEYS[1], 1.0, 1.5, 0.05),
        ];
        for (key, factor, prior) in [
            ("gear.transmission_error_amplitude_um".to_string(), 2.0, 0.3),
            (format!("bearings.{bearing}.stiffness_n_per_m"), 2.0, 0.3),
        ] {
            if let Some(v) = nominal(&key).filter(|v| *v > 0.0) {
                out.push(FreeParameter::new(&key, v, factor, prior));
            }
        }
        out
    }

    /// The free set in use: the declared one, else the default.
    pub fn free_or_default(
        &self,
        bearing: usize,
        nominal: &dyn Fn(&str) -> Option<f64>,
    ) -> Vec<FreeParameter> {
        if self.free.is_empty() {
            Self::default_free(bearing, nominal)
        } else {
            self.free.clone()
        }
    }

    /// Problems with the table, each with its key and a fix.
    pub fn check(&self) -> Vec<(String, String, String)> {
        let mut out = Vec::new();
        let mut push = |k: &str, m: String, f: &str| out.push((k.to_string(), m, f.to_string()));
        for (i, p) in self.free.iter().enumerate() {
            let at = format!("free[{i}]");
            if !(p.lower.is_finite() && p.upper.is_finite() && p.lower < p.upper) {
                push(
                    &at,
                    format!("`{}`: lower must be below upper", p.key),
                    "give finite bounds, lower < upper",
                );
            }
            if GAIN_KEYS.contains(&p.key.as_str()) && p.lower <= 0.0 {
                push(
                    &at,
                    format!("`{}`: a gain is positive", p.key),
                    "e.g. lower = 0.67, upper = 1.5",
                );
            }
            if !(p.prior_log_sigma.is_finite() && p.prior_log_sigma > 0.0) {
                push(
                    &at,
                    "prior_log_sigma must be positive".into(),
                    "e.g. 0.3 (a factor of about 1.35)",
                );
            }
        }
        if self.min_windows < 4 {
            push("min_windows", "at least 4 windows".into(), "use 20");
        }
        for (k, v) in [
            ("max_correction_sigma", self.max_correction_sigma),
            ("max_fault_share", self.max_fault_share),
            ("rcond", self.rcond),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                push(k, format!("{v} is not between 0 and 1"), "use the default");
            }
        }
        if self.pedestal_factors.len() > MAX_PEDESTAL_FACTORS {
            push(
                "pedestal_factors",
                format!(
                    "{} factors; at most {MAX_PEDESTAL_FACTORS}",
                    self.pedestal_factors.len()
                ),
                "keep the ones that bracket the plant's likely pedestals, e.g. [0.9]",
            );
        }
        for (i, f) in self.pedestal_factors.iter().enumerate() {
            if !(f.is_finite() && *f >= 0.25 && *f <= 4.0 && (f - 1.0).abs() > 0.01) {
                push(
                    &format!("pedestal_factors[{i}]"),
                    format!("{f} is not a factor between 0.25 and 4 other than 1"),
                    "e.g. 0.9 (10 % softer); the machine file's own pedestals are always weighed",
                );
            }
        }
        if self.max_iterations == 0 {
            push("max_iterations", "at least one iteration".into(), "use 60");
        }
        out
    }
}

/// Which features a sensor gain scales: those of its axis.
pub fn gain_axis(key: &str) -> Option<usize> {
    GAIN_KEYS.iter().position(|k| *k == key)
}

/// Whether feature `i` is of axis `d` (0: x, 1: y).
pub fn of_axis(i: usize, d: usize) -> bool {
    i < N && i % 2 == d
}
